name: include-cycle
cell: cells/test.yaml
tree:
  include: subtrees/cycle_a.yaml
