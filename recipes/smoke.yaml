# Exercises the whole core on the simulated cell: motion, gripper, every camera, waiting on the cell clock.
# `cell run recipes/smoke.yaml --trials 3` is the main job of the README; `cell show RUN` lists its attempts
# and the PNGs it captured.
name: smoke
description: Move home, open, capture from every camera, move over the warehouse, close, settle, return home.
cell: sim
trials: 3
params:
  speed: 0.25        # TCP speed of the moves, m/s
  settle_s: 0.5      # cell seconds to wait with the gripper closed
tree:
  sequence:
    name: smoke
    children:
      - skill: move_to
        name: go home
        with: {pose: home, speed: $speed}
      - skill: gripper
        name: open gripper
        with: {action: open}
      - skill: capture
        name: capture gripper
        with: {camera: gripper}
      - skill: capture
        name: capture side
        with: {camera: side}
      - skill: capture
        name: capture top
        with: {camera: top}
      - skill: move_to
        name: go above warehouse
        with: {pose: above_warehouse, speed: $speed}
      - skill: gripper
        name: close gripper
        with: {action: close}
      - skill: wait
        name: settle
        with: {seconds: $settle_s}
      - skill: move_to
        name: return home
        with: {pose: home, speed: $speed}
