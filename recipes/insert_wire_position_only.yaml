# Seed 001's "position only" case: the tip offset (dx, dy, dz) is corrected, its direction is not.
name: insert-wire-position-only
description: Like insert-wire, but only the tip position is corrected (no rotation about the tip).
cell: sim
trials: 20
params:
  grasp_distance: 0.03
tree:
  include: subtrees/insert_wire.yaml
  with: {grasp_distance: $grasp_distance, correct_position: true, correct_orientation: false}
