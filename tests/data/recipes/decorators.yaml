name: decorators
cell: cells/test.yaml
tree:
  sequence:
    children:
      - retry:
          attempts: 2
      - timeout:
          seconds: 3
          children:
            - skill: _test_grip
      - repeat:
          count: 2
          child:
            - skill: _test_grip
      - inverter: {}
      - timeout: {seconds: 0, child: {skill: _test_grip}}
      - repeat: {child: {skill: _test_grip}}
