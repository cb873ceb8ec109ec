# A real cell: UR5e (e-Series, PolyScope 5.x) + Robotiq 2F-85 on its URCap + three OAK cameras.
# Every value written as <...> is a placeholder: `cell devices check --cell ur5e_oak` names each one until it is
# set. Bring-up, calibration (intrinsics, hand-eye) and the checks before a first run: docs/hardware.md.
# Poses and frames must be taught on this cell (move the arm with the pendant, read the TCP pose); the values
# below are the simulated cell's and only a starting point. Metres, axis-angle radians, robot base frame.
name: ur5e_oak
description: UR5e + Robotiq 2F-85 + OAK cameras (gripper, side, top) — fill in the placeholders first.
tick_hz: 50

robot:
  type: ur
  host: "<robot controller IP>"                 # the controller's address on the cell network
  tcp_offset: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]   # flange → fingertip centre; measure it (docs/hardware.md)
  payload_kg: 1.0                               # gripper + camera + cable; weigh it
  payload_cog: [0.0, 0.0, 0.06]
  connect_timeout_s: 8.0
  command_timeout_s: 3.0
gripper:
  type: robotiq
  model: 2f-85                                  # host defaults to the robot's: the URCap serves port 63352
cameras:
  gripper:
    type: oak
    serial: "<OAK MxID of the wrist camera>"
    width: 1280
    height: 720
    T_tcp_cam: "<hand-eye calibration T_tcp_cam [x, y, z, rx, ry, rz]>"
  side:
    type: oak
    serial: "<OAK MxID of the side camera>"
    width: 1280
    height: 720
    T_base_cam: "<extrinsic calibration T_base_cam of the side camera>"
  top:
    type: oak
    serial: "<OAK MxID of the top camera>"
    width: 1280
    height: 720
    T_base_cam: "<extrinsic calibration T_base_cam of the top camera>"
operator:
  type: console

poses:
  home:            [0.30, -0.10, 0.30, 3.141593, 0.0, 0.0]
  above_warehouse: [0.40, -0.30, 0.22, 3.141593, 0.0, 0.0]
  correction:      [0.28, -0.16, 0.12, 3.141593, 0.0, 0.0]
  above_hole:      [0.31, -0.10, 0.03, 3.141593, 0.0, 0.0]

frames:
  warehouse:       [0.15, -0.30, 0.0, 0.0, 0.0, 0.0]
  hole_terminal_1: [0.36, -0.10, 0.03, 2.221441, 0.0, 2.221441]

limits:
  workspace_min: [-0.1, -0.6, -0.005]
  workspace_max: [0.8, 0.5, 0.7]
  max_linear_speed: 0.25                        # start slow on a real cell
  max_linear_accel: 1.0
  max_gripper_force: 100.0
