"""Device interfaces of a cell: Robot, Gripper, Camera (+ Operator, Clock) and the `Cell` that holds them.

The semantics mirror ur_rtde so the real adapters fit without reshaping: poses are UR pose vectors in the
base frame (metres, axis-angle), motions are asynchronous (``move_l`` returns at once; ``motion_done`` and
``progress`` are polled), wrenches are [Fx, Fy, Fz, Tx, Ty, Tz] in N and N·m at the TCP.

Every public command goes through `cell.safety` here, in the base class, and then to the implementation's
underscore method — so no implementation can skip the checks.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cell import safety
from cell.safety import Limits

if TYPE_CHECKING:
    from cell.config import CellConfig


@dataclass
class Frame:
    """One camera image with everything needed to use it geometrically.

    rgb: H×W×3 uint8 (RGB order). depth: H×W float32 metres (0 or NaN where unknown) or None.
    K: 3×3 intrinsics. dist: OpenCV distortion coefficients. T_base_cam: camera pose in the robot base
    frame at capture time (OpenCV camera axes: x right, y down, z forward). stamp: cell-clock seconds.
    """

    rgb: np.ndarray
    depth: np.ndarray | None
    K: np.ndarray
    dist: np.ndarray
    T_base_cam: np.ndarray
    stamp: float
    name: str

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])


class Device(abc.ABC):
    """Lifecycle shared by every device: connect/disconnect/is_connected, usable as a context manager."""

    name: str = "device"

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    def status(self) -> str:
        """One line for `cell devices check`; override to add model, firmware, mode."""
        return "connected" if self.is_connected else "disconnected"

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc):
        self.disconnect()


class Robot(Device):
    """A 6-axis arm with a TCP, a wrist force/torque sensor and digital IO (ur_rtde semantics)."""

    name = "robot"

    def __init__(self, limits: Limits | None = None):
        self.limits = limits or Limits()

    # --- commands (checked here, executed by the implementation) ---------------------------------
    def move_l(self, pose: Sequence[float], speed: float = 0.25, accel: float = 1.2,
               asynchronous: bool = True) -> None:
        """Linear move of the TCP to ``pose``; returns at once when asynchronous."""
        p = safety.check_pose(pose, self.limits)
        self._move_l(p, abs(safety.clamp(speed, self.limits.max_linear_speed)),
                     abs(safety.clamp(accel, self.limits.max_linear_accel)), asynchronous)

    def move_j(self, q: Sequence[float], speed: float = 1.05, accel: float = 1.4,
               asynchronous: bool = True) -> None:
        """Joint move to ``q`` (radians); the reached TCP pose must lie in the workspace."""
        qa = np.asarray(q, dtype=float)
        if qa.shape != (6,) or not np.all(np.isfinite(qa)):
            raise safety.SafetyError(f"joint target must be 6 finite angles, got {list(q)!r}")
        self._move_j(qa, abs(safety.clamp(speed, self.limits.max_joint_speed)),
                     abs(safety.clamp(accel, self.limits.max_joint_accel)), asynchronous)

    def speed_l(self, twist: Sequence[float], accel: float = 0.25, time: float = 0.0) -> None:
        """Velocity control of the TCP, [vx, vy, vz, wx, wy, wz] in m/s and rad/s (base frame)."""
        self._speed_l(safety.clamp_twist(twist, self.limits),
                      abs(safety.clamp(accel, self.limits.max_linear_accel)), time)

    def servo_l(self, pose: Sequence[float], speed: float = 0.25, accel: float = 0.5, time: float = 0.008,
                lookahead_time: float = 0.1, gain: float = 300.0) -> None:
        """Servo the TCP towards ``pose`` (real-time streaming; call once per control period)."""
        p = safety.check_pose(pose, self.limits)
        self._servo_l(p, speed, accel, time, lookahead_time, gain)

    def stop_l(self, decel: float = 10.0) -> None:
        """Decelerate and stop any motion."""
        self._stop_l(decel)

    # --- implementation hooks -----------------------------------------------------------------
    @abc.abstractmethod
    def _move_l(self, pose: np.ndarray, speed: float, accel: float, asynchronous: bool) -> None: ...

    @abc.abstractmethod
    def _move_j(self, q: np.ndarray, speed: float, accel: float, asynchronous: bool) -> None: ...

    @abc.abstractmethod
    def _speed_l(self, twist: np.ndarray, accel: float, time: float) -> None: ...

    @abc.abstractmethod
    def _servo_l(self, pose: np.ndarray, speed: float, accel: float, time: float,
                 lookahead_time: float, gain: float) -> None: ...

    @abc.abstractmethod
    def _stop_l(self, decel: float) -> None: ...

    # --- state -------------------------------------------------------------------------------
    @abc.abstractmethod
    def motion_done(self) -> bool:
        """True when no asynchronous motion is in progress."""

    @abc.abstractmethod
    def progress(self) -> float:
        """Progress of the current asynchronous motion in [0, 1] (1 when idle)."""

    @abc.abstractmethod
    def tcp_pose(self) -> np.ndarray:
        """Actual TCP pose, UR pose vector in the base frame."""

    @abc.abstractmethod
    def joint_positions(self) -> np.ndarray:
        """Actual joint angles (radians)."""

    @abc.abstractmethod
    def tcp_force(self) -> np.ndarray:
        """Wrench at the TCP in the base frame, minus the last `zero_ft_sensor` offset."""

    @abc.abstractmethod
    def zero_ft_sensor(self) -> None: ...

    @abc.abstractmethod
    def protective_stopped(self) -> bool: ...

    @abc.abstractmethod
    def emergency_stopped(self) -> bool: ...

    @abc.abstractmethod
    def set_digital_out(self, index: int, value: bool) -> None: ...

    @abc.abstractmethod
    def digital_in(self, index: int) -> bool: ...


class Gripper(Device):
    """A parallel gripper: width in metres, speed in m/s, force in N."""

    name = "gripper"

    def __init__(self, limits: Limits | None = None):
        self.limits = limits or Limits()

    def move(self, width: float, speed: float = 0.05, force: float = 20.0) -> None:
        """Start moving the fingers to ``width`` (asynchronous); stops on contact with the set force."""
        if not np.isfinite(width) or width < 0:
            raise safety.SafetyError(f"gripper width must be a non-negative number of metres, got {width!r}")
        self._move(float(width), abs(float(speed)), abs(safety.clamp(force, self.limits.max_gripper_force)))

    def open(self, speed: float = 0.05, force: float = 20.0) -> None:
        self.move(self.max_width, speed, force)

    def close(self, speed: float = 0.05, force: float = 20.0) -> None:
        self.move(0.0, speed, force)

    max_width: float = 0.05

    @abc.abstractmethod
    def activate(self) -> None: ...

    @abc.abstractmethod
    def _move(self, width: float, speed: float, force: float) -> None: ...

    @abc.abstractmethod
    def width(self) -> float:
        """Current finger opening in metres."""

    @abc.abstractmethod
    def motion_done(self) -> bool: ...

    @abc.abstractmethod
    def object_detected(self) -> bool:
        """True when the last move stopped on an object (Robotiq OBJ 1 or 2)."""


class Camera(Device):
    """A calibrated colour (+ optional depth) camera."""

    def __init__(self, name: str):
        self.name = name

    @abc.abstractmethod
    def grab(self) -> Frame:
        """The newest frame. Raises DeviceError when none can be had."""


class Operator(abc.ABC):
    """What the human at the cell does on request (the screwdriver that secures an inserted wire)."""

    @abc.abstractmethod
    def secure(self, hole: str) -> bool:
        """Tighten the clamp of ``hole``; True when the operator (or the simulation) reports it done."""


class Clock(abc.ABC):
    """Cell time. The runner calls ``advance`` once per tick: the sim steps physics, real cells sleep."""

    @abc.abstractmethod
    def now(self) -> float:
        """Seconds since the cell was opened."""

    @abc.abstractmethod
    def advance(self, dt: float) -> None: ...


@dataclass
class Cell:
    """The devices of one cell, opened from a cell config; what skills receive in ``setup(cell=…)``.

    ``truth`` is the simulator's ground truth (None on a real cell): for tests, benchmarks and evaluation
    only — a skill never reads it (tests/test_architecture.py enforces this).
    """

    config: "CellConfig"
    robot: Robot
    gripper: Gripper
    cameras: dict[str, Camera]
    operator: Operator
    clock: Clock
    truth: Any = None
    closers: list = field(default_factory=list)

    def pose(self, name: str) -> np.ndarray:
        """A named pose of the cell config (``poses:``), as a UR pose vector."""
        return self.config.named_pose(name)

    def frame(self, name: str) -> np.ndarray:
        """A named frame of the cell config (``frames:``), as a 4×4 transform in the base frame."""
        return self.config.named_frame(name)

    def camera(self, name: str) -> Camera:
        try:
            return self.cameras[name]
        except KeyError:
            from cell.errors import ConfigError

            raise ConfigError(
                f"no camera named {name!r} in cell {self.config.name!r}; it has: {', '.join(self.cameras) or 'none'}"
            ) from None

    def close(self) -> None:
        """Stop the robot and disconnect everything (safe to call twice)."""
        for dev in [self.robot, self.gripper, *self.cameras.values()]:
            try:
                if dev.is_connected:
                    if isinstance(dev, Robot):
                        dev.stop_l()
                    dev.disconnect()
            except Exception:  # closing must reach every device
                pass
        for fn in self.closers:
            fn()
        self.closers.clear()
