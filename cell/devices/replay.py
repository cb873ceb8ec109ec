"""A camera that replays recorded frames: a video through a host-only depthai pipeline, or a folder of images.

Video (``source: some.mp4``): ``dai.Pipeline(createImplicitDevice=False)`` with a ``ReplayVideo`` node that
plays the file in a loop into the same newest-frame queue an OAK camera has (`cell.devices.oak.QueueCamera`)
— the OAK code path, with no device. Folder (``source: some/dir``): the images in name order, one per
`grab`, looping (deterministic: trial *n* sees the same frames). Optional ``depth_source``: a folder of
16-bit PNGs in millimetres, matched to the colour images by order.

Intrinsics are required (``K`` or ``calibration``; recorded frames carry none) and scale with ``width`` /
``height`` when the frames are resized. Mounts as for every camera: ``frame``, ``T_base_cam`` or ``T_tcp_cam``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import Field

from cell.config import CellConfig, DeviceSpec
from cell.devices.base import Frame
from cell.devices.oak import CameraOptions, QueueCamera, import_depthai, load_intrinsics, resolve
from cell.devices.options import parse_options, where
from cell.errors import ConfigError, DeviceError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")


class ReplayOptions(CameraOptions):
    type: Literal["replay"]
    source: str = Field(description="a video file or a folder of images (relative to the cell config)")
    depth_source: str | None = Field(None, description="folder of 16-bit depth PNGs in mm, same order as source")
    loop: bool = True
    pipeline: Literal["auto", "depthai", "folder"] = Field(
        "auto", description="auto: a video plays through depthai's ReplayVideo, a folder is read directly")


class ReplayCamera(QueueCamera):
    """Recorded frames behind the `Camera` interface (see the module docstring)."""

    def __init__(self, name: str, opts: ReplayOptions, config: CellConfig, robot=None):
        super().__init__(name, opts, config, robot)
        key = f"cameras.{name}"
        self.intrinsics = load_intrinsics(opts, config, key)
        if self.intrinsics is None:
            raise ConfigError(f"{where(config)}: {key}: a replay camera needs intrinsics: set K (and dist) or "
                              "calibration")
        self.source = resolve(opts.source, config)
        if not self.source.exists():
            raise ConfigError(f"{where(config)}: {key}.source: {self.source} does not exist")
        is_video = self.source.is_file() and self.source.suffix.lower() in VIDEO_SUFFIXES
        if self.source.is_file() and not is_video:
            raise ConfigError(f"{where(config)}: {key}.source: {self.source.name} is neither a video "
                              f"({', '.join(VIDEO_SUFFIXES)}) nor a folder of images")
        mode = opts.pipeline if opts.pipeline != "auto" else ("depthai" if is_video else "folder")
        if mode == "depthai" and not is_video:
            raise ConfigError(f"{where(config)}: {key}.pipeline: depthai replays a video file; {self.source} is a folder")
        if mode == "folder" and is_video:
            raise ConfigError(f"{where(config)}: {key}.pipeline: folder mode needs a folder of images, got a video")
        self.mode = mode
        self.images: list[Path] = []
        self.depths: list[Path] = []
        if mode == "folder":
            self.images = sorted(p for p in self.source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self.images:
                raise ConfigError(f"{where(config)}: {key}.source: no images ({', '.join(IMAGE_SUFFIXES)}) in {self.source}")
        if opts.depth_source is not None:
            ddir = resolve(opts.depth_source, config)
            self.depths = sorted(ddir.glob("*.png")) if ddir.is_dir() else []
            if not self.depths:
                raise ConfigError(f"{where(config)}: {key}.depth_source: no PNGs in {ddir}")
        self._index = 0
        self._open = False

    # --- lifecycle ----------------------------------------------------------------------------
    def connect(self) -> None:
        if self.is_connected:
            return
        if self.mode == "folder":
            self._open = True
        else:
            dai = import_depthai()
            p = dai.Pipeline(createImplicitDevice=False)
            node = p.create(dai.node.ReplayVideo)
            node.setReplayVideoFile(self.source)
            node.setOutFrameType(dai.ImgFrame.Type.BGR888i)
            node.setLoop(self.opts.loop)
            if self.opts.width is not None:
                node.setSize(self.opts.width, self.opts.height)
            self._queue = node.out.createOutputQueue(maxSize=1, blocking=False)
            self._t0 = time.monotonic()  # before the first frame can be stamped
            try:
                p.start()
            except RuntimeError as e:
                raise DeviceError(self.name, f"cannot replay {self.source}: {' '.join(str(e).split())[:200]}") from None
            self._pipeline = p
        if self.mode == "folder":
            self._t0 = time.monotonic()
        self._index = 0

    @property
    def is_connected(self) -> bool:
        return self._open or self._pipeline is not None

    def disconnect(self) -> None:
        self._open = False
        super().disconnect()

    def status(self) -> str:
        what = f"{len(self.images)} images" if self.mode == "folder" else "video via depthai ReplayVideo"
        return f"replay of {self.source} ({what})"

    # --- frames -------------------------------------------------------------------------------
    def _depth(self, i: int) -> np.ndarray | None:
        if not self.depths:
            return None
        mm = cv2.imread(str(self.depths[i % len(self.depths)]), cv2.IMREAD_UNCHANGED)
        if mm is None:
            raise DeviceError(self.name, f"cannot read depth image {self.depths[i % len(self.depths)]}")
        return mm.astype(np.float32) / 1000.0

    def grab(self) -> Frame:
        if not self.is_connected:
            raise DeviceError(self.name, "camera not connected; connect first")
        i = self._index
        self._index += 1
        stamp = time.monotonic() - self._t0
        if self.mode == "depthai":
            msg = self._next_message()
            return self._frame(msg.getCvFrame(), self._depth(i), self._stamp(msg))
        if i >= len(self.images) and not self.opts.loop:
            raise DeviceError(self.name, f"replay of {self.source} ended after {len(self.images)} frames (loop: false)")
        path = self.images[i % len(self.images)]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DeviceError(self.name, f"cannot read image {path}")
        if self.opts.width is not None and (bgr.shape[1], bgr.shape[0]) != (self.opts.width, self.opts.height):
            bgr = cv2.resize(bgr, (self.opts.width, self.opts.height), interpolation=cv2.INTER_AREA)
        return self._frame(bgr, self._depth(i), stamp)


def build(spec: DeviceSpec, config: CellConfig, name: str = "camera", robot=None, **_) -> ReplayCamera:
    cam = ReplayCamera(name, parse_options(ReplayOptions, spec, config, f"cameras.{name}"), config, robot)
    cam.connect()
    return cam
