"""The simulated cell: Robot, Gripper, Camera, Operator and Clock over one MuJoCo world (cell.sim).

`open_sim_cell(config, seed)` builds the world from the cell config (frames ``warehouse``, ``hole_<terminal>``
and the fixed cameras' frames; the ``sim:`` block; device options) and returns a `Cell` whose ``truth`` is
the simulator's ground truth.

Time is lockstep: only ``cell.clock.advance(dt)`` steps physics (several mj_steps), so a run is
deterministic for a seed and faster than real time; ``sim.realtime: true`` (or ``CELL_SIM_REALTIME=1`` in the
environment) paces it to the wall clock for watching. Devices never step physics themselves — except a blocking (``asynchronous=False``) robot move,
which advances the shared clock until the motion ends, as time would pass on a real cell.

Robot semantics (ur_rtde-like): move_l/move_j plan a trapezoidal trajectory (Cartesian line + slerp, or
joint-space line) checked with UR5e IK at plan time along the whole path; the mocap target follows it as the
clock advances and the hand follows the target through a weld, so `tcp_pose` (actual) lags the command
slightly. `tcp_force` is the external wrench on the gripper's fingers — the force the environment exerts on
the tool, base frame, torque about the TCP — minus the `zero_ft_sensor` offset (an upward push on the tool,
e.g. a tip caught on a rim during a downward move, reads +Fz). A force above ``protective_stop_force`` stops
the robot (protective stop) until `unlock_protective_stop()`.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from cell import kinematics as kin
from cell import safety
from cell.config import CellConfig
from cell.devices.base import Camera, Cell, Clock, Frame, Gripper, Operator, Robot
from cell.errors import ConfigError, DeviceError, EmergencyStop, UnreachableError
from cell.geometry import inv, pose_to_T, T_to_pose
from cell.sim import motion
from cell.sim.parts.cameras import intrinsics
from cell.sim.parts.gripper import KP as FINGER_KP
from cell.sim.randomize import sample_scene
from cell.sim.scene import build_mjcf
from cell.sim.settings import SimCameraOptions, SimGripperOptions, SimRobotOptions, SimSettings, parse
from cell.sim.world import GroundTruth, World

#: A typical UR5e working configuration (elbow up, wrist down, arm towards +x): the IK seed at start.
Q_WORKING = np.array([np.pi, -1.9, 1.9, -1.57, -1.57, 0.0])
#: Largest joint change between two IK samples of a move_l path before it counts as a flip (rad).
MAX_JOINT_STEP = 0.5


# --- connection -------------------------------------------------------------------------------

class _PartOfTheWorld:
    """The connection of a simulated device: it is part of the world, so it is open from the start;
    `connect`/`disconnect` only say whether it takes commands, as the real adapters' lifecycle does."""

    _connected = True

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _require_connected(self, device: str) -> None:
        """DeviceError naming ``device`` when a command comes while disconnected."""
        if not self._connected:
            raise DeviceError(device, "not connected; call connect()")


# --- clock ------------------------------------------------------------------------------------

class SimClock(Clock):
    """Sim time; `advance` steps physics. ``realtime`` paces it to wall time (for watching)."""

    def __init__(self, world: World, realtime: bool = False):
        self._world = world
        self._t0 = world.time
        self.realtime = realtime
        self._wall0: float | None = None

    def now(self) -> float:
        return self._world.time - self._t0

    def advance(self, dt: float) -> None:
        if dt < 0:
            raise ValueError("the clock only moves forward")
        self._world.step(dt)
        if self.realtime:
            if self._wall0 is None:
                self._wall0 = time.monotonic() - self.now()
            delay = self._wall0 + self.now() - time.monotonic()
            if delay > 0:
                time.sleep(delay)


# --- robot ------------------------------------------------------------------------------------

class SimRobot(_PartOfTheWorld, Robot):
    """A UR5e-like arm whose hand is the gripper body welded to a mocap target."""

    name = "robot"

    def __init__(self, world: World, clock: SimClock, opts: SimRobotOptions, limits: safety.Limits,
                 q_start: np.ndarray):
        super().__init__(limits)
        self._w = world
        self._clock = clock
        self.opts = opts
        self.T_flange_tcp = pose_to_T(opts.tcp_offset)
        self._q_cmd = np.asarray(q_start, float)
        T = self._fk_tcp(self._q_cmd)
        self._p_cmd, self._quat_cmd = T[:3, 3].copy(), motion.quat_from_R(T[:3, :3])
        self._q_actual = self._q_cmd.copy()
        self._mode = "idle"  # idle | path | speed | servo | brake
        self._still = False  # idle and the target velocity already zeroed
        self._path: Any = None
        self._t_start = 0.0
        self._progress = 1.0
        self._v_lin = np.zeros(3)  # commanded TCP velocity (m/s), tracked for speed_l and stop_l
        self._v_ang = np.zeros(3)
        self._speed_cmd = np.zeros(6)
        self._speed_accel = 0.5
        self._speed_until: float | None = None
        self._servo_goal: tuple[np.ndarray, np.ndarray] | None = None
        self._brake_decel = 10.0
        self._ft_offset = np.zeros(6)
        self._protective = False
        self._protective_reason = ""
        self._estop = False
        self._dout: dict[int, bool] = {}
        self._din: dict[int, bool] = {}
        world.set_target_quat(self._p_cmd, self._quat_cmd)
        world.add_controller(self._plan)
        world.add_post_step(self._after_tick)

    # --- kinematics ---------------------------------------------------------------------------
    def _fk_tcp(self, q: np.ndarray) -> np.ndarray:
        return kin.fk(q) @ self.T_flange_tcp

    def _ik_tcp(self, T_base_tcp: np.ndarray, q_near: np.ndarray) -> np.ndarray:
        return kin.ik(T_base_tcp @ inv(self.T_flange_tcp), q_near)

    def _T(self, p: np.ndarray, quat: np.ndarray) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = motion.R_from_quat(quat)
        T[:3, 3] = p
        return T

    # --- lifecycle ----------------------------------------------------------------------------
    def status(self) -> str:
        state = "emergency stopped" if self._estop else "protective stop" if self._protective else self._mode
        return f"sim UR5e, {state}"

    def _ready(self) -> None:
        self._require_connected("robot")
        if self._estop:
            raise EmergencyStop("robot: emergency stop is engaged; reset it before moving")
        if self._protective:
            raise DeviceError("robot", f"protective stop ({self._protective_reason}); unlock it before moving")

    # --- commands -----------------------------------------------------------------------------
    def _sync_q(self) -> None:
        """Joints of the commanded pose, nearest the last known ones (after an interrupted path)."""
        try:
            self._q_cmd = self._ik_tcp(self._T(self._p_cmd, self._quat_cmd), self._q_cmd)
        except UnreachableError:
            pass

    def _move_l(self, pose: np.ndarray, speed: float, accel: float, asynchronous: bool) -> None:
        self._ready()
        self._sync_q()
        T1 = pose_to_T(pose)
        q1 = motion.quat_from_R(T1[:3, :3])
        path = motion.LinearPath(self._p_cmd, self._quat_cmd, T1[:3, 3], q1, speed, accel)
        q_prev = self._q_cmd.copy()
        n = max(2, self.opts.path_check_samples)
        for i in range(1, n + 1):
            u = i / n
            p, qu = path.at_u(u)
            try:
                q = self._ik_tcp(self._T(p, qu), q_prev)
            except UnreachableError:
                raise UnreachableError(
                    f"robot: move_l to {np.round(pose, 4).tolist()} leaves the UR5e's reach at {u:.0%} of the path "
                    f"(at {np.round(p, 3).tolist()} m); choose a target or path closer to the base") from None
            if np.max(np.abs(q - q_prev)) > MAX_JOINT_STEP:
                raise UnreachableError(
                    f"robot: move_l to {np.round(pose, 4).tolist()} passes through a wrist or shoulder singularity "
                    f"near {u:.0%} of the path; use move_j or a different orientation")
            q_prev = q
        self._start(path, "path")
        self._q_goal = q_prev
        if not asynchronous:
            self._wait()

    def _move_j(self, q: np.ndarray, speed: float, accel: float, asynchronous: bool) -> None:
        self._ready()
        self._sync_q()
        if np.any(q < kin.Q_MIN) or np.any(q > kin.Q_MAX):
            raise UnreachableError(f"robot: joint target {np.round(q, 3).tolist()} is outside the joint limits ±2π")
        T1 = self._fk_tcp(q)
        safety.check_pose(T_to_pose(T1), self.limits)  # the reached TCP pose must lie in the workspace
        path = motion.JointPath(self._q_cmd, q, speed, accel, self._fk_tcp)
        self._start(path, "path")
        self._q_goal = np.asarray(q, float)
        if not asynchronous:
            self._wait()

    def _start(self, path: Any, mode: str) -> None:
        self._path = path
        self._t_start = self._w.time
        self._mode = mode
        self._progress = 0.0

    def _wait(self) -> None:
        while not self.motion_done():
            self._clock.advance(0.02)
            if self._protective or self._estop:
                break

    def _speed_l(self, twist: np.ndarray, accel: float, time_s: float) -> None:
        self._ready()
        if self._mode != "speed":
            self._mode = "speed"
            self._path = None
        self._speed_cmd = np.asarray(twist, float)
        self._speed_accel = max(accel, 1e-3)
        self._speed_until = self._w.time + time_s if time_s > 0 else None

    def _servo_l(self, pose: np.ndarray, speed: float, accel: float, time_s: float, lookahead_time: float,
                 gain: float) -> None:
        self._ready()
        T = pose_to_T(pose)
        try:
            self._ik_tcp(T, self._q_cmd)
        except UnreachableError:
            raise UnreachableError(f"robot: servo_l target {np.round(pose, 4).tolist()} is out of reach") from None
        self._servo_goal = (T[:3, 3].copy(), motion.quat_from_R(T[:3, :3]))
        self._mode = "servo"
        self._path = None

    def _stop_l(self, decel: float) -> None:
        if self._mode in ("idle", "brake"):
            return
        self._mode = "brake"
        self._path = None
        self._brake_decel = max(decel, 1e-3)

    # --- control: planned once per clock tick, applied before every mj_step ----------------------
    def _plan(self, w: World, n: int):
        if self._mode == "idle":
            if not self._still:
                self._v_lin = np.zeros(3)
                self._v_ang = np.zeros(3)
                self._still = True
            return None  # the target holds still: nothing to write
        self._still = False
        if self._mode != "path":
            return self._control_step  # velocity modes integrate step by step
        dt = w.dt
        P, Q, U = self._path.at_many(w.time + dt * np.arange(1, n + 1) - self._t_start)
        prev_p, prev_q = (P[-2], Q[-2]) if n >= 2 else (self._p_cmd, self._quat_cmd)
        self._p_cmd, self._quat_cmd, self._progress = P[-1].copy(), Q[-1].copy(), float(U[-1])
        self._track_velocity(prev_p, prev_q, dt)
        if U[-1] >= 1.0:
            self._mode = "idle"
            self._q_cmd = self._q_goal
        pos, quat, i = w.data.mocap_pos, w.data.mocap_quat, w.mocap

        def per_step(k: int) -> None:
            pos[i] = P[k]
            quat[i] = Q[k]

        return per_step

    def _track_velocity(self, p_old: np.ndarray, q_old: np.ndarray, dt: float) -> None:
        """Commanded TCP velocity from the last two targets (for stop_l braking and speed_l continuity)."""
        self._v_lin = (self._p_cmd - p_old) / dt
        # angular velocity from q_new ⊗ conj(q_old) ≈ [1, ω·dt/2] (vector part, written out for speed)
        w1, x1, y1, z1 = self._quat_cmd
        w2, x2, y2, z2 = q_old
        sgn = 2.0 / dt if (w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2) >= 0 else -2.0 / dt
        self._v_ang = sgn * np.array([-w1 * x2 + x1 * w2 - y1 * z2 + z1 * y2,
                                      -w1 * y2 + x1 * z2 + y1 * w2 - z1 * x2,
                                      -w1 * z2 - x1 * y2 + y1 * x2 + z1 * w2])

    def _control_step(self, k: int) -> None:
        """speed_l / servo_l / stop_l: integrate the commanded target by one physics step."""
        w = self._w
        dt = w.dt
        t = w.time
        p_old, q_old = self._p_cmd, self._quat_cmd
        if self._mode == "speed":
            if self._speed_until is not None and t >= self._speed_until:
                self._speed_cmd = np.zeros(6)
            self._integrate_velocity(self._speed_cmd, self._speed_accel, dt)
            if self._speed_until is not None and t >= self._speed_until and not self._moving():
                self._mode = "idle"
        elif self._mode == "servo":
            goal_p, goal_q = self._servo_goal
            dp = goal_p - self._p_cmd
            step = self.limits.max_linear_speed * dt
            n = float(np.linalg.norm(dp))
            self._p_cmd = goal_p.copy() if n <= step else self._p_cmd + dp * (step / n)
            ang = motion.quat_angle(self._quat_cmd, goal_q)
            a_step = (self.limits.max_linear_speed / motion.ROT_RADIUS) * dt
            self._quat_cmd = goal_q.copy() if ang <= a_step else motion.slerp(self._quat_cmd, goal_q, a_step / ang)
            self._track_velocity(p_old, q_old, dt)
        elif self._mode == "brake":
            self._integrate_velocity(np.zeros(6), self._brake_decel, dt)
            if not self._moving():
                self._mode = "idle"
        w.set_target_quat(self._p_cmd, self._quat_cmd)

    def _moving(self) -> bool:
        return float(np.linalg.norm(self._v_lin)) > 1e-6 or float(np.linalg.norm(self._v_ang)) > 1e-5

    def _integrate_velocity(self, target: np.ndarray, accel: float, dt: float) -> None:
        v = np.concatenate([self._v_lin, self._v_ang * motion.ROT_RADIUS])
        goal = np.concatenate([target[:3], target[3:] * motion.ROT_RADIUS])
        dv = goal - v
        n = float(np.linalg.norm(dv))
        if n > accel * dt:
            dv *= accel * dt / n
        v = v + dv
        lin, ang = v[:3], v[3:] / motion.ROT_RADIUS
        self._p_cmd = self._p_cmd + lin * dt
        self._quat_cmd = motion.quat_mul(motion.rotvec_to_quat(ang * dt), self._quat_cmd)
        self._quat_cmd /= np.linalg.norm(self._quat_cmd)
        self._v_lin, self._v_ang = lin, ang

    def _after_tick(self, w: World) -> None:
        """Once per clock advance: protective stop on excess force, reach check in velocity modes."""
        if self._mode in ("speed", "servo", "brake"):
            T = self._T(self._p_cmd, self._quat_cmd)
            try:
                safety.check_pose(T_to_pose(T), self.limits)
                self._q_cmd = self._ik_tcp(T, self._q_cmd)
            except (UnreachableError, safety.SafetyError) as e:
                self._trip(f"{self._mode} motion left the workspace or reach: {e}")
        F = np.linalg.norm(self._raw_wrench()[:3])
        if F > self.opts.protective_stop_force and not self._protective:
            self._trip(f"{F:.0f} N at the tool exceeds {self.opts.protective_stop_force:.0f} N")

    def _trip(self, reason: str) -> None:
        self._protective = True
        self._protective_reason = reason
        self._mode = "idle"
        self._path = None
        self._v_lin[:] = 0
        self._v_ang[:] = 0

    # --- state ----------------------------------------------------------------------------------
    def motion_done(self) -> bool:
        return self._mode == "idle" or (self._mode == "servo" and self._servo_reached())

    def _servo_reached(self) -> bool:
        goal_p, goal_q = self._servo_goal
        return bool(np.linalg.norm(goal_p - self._p_cmd) < 1e-6 and motion.quat_angle(goal_q, self._quat_cmd) < 1e-6)

    def progress(self) -> float:
        return 1.0 if self._mode == "idle" else float(self._progress) if self._mode == "path" else 0.0

    def tcp_pose(self) -> np.ndarray:
        return T_to_pose(self._w.hand_T())

    def target_pose(self) -> np.ndarray:
        """The commanded TCP pose (where the mocap target is), UR pose vector."""
        return T_to_pose(self._T(self._p_cmd, self._quat_cmd))

    def joint_positions(self) -> np.ndarray:
        try:
            self._q_actual = self._ik_tcp(self._w.hand_T(), self._q_actual)
        except UnreachableError:
            pass  # the hand is a hair outside reach: report the last joints
        return self._q_actual.copy()

    def _raw_wrench(self) -> np.ndarray:
        return self._w.hand_wrench(self._w.hand_T()[:3, 3])

    def tcp_force(self) -> np.ndarray:
        return self._raw_wrench() - self._ft_offset

    def zero_ft_sensor(self) -> None:
        self._ft_offset = self._raw_wrench()

    def protective_stopped(self) -> bool:
        return self._protective

    def emergency_stopped(self) -> bool:
        return self._estop

    def unlock_protective_stop(self) -> None:
        """The dashboard's `unlock protective stop`."""
        self._protective = False
        self._protective_reason = ""

    def trigger_emergency_stop(self) -> None:
        """Press the (simulated) e-stop button: motion stops at once."""
        self._estop = True
        self._trip("emergency stop")
        self._protective = False

    def reset_emergency_stop(self) -> None:
        self._estop = False

    def set_digital_out(self, index: int, value: bool) -> None:
        self._dout[int(index)] = bool(value)

    def digital_out(self, index: int) -> bool:
        return self._dout.get(int(index), False)

    def digital_in(self, index: int) -> bool:
        return self._din.get(int(index), False)

    def set_digital_in(self, index: int, value: bool) -> None:
        """Drive a simulated input (tests, sim-only)."""
        self._din[int(index)] = bool(value)


# --- gripper ----------------------------------------------------------------------------------

class SimGripper(_PartOfTheWorld, Gripper):
    """Hand-E-like parallel gripper: 50 mm stroke, position control with a force limit."""

    name = "gripper"
    #: A move ended this far short of its target (m, per finger, on the side it came from) means the fingers
    #: stopped on an object. A finger pushed past its target (a bent wire pressing on it) is not blocked.
    BLOCKED = 0.0002
    #: A finger moving faster than this (m/s) is not held by an object.
    FREE_SPEED = 0.02

    def __init__(self, world: World, opts: SimGripperOptions, limits: safety.Limits):
        super().__init__(limits)
        self._w = world
        self.max_width = opts.max_width
        start = opts.max_width if opts.start_width is None else opts.start_width
        self._target = start / 2
        self._ref = start / 2
        self._dir = 0.0  # the last move's direction: +1 opening, -1 closing, 0 none yet
        self._rate = 0.05
        self._force = 20.0
        self._blocked = False
        self._set_force(self._force)
        world.data.qpos[world.finger_qadr] = start / 2
        world.data.ctrl[world.gripper_act] = start / 2
        world.add_controller(self._plan)

    def status(self) -> str:
        return f"sim Hand-E, width {self.width() * 1000:.1f} mm"

    def activate(self) -> None:
        """The sim gripper is active from the start; kept for the Robotiq-like lifecycle."""

    def _set_force(self, force: float) -> None:
        # one actuator drives both coupled fingers: 2F on the pair squeezes the object with F
        self._w.model.actuator_forcerange[self._w.gripper_act] = [-2 * force, 2 * force]

    def _move(self, width: float, speed: float, force: float) -> None:
        self._require_connected("gripper")
        self._target = float(np.clip(width, 0.0, self.max_width)) / 2
        if self._ramping():  # (a move to where the fingers already are keeps the last direction: a re-squeeze)
            self._dir = float(np.sign(self._target - self._ref))
        self._rate = max(speed, 1e-4) / 2
        self._force = max(force, 0.01)
        self._set_force(self._force)

    def _q(self) -> float:
        return float(self._w.data.qpos[self._w.finger_qadr])

    def _ramping(self) -> bool:
        return abs(self._ref - self._target) > 1e-9

    def _short(self) -> float:
        """How far (m, per finger) the fingers stand short of the target on the side the last move came from;
        0 at or past it."""
        return max(0.0, (self._target - self._q()) * self._dir)

    def _plan(self, w: World, n: int):
        """Once per tick: a ramp of finger targets at the commanded speed, or — once stopped short of the
        target on an object — a squeeze with exactly the set force (the forcerange clips it), as a Robotiq
        keeps its force on a detected object."""
        act = w.gripper_act
        if self._ramping():
            self._blocked = False
            step = self._rate * w.dt
            d = self._target - self._ref
            k = np.arange(1, n + 1)
            refs = self._ref + np.sign(d) * np.minimum(k * step, abs(d))
            self._ref = float(refs[-1]) if abs(refs[-1] - self._target) > 1e-12 else self._target
            ctrl = w.data.ctrl

            def per_step(i: int) -> None:
                ctrl[act] = refs[i]

            return per_step
        q = self._q()
        qd = float(w.data.qvel[w.finger_dof])
        err = q - self._target
        short = self._short()
        if not self._blocked and short > self.BLOCKED and abs(qd) < 1e-3:
            self._blocked = True  # stalled short of the target: an object is between the fingers
        elif self._blocked and (short < self.BLOCKED / 2 or abs(qd) > self.FREE_SPEED):
            # the object is gone (slipped out), or the stall was momentary (a finger opening past a wire that
            # brushed it): a finger moving this fast squeezes nothing, and squeezing on would fling it about
            self._blocked = False
        w.data.ctrl[act] = q - np.sign(err) * 3.0 * self._force / FINGER_KP if self._blocked else self._target
        return None

    def width(self) -> float:
        return 2 * self._q()

    def motion_done(self) -> bool:
        if self._ramping() or abs(float(self._w.data.qvel[self._w.finger_dof])) > 2e-3:
            return False
        return self._blocked or self._short() <= self.BLOCKED

    def object_detected(self) -> bool:
        return self.motion_done() and self._blocked


# --- cameras ----------------------------------------------------------------------------------

class SimCamera(_PartOfTheWorld, Camera):
    """A rendered camera: fixed at a cell frame or eye-in-hand through T_tcp_cam."""

    def __init__(self, name: str, world: World, opts: SimCameraOptions, T_base_cam: np.ndarray | None,
                 noise_std: float, rng: np.random.Generator, clock: SimClock | None = None):
        super().__init__(name)
        self._w = world
        self._clock = clock
        self.opts = opts
        self.width, self.height = opts.width, opts.height
        self.K = intrinsics(opts.width, opts.height, opts.fovy)
        self._T_fixed = T_base_cam
        self.T_tcp_cam = None if opts.T_tcp_cam is None else pose_to_T(opts.T_tcp_cam)
        self.noise_std = noise_std
        self._rng = rng

    def status(self) -> str:
        mount = "eye-in-hand" if self.T_tcp_cam is not None else "fixed"
        return f"sim camera {self.width}×{self.height}, {mount}"

    def T_base_cam(self) -> np.ndarray:
        if self.T_tcp_cam is not None:
            return self._w.hand_T() @ self.T_tcp_cam
        return self._T_fixed.copy()

    def grab(self) -> Frame:
        self._require_connected(f"camera {self.name}")
        rgb = self._w.render(self.name, self.width, self.height, "rgb")
        if self.noise_std > 0:
            noisy = rgb.astype(np.float32) + self._rng.normal(0.0, self.noise_std, rgb.shape).astype(np.float32)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        depth = None
        if self.opts.depth:
            depth = self._w.render(self.name, self.width, self.height, "depth")
            depth[depth >= 0.99 * self._w.model.vis.map.zfar * self._w.model.stat.extent] = 0.0
        return Frame(rgb=rgb, depth=depth, K=self.K.copy(), dist=np.zeros(5), T_base_cam=self.T_base_cam(),
                     stamp=self._clock.now() if self._clock else self._w.time, name=self.name)


# --- operator ---------------------------------------------------------------------------------

class SimOperator(Operator):
    """The operator's screwdriver: tightening clamps the wire if its tip is at least ``secure_depth`` in.

    `secure` returns True when the screw was tightened (always, for a known hole) — as a human operator
    would report. Whether the wire is actually held is known only to the ground truth
    (``cell.truth.is_secured``) and shows in the pull test, as on the real cell."""

    def __init__(self, world: World):
        self._w = world
        self.log: list[tuple[float, str, bool]] = []

    def secure(self, hole: str) -> bool:
        name = hole[5:] if hole.startswith("hole_") else hole
        if name not in self._w.info.terminals:
            raise ConfigError(f"operator: no hole {hole!r} in this cell; it has: "
                              f"{', '.join(self._w.info.terminals) or 'none'}")
        clamped = self._w.secure(name)
        self.log.append((self._w.time, name, clamped))
        return True


# --- opening the cell -------------------------------------------------------------------------

def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def with_overrides(config: CellConfig, overrides: dict[str, Any]) -> CellConfig:
    """A copy of ``config`` with ``overrides`` deep-merged in (e.g. ``{"cameras": {"top": {"width": 160}}}``)."""
    data = _deep_merge(config.model_dump(mode="python", exclude_none=False), overrides)
    try:
        new = CellConfig.model_validate(data)
    except Exception as e:  # noqa: BLE001 - re-raised as a one-line config error
        raise ConfigError(f"{config.path or config.name}: overrides make an invalid config: {e}") from None
    new._path, new._hash = config._path, config._hash
    return new


def _frames(config: CellConfig) -> dict[str, np.ndarray]:
    return {name: config.named_frame(name) for name in config.frames}


def open_sim_cell(config: CellConfig, seed: int = 0, overrides: dict[str, Any] | None = None,
                  resolution: tuple[int, int] | None = None) -> Cell:
    """Open the simulated cell of ``config`` with the world seeded by ``seed``.

    Args:
        config: a cell config whose robot is ``type: sim``.
        seed: seeds the one numpy Generator all randomisation (scene and camera noise) draws from.
        overrides: deep-merged into the config first (tests: smaller renders, another cable).
        resolution: (width, height) for every camera (tests), applied after ``overrides``.
    """
    if overrides:
        config = with_overrides(config, overrides)
    where = str(config.path or f"cell {config.name!r}")
    settings: SimSettings = parse(SimSettings, config.sim, where, "sim")
    robot_opts: SimRobotOptions = parse(SimRobotOptions, config.robot.model_dump(), where, "robot")
    gripper_opts: SimGripperOptions = parse(SimGripperOptions, config.gripper.model_dump(), where, "gripper")
    cam_opts: dict[str, SimCameraOptions] = {}
    for name, spec in config.cameras.items():
        opt = parse(SimCameraOptions, spec.model_dump(), where, f"cameras.{name}")
        if resolution is not None:
            opt = opt.model_copy(update={"width": int(resolution[0]), "height": int(resolution[1])})
        cam_opts[name] = opt
    frames = _frames(config)
    required = ["warehouse", *[f"hole_{t}" for t in settings.terminals],
                *[o.frame for o in cam_opts.values() if o.frame is not None]]
    missing = [f for f in required if f not in frames]
    if missing:
        raise ConfigError(f"{where}: frames: the sim cell needs frame(s) {', '.join(missing)}; "
                          f"defined: {', '.join(frames) or 'none'}")

    rng = np.random.default_rng(seed)
    sample = sample_scene(settings, rng, seed)
    noise_rngs = rng.spawn(len(cam_opts))

    T_flange_tcp = pose_to_T(robot_opts.tcp_offset)
    if robot_opts.q_start is not None:
        q_start = np.asarray(robot_opts.q_start, float)
    else:
        T_start = config.named_pose(robot_opts.start_pose)
        try:
            q_start = kin.ik(pose_to_T(T_start) @ inv(T_flange_tcp), Q_WORKING)
        except UnreachableError as e:
            raise ConfigError(f"{where}: poses.{robot_opts.start_pose}: the start pose is unreachable: {e}") from None
    T_tcp0 = kin.fk(q_start) @ T_flange_tcp

    xml, info = build_mjcf(sample, frames, T_tcp0, gripper_opts.max_width, cam_opts)
    world = World(xml, info, sample)
    realtime = settings.realtime or os.environ.get("CELL_SIM_REALTIME", "") not in ("", "0")
    clock = SimClock(world, realtime=realtime)
    robot = SimRobot(world, clock, robot_opts, config.limits, q_start)
    gripper = SimGripper(world, gripper_opts, config.limits)
    cameras = {name: SimCamera(name, world, opt, frames.get(opt.frame) if opt.frame else None,
                               sample.camera_noise_std, noise_rngs[i], clock)
               for i, (name, opt) in enumerate(cam_opts.items())}
    operator = SimOperator(world)
    world.step(settings.settle_time)  # let the cable come to rest before time starts
    clock._t0 = world.time
    truth = GroundTruth(world, cam_opts)
    truth.sampled["config_hash"] = config.content_hash
    return Cell(config=config, robot=robot, gripper=gripper, cameras=cameras, operator=operator, clock=clock,
                truth=truth, closers=[world.close])


# --- viewing (the `cell sim` commands) --------------------------------------------------------

def _instance_colours(names: list[str]) -> dict[str, tuple[int, int, int]]:
    fixed = {"table": (40, 40, 40), "gripper": (90, 90, 200), "warehouse": (120, 120, 120)}
    out = {}
    for i, n in enumerate(sorted(names)):
        hue = (i * 0.17) % 1.0
        import colorsys

        out[n] = fixed.get(n) or tuple(int(255 * c) for c in colorsys.hsv_to_rgb(hue, 0.9, 1.0))
    return out


def view_image(cell: Cell, camera: str, kind: str = "rgb") -> np.ndarray:
    """An RGB uint8 picture of what ``camera`` sees: the frame (``rgb``), depth as a colour map (``depth``,
    near = warm) or the ground-truth instance masks (``seg``)."""
    import cv2

    cam = cell.camera(camera)
    if kind == "rgb":
        return cam.grab().rgb
    if kind == "depth":
        depth = cam.grab().depth
        if depth is None:
            raise ConfigError(f"cameras.{camera}: depth is off for this camera (depth: false)")
        valid = depth > 0
        lo, hi = (float(np.percentile(depth[valid], 1)), float(np.percentile(depth[valid], 99))) if valid.any() \
            else (0.0, 1.0)
        norm = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        img = cv2.applyColorMap((255 * (1 - norm)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1].copy()
        img[~valid] = 0
        return img
    if kind == "seg":
        masks = cell.truth.masks(camera)
        colours = _instance_colours(list(masks))
        h, w = next(iter(masks.values())).shape if masks else (cam.height, cam.width)
        img = np.zeros((h, w, 3), np.uint8)
        for name, m in masks.items():
            img[m] = colours[name]
        return img
    raise ValueError(f"unknown view kind {kind!r}")


def describe(cell: Cell) -> list[tuple[str, str]]:
    """(part, description) rows for `cell sim info`."""
    world: World = cell.truth.world
    s = world.sample.settings
    m = world.model
    rows = [("world", f"timestep {s.timestep * 1000:g} ms, {m.nbody} bodies, {m.ngeom} geoms, "
                      f"{m.nflex} flex, {m.neq} equalities; seed {cell.truth.sampled.get('seed')}")]
    rows.append(("table", f"top at z = 0, colour {np.round(world.sample.table.rgb1, 2).tolist()}, "
                          f"texture {world.sample.table.texture}"))
    for name, c in zip(world.info.cables, world.sample.cables):
        pts = world.cable_points(name)
        rows.append((name, f"{c.length * 1000:.0f} mm × {c.diameter * 1000:.1f} mm, {len(pts)} vertices, "
                           f"E {c.young:.2g} Pa, tip bend {c.tip_bend_deg:.1f}°, clamped at "
                           f"{np.round(pts[0], 3).tolist()}, tip at {np.round(pts[-1], 3).tolist()}"))
        if name in world.info.connectors:
            rows.append((world.info.connectors[name],
                         f"connector {np.round(np.asarray(c.connector.size) * 1000, 1).tolist()} mm on {name}'s tip"))
    for t, ts in s.terminals.items():
        T = world.hole_T(t)
        rows.append((t, f"hole {ts.hole_size * 1000:.1f} mm square, {ts.hole_depth * 1000:.0f} mm deep, screw "
                        f"{ts.screw_intrusion * 1000:.1f} mm into it at {ts.screw_depth * 1000:.0f} mm; entry at "
                        f"{np.round(T[:3, 3], 3).tolist()}, axis {np.round(T[:3, 2], 3).tolist()}"))
    g = cell.gripper
    rows.append(("gripper", f"parallel, {g.max_width * 1000:.0f} mm stroke, now {g.width() * 1000:.1f} mm"))
    rows.append(("robot", f"UR5e kinematics, TCP at {np.round(cell.robot.tcp_pose()[:3], 3).tolist()}"))
    for name, cam in cell.cameras.items():
        rows.append((f"camera {name}", f"{cam.status()}, fovy {cam.opts.fovy:g}°, at "
                                       f"{np.round(cam.T_base_cam()[:3, 3], 3).tolist()}"))
    return rows


def dataset_views(cell: Cell, rng: np.random.Generator):
    """Yield ``(camera name, Frame)`` for every camera of an open sim cell, for datasets and benchmarks.

    The gripper camera is first moved to a random pose around ``above_warehouse`` (±6 cm along x, ±4 cm along
    y, −4…+8 cm in height; one ``rng`` draw per view), stepping the clock until the move is done.
    """
    for name, camera in cell.cameras.items():
        if name == "gripper":
            pose = np.array(cell.pose("above_warehouse"), float)
            pose[:3] += rng.uniform([-0.06, -0.04, -0.04], [0.06, 0.04, 0.08])
            cell.robot.move_l(pose, 0.5, 2.0)
            for _ in range(300):
                if cell.robot.motion_done():
                    break
                cell.clock.advance(0.02)
        yield name, camera.grab()
