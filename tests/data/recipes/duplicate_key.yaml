name: duplicate-key
cell: cells/test.yaml
tree:
  skill: _test_move
  with: {pose: home}
  with: {pose: away}
