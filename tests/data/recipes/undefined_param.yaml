name: undefined-param
cell: cells/test.yaml
params: {grasp_distance: 0.03}
tree:
  sequence:
    children:
      - skill: _test_move
        with: {pose: $grasp_distanse}
      - retry:
          attempts: $tries
          child: {skill: _test_grip}
