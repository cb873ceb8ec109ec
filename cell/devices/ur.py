"""A Universal Robots arm (e-Series, UR5e kinematics) through ur_rtde: the real cell's `Robot`.

The ur_rtde client (rtde_receive, rtde_control, rtde_io and a dashboard client) runs in a driver process
of its own (`cell/devices/ur_driver.py`); every call crosses a pipe with a deadline, so a controller that
stops answering costs at most ``command_timeout_s`` (connecting: ``connect_timeout_s``) and then fails
with `DeviceTimeout` instead of hanging the cell — the client's constructors block forever against a
silent listener and hold the GIL, so no in-process watchdog could interrupt them.

Semantics are ur_rtde's: poses are UR pose vectors in the base frame (metres, axis-angle), moves are sent
asynchronously (moveL/moveJ with ``asynchronous=True``) and polled with `motion_done` / `progress`
(getAsyncOperationProgressEx), speedL/servoL stream, stopL/speedStop/servoStop decelerate. Faults become
errors with one line that says what to do:

- protective stop, script not running, lost connection → `DeviceError` (the runner faults the cell; a
  skill reports ``device_fault``),
- emergency stop → `EmergencyStop` (handled tree-wide by the runner),
- no answer or a stalled RTDE stream (controller timestamp frozen for ``stale_after_s``) → `DeviceTimeout`.

Every target has passed `cell.safety` (the `Robot` base class) and, for moveL, the UR5e IK
(`cell.kinematics`) before anything is sent.
"""

from __future__ import annotations

import ipaddress
import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from cell import kinematics, safety
from cell.config import CellConfig, DeviceSpec
from cell.devices.base import Robot
from cell.devices.options import parse_options
from cell.errors import DeviceError, DeviceTimeout, EmergencyStop
from cell.geometry import pose_error
from cell.safety import Limits

DRIVER = Path(__file__).with_name("ur_driver.py")
SAFETY_BIT_PROTECTIVE, SAFETY_BIT_ROBOT_ESTOP, SAFETY_BIT_ESTOP, SAFETY_BIT_SYSTEM_ESTOP = 2, 6, 7, 5
RUNTIME_PLAYING = 2
ROT_RADIUS = 0.1  # m: rotation counts as an arc of this radius when measuring moveL progress
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


class URConfig(BaseModel):
    """The ``robot:`` entry of a cell config for ``type: ur``."""

    model_config = ConfigDict(extra="forbid")

    type: Literal["ur"]
    host: str = Field(description="controller IP address or host name")
    model: Literal["ur5e"] = "ur5e"
    tcp_offset: tuple[float, float, float, float, float, float] = Field(
        (0.0,) * 6, description="T_flange_tcp as a UR pose vector (m, rad), sent with setTcp on connect")
    payload_kg: float | None = Field(None, ge=0, le=5.0)
    payload_cog: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency_hz: float = Field(-1.0, description="RTDE rate; -1 lets ur_rtde choose (500 Hz on e-Series)")
    connect_timeout_s: float = Field(8.0, gt=0, le=120)
    command_timeout_s: float = Field(3.0, gt=0, le=60)
    stale_after_s: float = Field(0.5, gt=0, le=10, description="a frozen RTDE stream older than this is a fault")
    upper_range_registers: bool = False

    @field_validator("host")
    @classmethod
    def _host(cls, v: str) -> str:
        v = v.strip()
        try:
            ipaddress.ip_address(v)
            return v
        except ValueError:
            pass
        if not _HOSTNAME.match(v):
            raise ValueError(f"{v!r} is not an IP address or host name of the robot controller")
        return v


def _log_path(host: str) -> Path:
    home = Path(os.environ.get("CELL_HOME") or Path.home() / ".local" / "share" / "harnesscell")
    (home / "logs").mkdir(parents=True, exist_ok=True)
    return home / "logs" / f"ur-{host}.log"


class _Driver:
    """Parent side of the driver process: start with a deadline, call with a deadline, kill when late."""

    def __init__(self, name: str, host: str, opts: dict):
        self.name, self.host, self.opts = name, host, opts
        self.proc: subprocess.Popen | None = None
        self.conn: Connection | None = None
        self.lock = threading.Lock()
        self.last_error = ""  # why the connection was dropped, repeated by later calls

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None and self.conn is not None

    def start(self, timeout: float) -> None:
        parent, child = socket.socketpair()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, str(DRIVER), str(child.fileno()), self.host, json.dumps(self.opts)],
                pass_fds=(child.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, start_new_session=True)
        finally:
            child.close()
        self.conn = Connection(parent.detach())
        stage = "starting the ur_rtde client"
        t_end = time.monotonic() + timeout
        while True:
            remaining = t_end - time.monotonic()
            if remaining <= 0 or not self.conn.poll(remaining):
                self.kill()
                raise DeviceTimeout(self.name, f"no answer from the UR controller at {self.host} within {timeout:g} s "
                                    f"while connecting {stage}: it accepts connections but does not speak the "
                                    "protocol, or is too slow; check the address and that the controller is up")
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                self.kill()
                raise DeviceError(self.name, f"the ur_rtde client exited while connecting {stage} to {self.host}; "
                                  f"see {self.opts.get('log')}") from None
            if msg[0] == "stage":
                stage = msg[1]
            elif msg[0] == "ready":
                return
            else:
                self.kill()
                raise DeviceError(self.name, f"cannot connect to the UR controller at {self.host} ({stage}): "
                                  f"{_one_line(msg[2])}; check the address, that the robot is powered on and, "
                                  "for a remote host, in remote control")

    def call(self, op: str, *args, timeout: float):
        with self.lock:
            if not self.alive:
                raise DeviceError(self.name, self.last_error or
                                  f"not connected to the UR controller at {self.host}; connect first")
            try:
                self.conn.send((op, args))
                ready = self.conn.poll(timeout)
            except (OSError, EOFError):
                ready = False
            if not ready:
                self.kill(f"no answer from the UR controller at {self.host} within {timeout:g} s to {op}; the "
                          "connection was closed — check the controller, then reconnect")
                raise DeviceTimeout(self.name, self.last_error)
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                self.kill(f"the ur_rtde client for {self.host} died during {op}; see {self.opts.get('log')}")
                raise DeviceError(self.name, self.last_error) from None
        if msg[0] == "ok":
            return msg[1]
        raise DeviceError(self.name, f"lost the UR controller at {self.host} during {op}: {_one_line(msg[2])}")

    def close(self, timeout: float = 3.0) -> None:
        with self.lock:
            if self.alive:
                try:
                    self.conn.send(("close", ()))
                    if self.conn.poll(timeout):
                        self.conn.recv()
                except (OSError, EOFError):
                    pass
            self.kill()

    def kill(self, reason: str = "") -> None:
        """Stop the driver process now; ``reason`` is what later calls report (none: a clean disconnect)."""
        self.last_error = reason
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            self.proc = None
        if self.conn is not None:
            self.conn.close()
            self.conn = None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())[:300]


class URRobot(Robot):
    """`Robot` over ur_rtde (see the module docstring for semantics and faults)."""

    def __init__(self, cfg: URConfig, limits: Limits | None = None, name: str = "robot"):
        super().__init__(limits)
        self.cfg = cfg
        self.name = name
        self.log_path = _log_path(cfg.host)
        self._driver = _Driver(name, cfg.host, {"frequency": cfg.frequency_hz, "log": str(self.log_path),
                                               "upper_range_registers": cfg.upper_range_registers})
        self._cache: tuple[float, dict] | None = None
        self._last_t: tuple[float, float] | None = None  # (controller timestamp, wall time it last changed)
        self._mode: str | None = None  # None | "async" | "speed" | "servo" | "stopping"
        self._motion: tuple[str, np.ndarray, np.ndarray] | None = None  # (kind, start, target)
        self._op_before = -1
        self._t_cmd = 0.0

    # --- lifecycle ----------------------------------------------------------------------------
    def connect(self) -> None:
        if self.is_connected:
            return
        self._driver.start(self.cfg.connect_timeout_s)
        self._cache, self._last_t, self._mode = None, None, None
        self._wait_program_running()
        if any(self.cfg.tcp_offset):
            self._command("set_tcp", list(self.cfg.tcp_offset))
        if self.cfg.payload_kg is not None:
            self._command("set_payload", self.cfg.payload_kg, list(self.cfg.payload_cog))

    def disconnect(self) -> None:
        self._driver.close()
        self._mode = None

    def reconnect(self) -> None:
        """Drop the client (fast) and connect again: after a timeout, a dropped link or a stopped script."""
        self._driver.kill()
        self.connect()

    @property
    def is_connected(self) -> bool:
        return self._driver.alive

    def status(self) -> str:
        info = self._call("info")
        st = self._state(fresh=True)
        return (f"UR5e at {self.cfg.host}: PolyScope {info['version']}, serial {info['serial']}, "
                f"{info['robot_mode']}, {info['safety']}, control script "
                f"{'running' if st['runtime'] == RUNTIME_PLAYING else 'NOT running'}")

    def recover(self) -> None:
        """After a protective stop whose cause is removed: unlock it and upload the control script again."""
        if not self._call("recover"):
            raise DeviceError(self.name, "could not unlock the protective stop (the controller refuses within 5 s "
                              "of the stop); wait, inspect the cause, then try again")
        self._wait_program_running()

    def _wait_program_running(self) -> None:
        """Until the receive stream shows the control script running (it lags the control channel)."""
        t_end = time.monotonic() + self.cfg.command_timeout_s
        while self._state(fresh=True)["runtime"] != RUNTIME_PLAYING:
            if time.monotonic() > t_end:
                raise DeviceError(self.name, "the control script did not start on the controller; check the pendant "
                                  f"for a popup, then reconnect (log: {self.log_path})")
            time.sleep(0.005)

    # --- plumbing -----------------------------------------------------------------------------
    def _call(self, op: str, *args, timeout: float | None = None):
        return self._driver.call(op, *args, timeout=timeout or self.cfg.command_timeout_s)

    def _state(self, fresh: bool = False) -> dict:
        now = time.monotonic()
        if not fresh and self._cache is not None and now - self._cache[0] < 0.002:
            return self._cache[1]
        st = self._call("state")
        if not st["connected"]:
            self._driver.kill(f"lost the connection to the UR controller at {self.cfg.host}; "
                              "check the network and the controller, then reconnect")
            raise DeviceError(self.name, self._driver.last_error)
        if self._last_t is None or st["t"] != self._last_t[0]:
            self._last_t = (st["t"], now)
        elif now - self._last_t[1] > self.cfg.stale_after_s:
            raise DeviceTimeout(self.name, f"the UR controller at {self.cfg.host} sent no new state for "
                                f"{now - self._last_t[1]:.1f} s (RTDE stream stalled); check the controller and network")
        self._cache = (now, st)
        return st

    def _check_faults(self, st: dict, settle: bool = True) -> None:
        bits = st["safety_bits"]
        if bits & ((1 << SAFETY_BIT_ESTOP) | (1 << SAFETY_BIT_ROBOT_ESTOP) | (1 << SAFETY_BIT_SYSTEM_ESTOP)) \
                or st["safety_mode"] in (6, 7):
            self._mode = None
            raise EmergencyStop(f"{self.name}: emergency stop at the UR controller {self.cfg.host}; release the "
                                "e-stop button, power the arm on and reset the cell before anything moves again")
        if bits & (1 << SAFETY_BIT_PROTECTIVE) or st["safety_mode"] == 3:
            self._mode = None
            raise DeviceError(self.name, "protective stop (collision, force or limit violation); remove the cause, "
                              "unlock it on the pendant (or robot.recover()), then run again")
        if st["runtime"] != RUNTIME_PLAYING:
            if settle:
                # the client updates its state variable by variable: a stop can show in runtime_state a package
                # before its reason shows in the safety bits; look again before naming the cause
                time.sleep(0.01)
                return self._check_faults(self._state(fresh=True), settle=False)
            self._mode = None
            raise DeviceError(self.name, "the rtde_control script is not running on the controller (stopped on the "
                              "pendant or by an error); reconnect to upload it again")

    def _command(self, op: str, *args) -> None:
        ok = self._call(op, *args)
        self._cache = None
        if ok is False:
            st = self._state(fresh=True)
            self._check_faults(st)
            raise DeviceError(self.name, f"the controller refused {op}; details in {self.log_path}")

    # --- commands -----------------------------------------------------------------------------
    def _start_async(self, op: str, kind: str, start: np.ndarray, target: np.ndarray, *args) -> None:
        self._op_before = self._state()["async"][1]
        self._command(op, *args)
        self._mode, self._motion, self._t_cmd = "async", (kind, start, target), time.monotonic()

    def _move_l(self, pose: np.ndarray, speed: float, accel: float, asynchronous: bool) -> None:
        st = self._state(fresh=True)
        self._check_faults(st)
        kinematics.ik_pose(pose, st["q"], self.cfg.tcp_offset)  # UnreachableError before anything moves
        self._start_async("move_l", "linear", np.asarray(st["pose"]), pose, pose.tolist(), speed, accel, True)
        if not asynchronous:
            self._wait(pose_error(st["pose"], pose)[0] / max(speed, 1e-3))

    def _move_j(self, q: np.ndarray, speed: float, accel: float, asynchronous: bool) -> None:
        st = self._state(fresh=True)
        self._check_faults(st)
        safety.check_pose(kinematics.fk_pose(q, self.cfg.tcp_offset), self.limits)  # the reached TCP pose
        self._start_async("move_j", "joint", np.asarray(st["q"]), q, q.tolist(), speed, accel, True)
        if not asynchronous:
            self._wait(float(np.max(np.abs(q - np.asarray(st["q"])))) / max(speed, 1e-3))

    def _wait(self, nominal_s: float) -> None:
        t_end = time.monotonic() + 2 * nominal_s + self.cfg.command_timeout_s + 2.0
        while not self.motion_done():
            if time.monotonic() > t_end:
                self.stop_l()
                raise DeviceTimeout(self.name, f"move did not finish within {t_end - self._t_cmd:.1f} s; stopped")
            time.sleep(0.005)

    def _speed_l(self, twist: np.ndarray, accel: float, time_s: float) -> None:
        self._check_faults(self._state())
        self._command("speed_l", twist.tolist(), accel, time_s)
        self._mode = "speed"

    def _servo_l(self, pose: np.ndarray, speed: float, accel: float, time_s: float,
                 lookahead_time: float, gain: float) -> None:
        st = self._state()
        self._check_faults(st)
        self._command("servo_l", pose.tolist(), speed, accel, time_s, lookahead_time, gain)
        self._mode = "servo"

    def _stop_l(self, decel: float) -> None:
        if not self.is_connected:
            return
        st = self._state(fresh=True)
        if st["safety_bits"] & ~1 or st["runtime"] != RUNTIME_PLAYING:
            self._mode = None  # the safety system (or a stopped program) has already stopped the arm
            return
        op = {"speed": "speed_stop", "servo": "servo_stop"}.get(self._mode or "", "stop_l")
        self._command(op, decel)
        self._mode = "stopping"

    # --- state --------------------------------------------------------------------------------
    def motion_done(self) -> bool:
        st = self._state()
        self._check_faults(st)
        if self._mode == "async":
            running, op_id = st["async"]
            if running:
                return False
            if op_id != self._op_before or time.monotonic() - self._t_cmd > 0.3:
                self._confirm_arrival(st)
                self._mode = None
                return True
            return False
        if self._mode in ("speed", "servo"):
            return False
        if self._mode == "stopping":
            if np.linalg.norm(st["speed"][:3]) < 1e-3 and np.linalg.norm(st["speed"][3:]) < 1e-2:
                self._mode = None
                return True
            return False
        return True

    def _distance_left(self, st: dict) -> float:
        """How far the arm is from the current move's target: metres (moveL, rotation as an arc) or radians."""
        kind, _, target = self._motion
        if kind == "linear":
            dp, dr = pose_error(st["pose"], target)
            return max(dp, dr * ROT_RADIUS)
        return float(np.max(np.abs(target - np.asarray(st["q"]))))

    def _confirm_arrival(self, st: dict) -> None:
        """A move that ended short of its target without a stop request is a fault, never "done".

        The progress flag comes over the control connection, the safety bits over the receive connection:
        when the controller halts a move, the first may arrive a package before the second. Wait briefly for
        the reason to show; if none does, report the stop anyway."""
        if self._motion is None:
            return
        tol = 1e-3 if self._motion[0] == "linear" else 5e-3
        t_end = time.monotonic() + max(0.1, self.cfg.stale_after_s)
        while self._distance_left(st) > tol:
            self._check_faults(st)  # raises with the controller's reason (protective stop, …)
            if time.monotonic() > t_end:
                self._mode = None
                raise DeviceError(self.name, f"the move stopped {self._distance_left(st) * 1000:.1f} "
                                  f"{'mm' if self._motion[0] == 'linear' else 'mrad'} short of its target without a "
                                  "stop request or a reported fault; check the pendant's log")
            time.sleep(0.005)
            st = self._state(fresh=True)

    def progress(self) -> float:
        if self.motion_done() or self._motion is None:
            return 1.0
        st = self._state()
        kind, start, target = self._motion
        if kind == "linear":
            dp, dr = pose_error(start, target)
            total = max(dp, dr * ROT_RADIUS)
        else:
            total = float(np.max(np.abs(target - start)))
        left = self._distance_left(st)
        return 1.0 if total <= 0 else float(np.clip(1.0 - left / total, 0.0, 1.0))

    def tcp_pose(self) -> np.ndarray:
        return np.asarray(self._state()["pose"], dtype=float)

    def joint_positions(self) -> np.ndarray:
        return np.asarray(self._state()["q"], dtype=float)

    def tcp_force(self) -> np.ndarray:
        return np.asarray(self._state()["force"], dtype=float)

    def zero_ft_sensor(self) -> None:
        self._check_faults(self._state())
        self._command("zero_ft")

    ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
                   4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}
    SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
                    6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT"}

    def robot_mode(self) -> str:
        """The controller's robot mode by UR's name (RUNNING, IDLE, POWER_OFF, …)."""
        mode = self._state()["robot_mode"]
        return self.ROBOT_MODES.get(mode, f"mode {mode}")

    def safety_mode(self) -> str:
        """The controller's safety mode by UR's name (NORMAL, PROTECTIVE_STOP, ROBOT_EMERGENCY_STOP, …)."""
        mode = self._state()["safety_mode"]
        return self.SAFETY_MODES.get(mode, f"mode {mode}")

    def protective_stopped(self) -> bool:
        return bool(self._state()["safety_bits"] & (1 << SAFETY_BIT_PROTECTIVE))

    def emergency_stopped(self) -> bool:
        """True on an e-stop. A lost or silent controller is not reported here (False): the next command or
        motion poll raises the DeviceError that says what happened (the runner polls this every tick)."""
        try:
            st = self._state()
        except DeviceError:
            return False
        return bool(st["safety_bits"] & ((1 << SAFETY_BIT_ESTOP) | (1 << SAFETY_BIT_ROBOT_ESTOP))) \
            or st["safety_mode"] in (6, 7)

    def set_digital_out(self, index: int, value: bool) -> None:
        if not 0 <= index < 8:
            raise DeviceError(self.name, f"standard digital output {index} does not exist (0..7)")
        self._command("set_digital_out", int(index), bool(value))

    def digital_in(self, index: int) -> bool:
        if not 0 <= index < 18:
            raise DeviceError(self.name, f"digital input {index} does not exist (0..17)")
        return bool(self._state()["din"] >> index & 1)


def build(spec: DeviceSpec, config: CellConfig, **_) -> URRobot:
    """The ``robot:`` entry of ``config`` → a connected `URRobot`."""
    robot = URRobot(parse_options(URConfig, spec, config, "robot"), config.limits)
    robot.connect()
    return robot
