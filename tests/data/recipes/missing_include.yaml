name: missing-include
cell: cells/test.yaml
tree:
  sequence:
    children:
      - skill: _test_grip
      - include: subtrees/does_not_exist.yaml
