"""Luxonis OAK cameras through depthai v3: the real cell's `Camera`; also the shared camera plumbing.

An OAK camera builds a pipeline on its device: ``Camera`` node on a board socket (CAM_A = colour) →
``requestOutput((w, h), BGR888i)`` → a non-blocking host queue of size 1, so `grab` always returns the
newest frame. Intrinsics come from the device's factory calibration for the requested resolution
(``readCalibration().getCameraIntrinsics``), unless the cell config gives its own (``K`` or
``calibration:``, e.g. from a checkerboard); the stamp is the frame's device timestamp mapped to seconds
since the camera was opened.

The mount says where ``T_base_cam`` comes from: ``frame:`` (a fixed camera at a named frame of the cell
config), ``T_base_cam:`` (a fixed pose) or ``T_tcp_cam:`` (eye-in-hand: ``T_base_cam = T_base_tcp ·
T_tcp_cam`` with the robot's TCP pose read at capture time). `cell.devices.replay` reuses this module's
`CameraOptions`, `QueueCamera` and frame assembly, so the depthai path runs — and is tested — with no device.

``depthai`` is imported lazily (it is slow and warns about USB on import); `import_depthai` silences that.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from cell.config import CellConfig, DeviceSpec
from cell.devices.base import Camera, Frame
from cell.devices.options import parse_options, where
from cell.errors import ConfigError, DeviceError, DeviceTimeout
from cell.geometry import pose_to_T

PoseVec = tuple[float, float, float, float, float, float]


def import_depthai():
    """depthai, imported on first use with its log level at 'error' (no USB warning on a machine without one)."""
    os.environ.setdefault("DEPTHAI_LEVEL", "error")
    import depthai

    return depthai


class CameraOptions(BaseModel):
    """What every real camera entry may say: resolution, intrinsics, mount, deadline."""

    model_config = ConfigDict(extra="forbid")

    width: int | None = Field(None, gt=0, description="pixels; OAK: requested output, replay: resize to it")
    height: int | None = Field(None, gt=0)
    K: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] | None = None
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    calibration: str | None = Field(None, description="YAML/JSON file with K, dist, width, height (relative to the cell config)")
    calibration_width: int | None = Field(None, gt=0, description="the resolution K was measured at (K scales to the image)")
    calibration_height: int | None = Field(None, gt=0)
    frame: str | None = Field(None, description="fixed camera: name of a frame of the cell config (T_base_cam)")
    T_base_cam: PoseVec | None = None
    T_tcp_cam: PoseVec | None = Field(None, description="eye-in-hand: hand-eye calibration, UR pose vector")
    timeout_s: float = Field(2.0, gt=0, le=60, description="deadline for one frame")

    @model_validator(mode="after")
    def _one_mount(self):
        mounts = [k for k in ("frame", "T_base_cam", "T_tcp_cam") if getattr(self, k) is not None]
        if len(mounts) != 1:
            raise ValueError("say where the camera is with exactly one of frame, T_base_cam, T_tcp_cam"
                             + (f" (got {', '.join(mounts)})" if mounts else ""))
        if (self.width is None) != (self.height is None):
            raise ValueError("give both width and height, or neither")
        return self


class Intrinsics:
    """K and distortion at a reference resolution; `at(w, h)` scales K to an image of that size."""

    def __init__(self, K: np.ndarray, dist: np.ndarray, width: int | None, height: int | None):
        self.K, self.dist, self.width, self.height = np.asarray(K, float), np.asarray(dist, float), width, height

    def at(self, w: int, h: int) -> np.ndarray:
        if self.width is None or self.height is None or (self.width, self.height) == (w, h):
            return self.K.copy()
        K = self.K.copy()
        K[0, :] *= w / self.width
        K[1, :] *= h / self.height
        K[2, :] = (0.0, 0.0, 1.0)
        return K


def load_intrinsics(opts: CameraOptions, config: CellConfig, key: str) -> Intrinsics | None:
    """From ``K``/``dist`` or a ``calibration`` file; None when the config gives none."""
    if opts.calibration is not None:
        path = resolve(opts.calibration, config)
        if not path.is_file():
            raise ConfigError(f"{where(config)}: {key}.calibration: {path} not found; run the intrinsics "
                              "calibration (docs/hardware.md) or give K")
        try:
            data = yaml.safe_load(path.read_text())
            K = np.asarray(data["K"], dtype=float).reshape(3, 3)
            dist = np.asarray(data.get("dist", [0.0] * 5), dtype=float)
            return Intrinsics(K, dist, data.get("width"), data.get("height"))
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"{where(config)}: {key}.calibration: {path} is not a calibration file with K "
                              f"(3×3), dist, width, height ({type(e).__name__})") from None
    if opts.K is not None:
        return Intrinsics(np.asarray(opts.K), np.asarray(opts.dist), opts.calibration_width, opts.calibration_height)
    return None


def resolve(ref: str, config: CellConfig) -> Path:
    """A path in a cell config, relative to the config file's folder."""
    p = Path(ref).expanduser()
    if not p.is_absolute() and config.path is not None:
        p = config.path.parent / p
    return p


class QueueCamera(Camera):
    """A camera fed by a depthai host queue (OAK device or host-only replay): newest frame + calibration."""

    def __init__(self, name: str, opts: CameraOptions, config: CellConfig, robot=None):
        super().__init__(name)
        self.opts, self.config, self.robot = opts, config, robot
        self.intrinsics: Intrinsics | None = None
        self._T_fixed = None
        if opts.frame is not None:
            self._T_fixed = config.named_frame(opts.frame)
        elif opts.T_base_cam is not None:
            self._T_fixed = pose_to_T(opts.T_base_cam)
        self._T_tcp_cam = None if opts.T_tcp_cam is None else pose_to_T(opts.T_tcp_cam)
        if self._T_tcp_cam is not None and robot is None:
            raise ConfigError(f"{where(config)}: cameras.{name}.T_tcp_cam: an eye-in-hand camera needs the robot")
        self._pipeline = None
        self._queue = None
        self._t0 = time.monotonic()

    def T_base_cam(self) -> np.ndarray:
        if self._T_fixed is not None:
            return self._T_fixed.copy()
        return pose_to_T(self.robot.tcp_pose()) @ self._T_tcp_cam

    @property
    def is_connected(self) -> bool:
        return self._pipeline is not None

    def disconnect(self) -> None:
        if self._pipeline is not None:
            try:
                self._pipeline.stop()
                self._pipeline.wait()  # without the wait the process can crash at exit
            finally:
                self._pipeline, self._queue = None, None

    def _next_message(self):
        """The newest ImgFrame, waiting at most ``timeout_s`` for one."""
        if self._queue is None:
            raise DeviceError(self.name, "camera not connected; connect first")
        t_end = time.monotonic() + self.opts.timeout_s
        while True:
            msg = self._queue.tryGet()
            if msg is not None:
                return msg
            if not self._pipeline.isRunning():
                raise DeviceError(self.name, "the depthai pipeline stopped (device unplugged, or the replay ended "
                                  "with loop: false)")
            if time.monotonic() > t_end:
                raise DeviceTimeout(self.name, f"no frame within {self.opts.timeout_s:g} s; check the cable/source")
            time.sleep(0.002)

    def _frame(self, bgr: np.ndarray, depth: np.ndarray | None, stamp: float) -> Frame:
        h, w = bgr.shape[:2]
        if self.intrinsics is None:
            raise DeviceError(self.name, "no intrinsics: give K or calibration in the cell config")
        return Frame(rgb=np.ascontiguousarray(bgr[..., ::-1]), depth=depth, K=self.intrinsics.at(w, h),
                     dist=self.intrinsics.dist.copy(), T_base_cam=self.T_base_cam(), stamp=stamp, name=self.name)

    def _stamp(self, msg) -> float:
        """Capture time of an ImgFrame in seconds since the camera was opened.

        depthai stamps frames with the host's steady clock (CLOCK_MONOTONIC, as `time.monotonic`), synced to
        the device's exposure time; a stamp from another clock base falls back to the time of reception."""
        ts = msg.getTimestamp().total_seconds() - self._t0
        now = time.monotonic() - self._t0
        return ts if 0.0 <= ts <= now + 1e-3 else now

    def grab(self) -> Frame:
        msg = self._next_message()
        return self._frame(msg.getCvFrame(), None, self._stamp(msg))


class OakOptions(CameraOptions):
    type: Literal["oak"]
    serial: str | None = Field(None, description="device MxID / serial; None = the only device attached")
    socket: Literal["CAM_A", "CAM_B", "CAM_C"] = "CAM_A"
    fps: float = Field(30.0, gt=0, le=120)


class OakCamera(QueueCamera):
    """An OAK device's colour camera (see the module docstring)."""

    def __init__(self, name: str, opts: OakOptions, config: CellConfig, robot=None):
        super().__init__(name, opts, config, robot)
        self.intrinsics = load_intrinsics(opts, config, f"cameras.{name}")
        self._device = None

    def connect(self) -> None:
        if self._pipeline is not None:
            return
        dai = import_depthai()
        found = dai.Device.getAllAvailableDevices()
        ids = [d.getDeviceId() for d in found]
        if not found or (self.opts.serial and self.opts.serial not in ids):
            want = f"serial {self.opts.serial}" if self.opts.serial else "any"
            raise DeviceError(self.name, f"no OAK device found ({want}; attached: {', '.join(ids) or 'none'}); "
                              "check the USB/PoE cable and the serial in the cell config")
        info = next(d for d in found if not self.opts.serial or d.getDeviceId() == self.opts.serial)
        try:
            self._device = dai.Device(info)
            p = dai.Pipeline(self._device)
            socket = getattr(dai.CameraBoardSocket, self.opts.socket)
            cam = p.create(dai.node.Camera).build(socket)
            size = (self.opts.width or 1280, self.opts.height or 720)
            out = cam.requestOutput(size, dai.ImgFrame.Type.BGR888i, fps=self.opts.fps)
            self._queue = out.createOutputQueue(maxSize=1, blocking=False)
            if self.intrinsics is None:
                calib = self._device.readCalibration()
                K = np.asarray(calib.getCameraIntrinsics(socket, *size), dtype=float)
                dist = np.asarray(calib.getDistortionCoefficients(socket), dtype=float)
                self.intrinsics = Intrinsics(K, dist, *size)
            self._t0 = time.monotonic()  # before the first frame can be stamped
            p.start()
            self._pipeline = p
        except RuntimeError as e:
            self._pipeline = None
            raise DeviceError(self.name, f"OAK {info.getDeviceId()}: {' '.join(str(e).split())[:200]}") from None

    def status(self) -> str:
        mount = "eye-in-hand" if self._T_tcp_cam is not None else "fixed"
        return f"OAK {self.opts.serial or '(first found)'} {self.opts.socket} {self.opts.width}x{self.opts.height}, {mount}"


def build(spec: DeviceSpec, config: CellConfig, name: str = "camera", robot=None, **_) -> OakCamera:
    cam = OakCamera(name, parse_options(OakOptions, spec, config, f"cameras.{name}"), config, robot)
    cam.connect()
    return cam
