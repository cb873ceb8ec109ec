# The baseline: the tip is assumed straight ahead of the fingers at the grasp distance, as a plain
# pick-and-insert program would. correct_tip still measures (and logs) what it would have corrected.
name: insert-wire-no-correction
description: Baseline without tip correction — insert assuming the wire sticks out straight from the fingers.
cell: sim
trials: 20
params:
  grasp_distance: 0.03
tree:
  include: subtrees/insert_wire.yaml
  with: {grasp_distance: $grasp_distance, correct_position: false, correct_orientation: false}
