# The default cell: a simulated UR5e + Hand-E-like gripper + three cameras over a MuJoCo world (cell.sim).
# Base frame = world frame; the table top is z = 0; metres, axis-angle radians (UR pose vectors).
# A TCP pose [x, y, z, pi, 0, 0] points the gripper straight down with its x axis along base +x: a grasped
# wire then lies along base x between the fingers, its tip pointing +x.
name: sim
description: Simulated wire-insertion cell (seed 001 layout) — warehouse, correction area, terminal block.
tick_hz: 50

robot:
  type: sim
  tcp_offset: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]   # flange → fingertip centre
  start_pose: home
  protective_stop_force: 80.0                   # N at the tool
gripper:
  type: sim
  max_width: 0.05                               # Hand-E stroke
cameras:
  gripper:                                      # eye-in-hand: T_base_cam = T_base_tcp · T_tcp_cam
    type: sim
    T_tcp_cam: [0.05, 0.0, -0.06, 0.0, 0.0, 1.570796]   # ahead of the palm, looking down; image up = TCP +x
    width: 640
    height: 480
    fovy: 60
  side:                                         # fixed, in the correction area, looking along −y at the tip
    type: sim
    frame: side_camera
    width: 640
    height: 480
    fovy: 40
  top:                                          # fixed, overlooking the table
    type: sim
    frame: top_camera
    width: 640
    height: 480
    fovy: 50
operator:
  type: sim

poses:
  home:            [0.30, -0.10, 0.30, 3.141593, 0.0, 0.0]
  above_warehouse: [0.40, -0.30, 0.22, 3.141593, 0.0, 0.0]   # gripper camera over the stored wire
  correction:      [0.28, -0.16, 0.12, 3.141593, 0.0, 0.0]   # a 3 cm stick-out tip sits in front of the side camera
  above_hole:      [0.31, -0.10, 0.03, 3.141593, 0.0, 0.0]   # a 3 cm stick-out tip 2 cm before the hole entry

frames:
  warehouse:       [0.15, -0.30, 0.0, 0.0, 0.0, 0.0]          # clamp of the stored wire; x along the wire
  hole_terminal_1: [0.36, -0.10, 0.03, 2.221441, 0.0, 2.221441] # hole entry; z into the hole (base +x), x up
  side_camera:     [0.31, 0.06, 0.12, 0.0, 2.221441, -2.221441] # OpenCV axes: z along base −y, y down
  top_camera:      [0.35, -0.15, 0.95, 3.141593, 0.0, 0.0]    # looking straight down

perception:
  segmenter: classical          # classical | learned (models/weights/cable_unet.pt); a skill's `method` overrides it

limits:
  workspace_min: [-0.1, -0.6, -0.005]
  workspace_max: [0.8, 0.5, 0.7]
  max_linear_speed: 0.5
  max_linear_accel: 2.0
  max_gripper_force: 140.0

sim:
  timestep: 0.002
  realtime: false
  table_rgb: [0.22, 0.24, 0.27]
  light_intensity: 0.7
  cable:
    length: 0.4
    diameter: 0.002
    vertices: 41
    young: 1.0e9
    rgb: [0.85, 0.12, 0.08]
    tip_bend_length: 0.02
  terminals:
    terminal_1:
      hole_size: 0.005
      hole_depth: 0.015
      screw_depth: 0.008
      screw_intrusion: 0.001
      secure_depth: 0.005
  randomize:                     # per-seed variation of the default cell (diameter stays 2 mm)
    cable_length: [0.36, 0.44]
    cable_curvature: [-0.8, 0.8]
    tip_bend_deg: [-20.0, 20.0]
    cable_rgb: false
    table_rgb: true
    table_texture: false
    light_intensity: [0.8, 1.2]
    light_offset: [-0.15, 0.15]
    camera_noise_std: [0.0, 2.0]
