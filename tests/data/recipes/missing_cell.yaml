name: missing-cell
description: Names a cell config that does not exist.
cell: cells/nowhere.yaml
tree: {skill: _test_grip}
