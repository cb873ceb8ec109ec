# Seed 001's DLO-in-hole sequence as one sub-tree: scan → grasp → correct the tip → insert → the operator
# secures the wire → pull test → release → retreat. The three insert_wire*.yaml recipes include it and differ
# only in which part of the tip correction they apply (position, orientation).
description: Scan, grasp, correct, insert, secure, pull-test, release and retreat one wire.
params:
  hole: terminal_1             # hole_<hole> frame of the cell config
  grasp_distance: 0.03         # m of wire between the fingers and the tip
  correct_position: true       # apply dx, dy, dz (eq. 5)
  correct_orientation: true    # apply α, β (eq. 6)
  views: 5                     # gripper-camera images of the scan
  baseline: 0.04               # m spanned by the scan views
  colour: [0.85, 0.12, 0.08]   # the target wire's colour (RGB 0–1)
  grasp_attempts: 2
  insert_timeout_s: 30
  pull_threshold_n: 2.0        # axial force that proves the wire is held
tree:
  sequence:
    name: insert wire
    children:
      - skill: scan_cable
        with: {views: $views, baseline: $baseline, rule: colour, colour: $colour}
      - retry:
          name: grasp (retried)
          attempts: $grasp_attempts
          child: {skill: grasp, with: {distance_from_tip: $grasp_distance}}
      - skill: correct_tip
        with: {position: $correct_position, orientation: $correct_orientation}
      - timeout:
          seconds: $insert_timeout_s
          child: {skill: insert, with: {hole: $hole}}
      - skill: secure
        with: {hole: $hole}
      - skill: pull_test
        with: {hole: $hole, force_threshold: $pull_threshold_n, distance: 0.01}
      - skill: release
      - skill: retreat
        with: {lift: 0.05}
