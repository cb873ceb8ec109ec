name: skill-params
cell: cells/test.yaml
tree:
  sequence:
    children:
      - skill: _test_move
        with:
          pose: home
          speed: fast
      - skill: _test_move
        with: {speed: 0.1}
      - skill: _test_move
        with:
          pose: home
          sped: 0.1
      - skill: _test_grip
        with:
          width: -0.01
      - skill: _test_move
        with:
          pose: home
          offsets: [0.0, oops, 0.0]
