name: trials
cell: cells/test.yaml
trials: 0
tree: {skill: _test_grip}
