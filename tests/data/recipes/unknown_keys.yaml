name: unknown-keys
cell: cells/test.yaml
trails: 3
tree:
  sequence:
    name: main
    chidren: []
    children:
      - skill: _test_move
        wiht: {pose: home}
        with: {pose: home}
      - retry:
          attempts: 2
          limit: 3
          child: {skill: _test_grip}
