"""The fake controller's arm: UR5e kinematics, trapezoidal motion, stops, a wrist F/T sensor and faults.

Motion is evaluated analytically from the wall clock (`time.monotonic`) whenever the state is read, so
no physics thread is needed: a move is a path (joint line for moveJ, Cartesian line with slerp for moveL)
timed by a trapezoidal speed profile s(t) (accelerate at ``a``, cruise at ``v``, decelerate at ``a``;
triangular when too short to reach ``v``). A stop replaces the profile by a constant deceleration from the
current path speed. speedL integrates a twist that ramps at ``a``; servoL tracks its target with a
first-order lag of ``lookahead_time``. For moveL a rotation counts as an arc of `ROT_RADIUS` metres, so a
pure rotation also gets a finite duration.

The wrench at the TCP (base frame, N and N·m) is an injected external wrench plus, when a contact plane
is set, a spring ``k·(z_plane − z)`` pushing up while the TCP is below the plane; `zero_ft` stores the
current reading as the offset, as the controller's zero_ftsensor() does.

This module is also the emulation of ur_rtde's control script: `Script.handle` runs one command from the
input registers with the handshake the client expects (1 ready → command → 2 done → 0 clear → 1).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from cell import kinematics
from cell.errors import UnreachableError
from cell.geometry import interpolate_pose, pose_error, pose_to_T, T_to_pose

HOME_Q = (math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)
ROT_RADIUS = 0.1  # m: a rotation of θ rad counts as θ·ROT_RADIUS metres of path for moveL timing

# UR constants (RTDE docs)
RUNTIME_STOPPED, RUNTIME_PLAYING = 1, 2
ROBOT_MODE_POWER_OFF, ROBOT_MODE_IDLE, ROBOT_MODE_RUNNING = 3, 5, 7
SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP, SAFETY_ROBOT_EMERGENCY_STOP = 1, 3, 7
SAFETY_BIT_NORMAL, SAFETY_BIT_PROTECTIVE, SAFETY_BIT_ROBOT_ESTOP, SAFETY_BIT_ESTOP = 0, 2, 6, 7

# ur_rtde script command ids (input_int_register_0)
CMD = {"moveJ": 1, "moveJ_IK": 2, "moveL": 3, "moveL_FK": 4, "forceMode": 6, "forceModeStop": 7,
       "zeroFtSensor": 8, "speedJ": 9, "speedL": 10, "servoJ": 11, "servoC": 12, "speedStop": 15,
       "servoStop": 16, "setPayload": 17, "teachMode": 18, "endTeachMode": 19, "servoL": 24, "setTcp": 29,
       "protectiveStop": 31, "stopL": 33, "stopJ": 34, "setWatchdog": 35, "fk": 43, "fkDefault": 44,
       "ik": 46, "ikDefault": 30, "isSteady": 47, "getActualToolFlangePose": 58, "stopScript": 255}
REALTIME = {CMD[n] for n in ("speedJ", "speedL", "servoJ", "servoC", "servoL", "forceMode", "setWatchdog")}


class Profile:
    """Path coordinate s(t) (metres or radians) as constant-acceleration phases from ``t0``."""

    def __init__(self, t0: float, s0: float, v0: float, phases: list[tuple[float, float]]):
        self.t0, self.s0, self.v0 = t0, s0, v0
        self.phases = phases  # (duration, acceleration)
        self.duration = sum(d for d, _ in phases)

    @classmethod
    def trapezoid(cls, t0: float, length: float, v: float, a: float) -> "Profile":
        v, a = max(v, 1e-6), max(a, 1e-6)
        if length <= 0:
            return cls(t0, 0.0, 0.0, [])
        t_acc = v / a
        if a * t_acc * t_acc >= length:  # triangular: never reaches v
            t_acc = math.sqrt(length / a)
            return cls(t0, 0.0, 0.0, [(t_acc, a), (t_acc, -a)])
        t_flat = (length - a * t_acc * t_acc) / v
        return cls(t0, 0.0, 0.0, [(t_acc, a), (t_flat, 0.0), (t_acc, -a)])

    @classmethod
    def brake(cls, t0: float, s0: float, v0: float, decel: float) -> "Profile":
        decel = max(decel, 1e-6)
        return cls(t0, s0, v0, [(abs(v0) / decel, -math.copysign(decel, v0) if v0 else 0.0)])

    def at(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) at wall time t."""
        s, v, rest = self.s0, self.v0, max(0.0, t - self.t0)
        for dur, acc in self.phases:
            dt = min(rest, dur)
            s += v * dt + 0.5 * acc * dt * dt
            v += acc * dt
            rest -= dt
            if rest <= 0:
                break
        return s, (v if t - self.t0 < self.duration else 0.0)

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.duration


@dataclass
class PathMotion:
    """moveJ (joint line) or moveL (Cartesian line): a start, a target and a profile over length."""

    kind: str  # "joint" | "linear"
    start: np.ndarray  # q (joint) or TCP pose (linear)
    target: np.ndarray
    length: float
    profile: Profile
    asynchronous: bool

    def fraction(self, t: float) -> tuple[float, float]:
        s, v = self.profile.at(t)
        return (1.0, 0.0) if self.length <= 0 else (min(1.0, s / self.length), v)


@dataclass
class SpeedMotion:
    twist: np.ndarray  # target twist (base frame) m/s, rad/s
    accel: float
    until: float | None  # wall time to stop (speedL's time argument), None = until told otherwise
    current: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass
class ServoMotion:
    target: np.ndarray  # TCP pose
    lookahead: float


class Arm:
    """State of the simulated UR5e; every public method takes the lock (servers call from many threads)."""

    def __init__(self, q0=HOME_Q, contact_z: float | None = None, contact_stiffness: float = 5000.0):
        self.lock = threading.RLock()
        self.q = np.asarray(q0, dtype=float)
        self.qd = np.zeros(6)
        self.tcp_offset = np.zeros(6)
        self.tcp_speed = np.zeros(6)
        self.motion: PathMotion | SpeedMotion | ServoMotion | None = None
        self.t_last = time.monotonic()
        self.t_start = self.t_last
        self.external_wrench = np.zeros(6)
        self.contact_z = contact_z
        self.contact_stiffness = contact_stiffness
        self.ft_offset = np.zeros(6)
        self.runtime_state = RUNTIME_STOPPED
        self.protective_stop = False
        self.estop = False
        self.powered = True
        self.digital_out = 0
        self.digital_in = 0
        self.async_running = False
        self.async_wr_count = 0
        self.async_op_id = 0
        self.async_register = 0
        self.fault_message = ""

    # --- kinematics ---------------------------------------------------------------------------
    def tcp_pose(self) -> np.ndarray:
        return kinematics.fk_pose(self.q, self.tcp_offset)

    def _ik(self, pose: np.ndarray, q_near: np.ndarray) -> np.ndarray:
        return kinematics.ik_pose(pose, q_near, self.tcp_offset)

    # --- time ---------------------------------------------------------------------------------
    #: the arm state is advanced at most this often (s): IK per update costs milliseconds in Python, and a
    #: client streaming servoL at 500 Hz must not make the fake fall behind its input
    MIN_UPDATE_DT = 0.004

    def update(self, now: float | None = None, force: bool = False) -> None:
        """Advance the arm to ``now`` (wall clock)."""
        with self.lock:
            now = time.monotonic() if now is None else now
            dt = now - self.t_last
            if dt <= 0 or (dt < self.MIN_UPDATE_DT and not force):
                return
            pose_before = self.tcp_pose()
            q_before = self.q.copy()
            m = self.motion
            if isinstance(m, PathMotion):
                u, _ = m.fraction(now)
                if m.kind == "joint":
                    self.q = m.start + (m.target - m.start) * u
                else:
                    self._follow(interpolate_pose(m.start, m.target, u))
                if m.profile.done(now):
                    self.motion = None
                    self._async_finished()
            elif isinstance(m, SpeedMotion):
                goal = np.zeros(6) if (m.until is not None and now >= m.until) else m.twist
                step = goal - m.current
                n = float(np.linalg.norm(step))
                if n > m.accel * dt:
                    step *= m.accel * dt / n
                m.current = m.current + step
                T = pose_to_T(pose_before)
                T[:3, 3] += m.current[:3] * dt
                T[:3, :3] = Rotation.from_rotvec(m.current[3:] * dt).as_matrix() @ T[:3, :3]
                self._follow(T_to_pose(T))
                if not np.any(goal) and not np.any(m.current):
                    self.motion = None
            elif isinstance(m, ServoMotion):
                alpha = min(1.0, dt / max(m.lookahead, dt))
                self._follow(interpolate_pose(pose_before, m.target, alpha))
            self.qd = (self.q - q_before) / dt
            pose_after = self.tcp_pose()
            self.tcp_speed = np.concatenate([(pose_after[:3] - pose_before[:3]) / dt,
                                             (Rotation.from_rotvec(pose_after[3:])
                                              * Rotation.from_rotvec(pose_before[3:]).inv()).as_rotvec() / dt])
            self.t_last = now

    def _follow(self, pose: np.ndarray) -> None:
        """Move the joints to reach ``pose``; an unreachable pose on the way is a protective stop."""
        try:
            self.q = self._ik(pose, self.q)
        except UnreachableError:
            self.trigger_protective_stop("inverse kinematics failed on the path (singularity or out of reach)")

    # --- motions ------------------------------------------------------------------------------
    def _async_write(self, value: int) -> None:
        # the register layout of ur_rtde's script: | op id (24-30) | write count (16-22) | running (15) | progress |
        self.async_wr_count = (self.async_wr_count + 1) % 128
        if value == 0:
            self.async_op_id = (self.async_op_id + 1) % 128
        reg = self.async_wr_count * 65536 + self.async_op_id * 16777216
        if value >= 0:
            reg += (value & 0x7FFF) + 32768
        self.async_register = reg
        self.async_running = value >= 0

    def _async_finished(self) -> None:
        if self.async_running:
            self._async_write(-1)

    def move_j(self, q, v: float, a: float, asynchronous: bool) -> None:
        with self.lock:
            self.update(force=True)
            q = np.asarray(q, dtype=float)
            length = float(np.max(np.abs(q - self.q)))
            self.motion = PathMotion("joint", self.q.copy(), q, length,
                                     Profile.trapezoid(time.monotonic(), length, v, a), asynchronous)
            if asynchronous:
                self._async_write(0)

    def move_l(self, pose, v: float, a: float, asynchronous: bool) -> None:
        """Raises UnreachableError when the target has no IK solution (the real script halts then)."""
        with self.lock:
            self.update(force=True)
            pose = np.asarray(pose, dtype=float)
            self._ik(pose, self.q)
            start = self.tcp_pose()
            dp, dr = pose_error(start, pose)
            length = max(dp, dr * ROT_RADIUS)
            self.motion = PathMotion("linear", start, pose, length,
                                     Profile.trapezoid(time.monotonic(), length, v, a), asynchronous)
            if asynchronous:
                self._async_write(0)

    def speed_l(self, twist, a: float, duration: float) -> None:
        with self.lock:
            if not isinstance(self.motion, SpeedMotion):  # a stream of speedL only retargets
                self.update(force=True)
            now = time.monotonic()
            current = self.motion.current if isinstance(self.motion, SpeedMotion) else np.zeros(6)
            self.motion = SpeedMotion(np.asarray(twist, dtype=float), max(a, 1e-6),
                                      now + duration if duration > 0 else None, current)

    def servo_l(self, pose, lookahead: float) -> None:
        with self.lock:
            if isinstance(self.motion, ServoMotion):  # a stream of servoL only retargets
                self.motion.target = np.asarray(pose, dtype=float)
                self.motion.lookahead = max(lookahead, 0.03)
                return
            self.update(force=True)
            self.motion = ServoMotion(np.asarray(pose, dtype=float), max(lookahead, 0.03))

    def stop(self, decel: float) -> None:
        """stopL/stopJ/speedStop/servoStop: decelerate to rest at ``decel`` (m/s² or rad/s²)."""
        with self.lock:
            self.update(force=True)
            m, now = self.motion, time.monotonic()
            if isinstance(m, PathMotion):
                s, v = m.profile.at(now)
                m.profile = Profile.brake(now, s, v, decel)
            elif isinstance(m, SpeedMotion):
                m.twist = np.zeros(6)
                m.accel = max(decel, 1e-6)
            elif isinstance(m, ServoMotion):
                self.motion = None

    def halt(self) -> None:
        """Immediate stop (protective stop, e-stop, script stop)."""
        self.motion = None
        self.qd = np.zeros(6)
        self.tcp_speed = np.zeros(6)
        self._async_finished()

    @property
    def moving(self) -> bool:
        with self.lock:
            return self.motion is not None

    # --- faults -------------------------------------------------------------------------------
    def trigger_protective_stop(self, why: str = "protective stop") -> None:
        with self.lock:
            self.halt()
            self.protective_stop = True
            self.runtime_state = RUNTIME_STOPPED
            self.fault_message = why

    def trigger_estop(self) -> None:
        with self.lock:
            self.halt()
            self.estop = True
            self.runtime_state = RUNTIME_STOPPED
            self.fault_message = "emergency stop"

    def stop_program(self) -> None:
        with self.lock:
            self.update(force=True)
            self.halt()
            self.runtime_state = RUNTIME_STOPPED

    def clear_faults(self) -> None:
        with self.lock:
            self.protective_stop = False
            self.estop = False
            self.fault_message = ""

    def start_program(self) -> bool:
        """The uploaded script starts, unless a stop is active (as on the real controller)."""
        with self.lock:
            if self.protective_stop or self.estop or not self.powered:
                return False
            self.runtime_state = RUNTIME_PLAYING
            return True

    # --- sensors ------------------------------------------------------------------------------
    def raw_wrench(self) -> np.ndarray:
        w = self.external_wrench.copy()
        if self.contact_z is not None:
            z = self.tcp_pose()[2]
            if z < self.contact_z:
                w[2] += self.contact_stiffness * (self.contact_z - z)
        return w

    def tcp_force(self) -> np.ndarray:
        return self.raw_wrench() - self.ft_offset

    def zero_ft(self) -> None:
        with self.lock:
            self.ft_offset = self.raw_wrench()

    # --- RTDE outputs -------------------------------------------------------------------------
    def safety_mode(self) -> int:
        if self.estop:
            return SAFETY_ROBOT_EMERGENCY_STOP
        return SAFETY_PROTECTIVE_STOP if self.protective_stop else SAFETY_NORMAL

    def safety_status_bits(self) -> int:
        if self.estop:
            return (1 << SAFETY_BIT_ROBOT_ESTOP) | (1 << SAFETY_BIT_ESTOP)
        if self.protective_stop:
            return 1 << SAFETY_BIT_PROTECTIVE
        return 1 << SAFETY_BIT_NORMAL

    def robot_mode(self) -> int:
        if self.estop or not self.powered:
            return ROBOT_MODE_POWER_OFF
        return ROBOT_MODE_RUNNING if not self.protective_stop else ROBOT_MODE_IDLE

    def outputs(self, registers: dict[str, float | int]) -> dict[str, object]:
        """Every output variable the fake knows, by RTDE name (unknown names read as zero)."""
        with self.lock:
            self.update()
            pose = self.tcp_pose()
            running = self.runtime_state == RUNTIME_PLAYING
            return {
                "timestamp": time.monotonic() - self.t_start,
                "actual_q": tuple(self.q), "target_q": tuple(self.q),
                "actual_qd": tuple(self.qd), "target_qd": tuple(self.qd),
                "actual_TCP_pose": tuple(pose), "target_TCP_pose": tuple(pose),
                "actual_TCP_speed": tuple(self.tcp_speed), "target_TCP_speed": tuple(self.tcp_speed),
                "actual_TCP_force": tuple(self.tcp_force()), "ft_raw_wrench": tuple(self.raw_wrench()),
                "tcp_offset": tuple(self.tcp_offset),
                "joint_temperatures": (30.0,) * 6, "actual_main_voltage": 48.0, "actual_robot_voltage": 48.0,
                "speed_scaling": 1.0, "target_speed_fraction": 1.0,
                "actual_digital_input_bits": self.digital_in, "actual_digital_output_bits": self.digital_out,
                "runtime_state": self.runtime_state,
                "robot_status_bits": (1 if self.powered else 0) | (2 if running else 0),
                "safety_status_bits": self.safety_status_bits(),
                "robot_mode": self.robot_mode(), "safety_mode": self.safety_mode(), "safety_status": self.safety_mode(),
                "joint_mode": (253,) * 6,
                "actual_tool_accelerometer": (0.0, 0.0, 9.81),
                "elbow_position": (0.0, 0.0, 0.0),
                **registers,
            }


class Script:
    """ur_rtde's control script, emulated on the controller's input and output registers."""

    def __init__(self, arm: Arm):
        self.arm = arm
        self.offset = 0  # 24 with FLAG_UPPER_RANGE_REGISTERS
        self.out: dict[str, float | int] = {}
        self.last_cmd: int | None = None
        self.pending_sync: PathMotion | None = None
        self.log: list[str] = []
        self.reset()

    def reset(self) -> None:
        self.out = {f"output_int_register_{i}": 0 for i in range(48)}
        self.out.update({f"output_double_register_{i}": 0.0 for i in range(48)})
        self.last_cmd = None
        self.pending_sync = None
        self._set_int(0, 1)

    def _set_int(self, i: int, v: int) -> None:
        self.out[f"output_int_register_{i + self.offset}"] = int(v)

    def _set_doubles(self, values) -> None:
        for i, v in enumerate(values):
            self.out[f"output_double_register_{i + self.offset}"] = float(v)

    def registers(self) -> dict[str, float | int]:
        """Output registers as they are now (with async progress and a finished sync move folded in)."""
        with self.arm.lock:
            if self.pending_sync is not None and self.arm.motion is not self.pending_sync:
                self.pending_sync = None
                if self.arm.runtime_state == RUNTIME_PLAYING:
                    self._set_int(0, 2)
            self.out[f"output_int_register_{2 + self.offset}"] = self.arm.async_register
            return dict(self.out)

    def handle(self, inputs: dict[str, float | int]) -> None:
        """Called with the merged input registers each time the client sends a command package."""
        off = self.offset
        cmd = int(inputs.get(f"input_int_register_{off}", 0))
        arm = self.arm
        with arm.lock:
            if arm.runtime_state != RUNTIME_PLAYING:
                return
            if cmd == 0:
                if self.pending_sync is None:
                    self._set_int(0, 1)
                self.last_cmd = 0
                return
            if cmd not in REALTIME and self.last_cmd == cmd:
                return  # the same command package seen again before the client cleared it
            self.last_cmd = cmd

            def d(i: int) -> float:
                return float(inputs.get(f"input_double_register_{i + off}", 0.0))

            def n(i: int) -> int:
                return int(inputs.get(f"input_int_register_{i + off}", 0))

            vec = [d(i) for i in range(6)]
            try:
                if cmd in (CMD["moveJ"], CMD["moveJ_IK"], CMD["moveL"], CMD["moveL_FK"]):
                    asynchronous = bool(n(1))
                    if cmd == CMD["moveJ"]:
                        arm.move_j(vec, d(6), d(7), asynchronous)
                    elif cmd == CMD["moveJ_IK"]:
                        arm.move_j(arm._ik(np.asarray(vec), arm.q), d(6), d(7), asynchronous)
                    elif cmd == CMD["moveL"]:
                        arm.move_l(vec, d(6), d(7), asynchronous)
                    else:
                        arm.move_l(kinematics.fk_pose(vec, arm.tcp_offset), d(6), d(7), asynchronous)
                    if not asynchronous:
                        self.pending_sync = arm.motion  # "done" is signalled when it ends
                        self._set_int(0, 0)
                        return
                elif cmd == CMD["speedL"]:
                    arm.speed_l(vec, d(6), d(7))
                elif cmd == CMD["servoL"]:
                    arm.servo_l(vec, d(9))
                elif cmd in (CMD["stopL"], CMD["stopJ"], CMD["speedStop"], CMD["servoStop"]):
                    arm.stop(d(0) if d(0) > 0 else 10.0)
                elif cmd == CMD["zeroFtSensor"]:
                    arm.zero_ft()
                elif cmd == CMD["setTcp"]:
                    arm.update()
                    arm.tcp_offset = np.asarray(vec)
                elif cmd in (CMD["fk"], CMD["fkDefault"]):
                    self._set_doubles(kinematics.fk_pose(vec, arm.tcp_offset))
                elif cmd in (CMD["ik"], CMD["ikDefault"]):
                    self._set_doubles(arm._ik(np.asarray(vec), arm.q))
                elif cmd == CMD["getActualToolFlangePose"]:
                    self._set_doubles(kinematics.fk_pose(arm.q))
                elif cmd == CMD["isSteady"]:
                    self._set_int(1, 0 if arm.moving else 1)
                elif cmd == CMD["protectiveStop"]:
                    arm.trigger_protective_stop("protective stop triggered by the client")
                    return
                elif cmd == CMD["stopScript"]:
                    arm.stop_program()
                    return
                elif cmd not in CMD.values():
                    self.log.append(f"unknown command {cmd}")
            except UnreachableError as e:
                # the real script halts on an IK failure ("No solution" popup): the program stops
                self.log.append(f"command {cmd}: {e}")
                arm.stop_program()
                return
            self._set_int(0, 1 if cmd in REALTIME else 2)
