"""A small, deterministic fake cell for runner/skill tests: devices of `cell.devices.base`, a manual clock.

Motion is simulated by the clock: each ``advance(dt)`` moves the TCP towards its target at the commanded
speed and the fingers towards their width, so skills really wait for motion_done across ticks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cell.config import load_cell_config
from cell.devices.base import Camera, Cell, Clock, Frame, Gripper, Operator, Robot
from cell.errors import DeviceError, EmergencyStop

CELL_YAML = """\
name: fake
tick_hz: 50
robot: {type: sim}
gripper: {type: sim}
cameras:
  gripper: {type: sim}
  side: {type: sim}
poses:
  home: [0.3, 0.0, 0.4, 3.14159, 0.0, 0.0]
  above: [0.4, 0.1, 0.3, 3.14159, 0.0, 0.0]
"""


def write_cell_config(folder: Path) -> Path:
    path = folder / "fake_cell.yaml"
    path.write_text(CELL_YAML)
    return path


class ManualClock(Clock):
    def __init__(self) -> None:
        self.t = 0.0
        self.listeners: list = []
        self.advances = 0

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt
        self.advances += 1
        for fn in self.listeners:
            fn(dt)


class FakeRobot(Robot):
    def __init__(self, clock: ManualClock, start_pose, stuck: bool = False, stop_short_m: float = 0.0):
        super().__init__()
        self.pose = np.asarray(start_pose, dtype=float)
        self.target: np.ndarray | None = None
        self.speed = 0.0
        self.stuck = stuck
        self.stop_short_m = stop_short_m
        self.stops = 0
        self.estopped = False
        self.connected = True
        self.commands: list[tuple] = []
        clock.listeners.append(self._step)

    def connect(self):
        self.connected = True

    def disconnect(self):
        self.connected = False

    @property
    def is_connected(self):
        return self.connected

    def _step(self, dt: float) -> None:
        if self.target is None or self.stuck:
            return
        d = self.target[:3] - self.pose[:3]
        dist = float(np.linalg.norm(d)) - self.stop_short_m
        step = self.speed * dt
        if dist <= step:
            self.pose[:3] = self.target[:3] - (d / max(np.linalg.norm(d), 1e-12)) * self.stop_short_m
            self.pose[3:] = self.target[3:]
            self.target = None
        else:
            self.pose[:3] += d / np.linalg.norm(d) * step

    def _move_l(self, pose, speed, accel, asynchronous):
        self.commands.append(("move_l", pose.copy(), speed))
        self.target, self.speed = pose.copy(), speed

    def _move_j(self, q, speed, accel, asynchronous):
        raise NotImplementedError

    def _speed_l(self, twist, accel, time):
        raise NotImplementedError

    def _servo_l(self, pose, speed, accel, time, lookahead_time, gain):
        raise NotImplementedError

    def _stop_l(self, decel):
        self.stops += 1
        self.commands.append(("stop_l",))
        self.target = None

    def motion_done(self):
        return self.target is None

    def progress(self):
        return 1.0 if self.target is None else 0.5

    def tcp_pose(self):
        return self.pose.copy()

    def joint_positions(self):
        return np.zeros(6)

    def tcp_force(self):
        return np.zeros(6)

    def zero_ft_sensor(self):
        pass

    def protective_stopped(self):
        return False

    def emergency_stopped(self):
        return self.estopped

    def set_digital_out(self, index, value):
        pass

    def digital_in(self, index):
        return False


class _AlwaysConnected:
    """A fake device with no connection to lose: connect/disconnect do nothing, it is always connected."""

    def connect(self):
        pass

    def disconnect(self):
        pass

    @property
    def is_connected(self):
        return True


class FakeGripper(_AlwaysConnected, Gripper):
    max_width = 0.05

    def __init__(self, clock: ManualClock, object_width: float | None = None):
        super().__init__()
        self.w = 0.0
        self.target = 0.0
        self.speed = 0.05
        self.object_width = object_width
        self.on_object = False
        clock.listeners.append(self._step)

    def activate(self):
        pass

    def _move(self, width, speed, force):
        self.target, self.speed, self.on_object = width, speed, False

    def _step(self, dt):
        stop_at = self.target
        if self.object_width is not None and self.target < self.object_width <= self.w:
            stop_at = self.object_width
        if abs(stop_at - self.w) <= self.speed * dt:
            self.w = stop_at
            self.on_object = stop_at != self.target
            self.target = stop_at
        else:
            self.w += np.sign(stop_at - self.w) * self.speed * dt

    def width(self):
        return self.w

    def motion_done(self):
        return self.w == self.target

    def object_detected(self):
        return self.on_object


class FakeCamera(_AlwaysConnected, Camera):
    def __init__(self, name: str, clock: ManualClock, size=(48, 32), fail: bool = False, estop: bool = False):
        super().__init__(name)
        self.clock, self.size, self.fail, self.estop = clock, size, fail, estop
        self.grabs = 0

    def grab(self) -> Frame:
        if self.estop:
            raise EmergencyStop("camera station e-stop button pressed")
        if self.fail:
            raise DeviceError(f"camera {self.name}", "no frame within 1 s (cable unplugged?)")
        self.grabs += 1
        w, h = self.size
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[..., 0] = np.linspace(0, 255, w, dtype=np.uint8)[None, :]
        rgb[..., 1] = np.linspace(0, 255, h, dtype=np.uint8)[:, None]
        rgb[..., 2] = 17 * self.grabs % 256
        depth = np.full((h, w), 0.5, np.float32)
        K = np.array([[50.0, 0, w / 2], [0, 50.0, h / 2], [0, 0, 1]])
        return Frame(rgb=rgb, depth=depth, K=K, dist=np.zeros(5), T_base_cam=np.eye(4), stamp=self.clock.now(),
                     name=self.name)


class FakeOperator(Operator):
    def secure(self, hole):
        return True


@dataclass
class FakeTruth:
    sampled: dict = field(default_factory=dict)


class FakeCellFactory:
    """``(config, seed) -> Cell`` for `Runner(cell_factory=...)`; remembers the seeds and cells it made."""

    def __init__(self, **options):
        self.options = options
        self.seeds: list[int] = []
        self.cells: list[Cell] = []

    def __call__(self, config, seed: int) -> Cell:
        o = self.options
        if o.get("open_fails"):
            raise DeviceError("robot", "no answer from 192.168.1.10:30004")
        clock = ManualClock()
        robot = FakeRobot(clock, config.named_pose("home"), stuck=o.get("stuck", False),
                          stop_short_m=o.get("stop_short_m", 0.0))
        gripper = FakeGripper(clock, object_width=o.get("object_width"))
        cameras = {name: FakeCamera(name, clock, fail=name in o.get("failing_cameras", ()),
                                    estop=name in o.get("estop_cameras", ()))
                   for name in config.cameras}
        rng = np.random.default_rng(seed)
        cell = Cell(config=config, robot=robot, gripper=gripper, cameras=cameras, operator=FakeOperator(),
                    clock=clock, truth=FakeTruth({"cable_length_m": round(float(rng.uniform(0.2, 0.4)), 6)}))
        self.seeds.append(seed)
        self.cells.append(cell)
        return cell


def open_fake_cell(folder: Path, **options) -> Cell:
    """A fake cell from the test cell config written into ``folder``."""
    return FakeCellFactory(**options)(load_cell_config(write_cell_config(folder)), 0)
