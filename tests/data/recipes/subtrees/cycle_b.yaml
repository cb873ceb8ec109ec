tree:
  include: cycle_a.yaml
