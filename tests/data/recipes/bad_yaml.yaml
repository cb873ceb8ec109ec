name: bad-yaml
cell: cells/test.yaml
tree:
  sequence:
    children:
      - skill: _test_move
        with: {pose: home
      - skill: _test_grip
