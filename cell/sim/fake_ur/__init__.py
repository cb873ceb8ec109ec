"""A protocol-level fake UR5e controller with a Robotiq gripper, served from its own process.

It speaks what the real ur_rtde 1.6.5 client checks: RTDE on 30004 (version, recipes, a continuous data
stream), the script port 30003 (the uploaded rtde_control program starts the command interpreter), the
dashboard on 29999, and the Robotiq URCap socket on 63352. Behind them: UR5e kinematics
(`cell.kinematics`), trapezoidal motion, a wrist F/T sensor and injectable faults (see `server`).

Run it with ``python -m cell.sim.fake_ur --host 127.0.0.N`` or ``cell sim fake-ur --host 127.0.0.N``; tests
use `control.start_fake`, which picks a free loopback alias and returns a handle on the control port.
"""
