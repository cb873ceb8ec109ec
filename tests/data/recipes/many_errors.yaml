name: many-errors
cell: cells/test.yaml
trials: -2
params: {speed: 0.2}
colour: red
tree:
  sequence:
    name: main
    children:
      - skill: _test_mvoe
      - skill: _test_move
        with: {pose: home, speed: $sped}
      - retry: {attempts: 2}
      - parallel:
          children: [{skill: _test_grip}]
      - include: subtrees/nope.yaml
      - skill: _test_grip
        with: {width: wide}
