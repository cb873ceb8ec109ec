# A minimal cell config for the recipe fixtures (only resolved by `cell check`, never opened).
name: test-cell
robot: {type: sim}
gripper: {type: sim}
poses:
  home: [0.3, 0.0, 0.4, 3.1416, 0.0, 0.0]
