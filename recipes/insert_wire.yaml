# Seed 001 (DLO-in-hole) on the simulated cell with the full tip correction: position (dx, dy, dz, eq. 5) and
# orientation (α, β, eq. 6). `cell run recipes/insert_wire.yaml --trials 20` prints the per-trial table and
# the success rate with its 95 % Wilson interval. See docs/insert_wire.md.
name: insert-wire
description: Grasp a 2 mm wire, correct its tip position and direction with two cameras, insert it into the 5 mm hole, secure and pull-test it.
cell: sim
trials: 20
params:
  grasp_distance: 0.03
tree:
  include: subtrees/insert_wire.yaml
  with: {grasp_distance: $grasp_distance, correct_position: true, correct_orientation: true}
