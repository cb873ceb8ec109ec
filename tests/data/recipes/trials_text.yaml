name: trials-text
cell: cells/test.yaml
trials: many
tree: {skill: _test_grip}
