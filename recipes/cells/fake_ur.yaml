# The real-cell code path with no hardware: a UR5e + Robotiq through their real clients (ur_rtde, the Robotiq
# socket) talking to the fake controller, and cameras replaying frames recorded from the simulated cell.
#   terminal 1:  cell sim fake-ur --host 127.0.0.42
#   terminal 2:  cell devices check --cell fake_ur && cell run recipes/smoke.yaml --cell fake_ur --trials 1
# Poses, frames and limits are those of recipes/cells/sim.yaml (same layout), in metres and axis-angle radians.
name: fake_ur
description: UR5e + Robotiq 2F-85 on the fake UR controller (loopback), replayed cameras.
tick_hz: 50

robot:
  type: ur
  host: 127.0.0.42                              # loopback only: the fake controller
  tcp_offset: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]   # flange → fingertip centre
  connect_timeout_s: 8.0
  command_timeout_s: 3.0
gripper:
  type: robotiq                                 # the URCap socket on the robot's host, port 63352
  model: 2f-85
cameras:
  gripper:                                      # eye-in-hand: T_base_cam = T_base_tcp · T_tcp_cam
    type: replay
    source: replay/gripper
    calibration: replay/gripper/intrinsics.yaml
    T_tcp_cam: [-0.02, 0.06, -0.11, 0.686294, -0.096447, 1.610026]
  side:
    type: replay
    source: replay/side
    calibration: replay/side/intrinsics.yaml
    frame: side_camera
  top:
    type: replay
    source: replay/top
    calibration: replay/top/intrinsics.yaml
    frame: top_camera
operator:
  type: console
  timeout_s: 120

poses:
  home:            [0.30, -0.10, 0.30, 3.141593, 0.0, 0.0]
  above_warehouse: [0.40, -0.30, 0.22, 3.141593, 0.0, 0.0]
  correction:      [0.28, -0.16, 0.12, 3.141593, 0.0, 0.0]
  above_hole:      [0.31, -0.10, 0.03, 3.141593, 0.0, 0.0]

frames:
  warehouse:       [0.15, -0.30, 0.0, 0.0, 0.0, 0.0]
  hole_terminal_1: [0.36, -0.10, 0.03, 2.221441, 0.0, 2.221441]
  side_camera:     [0.31, 0.06, 0.12, 0.0, 2.221441, -2.221441]
  top_camera:      [0.35, -0.15, 0.95, 3.141593, 0.0, 0.0]

limits:
  workspace_min: [-0.1, -0.6, -0.005]
  workspace_max: [0.8, 0.5, 0.7]
  max_linear_speed: 0.5
  max_linear_accel: 2.0
  max_gripper_force: 140.0
