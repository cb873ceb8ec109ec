name: composites
cell: cells/test.yaml
tree:
  sequence:
    name: outer
    children:
      - selector:
          name: empty
          children: []
      - sequence:
          name: no children key
      - parallel:
          children:
            - skill: _test_grip
      - parallel:
          policy: success_on_most
          children:
            - skill: _test_grip
