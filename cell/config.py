"""Cell config (recipes/cells/*.yaml): devices, calibrations, named poses and frames, limits.

A device entry names its implementation with ``type:`` (``sim``, ``ur``, ``robotiq``, ``oak``, ``replay``);
its other keys belong to that implementation, which validates them with its own pydantic model when the
cell is opened (`cell.devices.open_cell`). Poses and frames are UR pose vectors [x, y, z, rx, ry, rz] in the
robot base frame (metres, axis-angle radians).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError

from cell.errors import ConfigError, validation_lines
from cell.geometry import pose_to_T
from cell.safety import Limits

PoseVec = tuple[float, float, float, float, float, float]

#: Where `--cell NAME` and a recipe's ``cell: NAME`` look when NAME is not a path.
CELLS_DIR = Path(__file__).resolve().parent.parent / "recipes" / "cells"


class DeviceSpec(BaseModel):
    """One device entry; keys other than ``type`` are checked by the implementation."""

    model_config = ConfigDict(extra="allow")
    type: str

    def options(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class PerceptionSettings(BaseModel):
    """Which perception the cell's skills use unless a recipe says otherwise (``perception:`` block)."""

    model_config = ConfigDict(extra="forbid")
    segmenter: Literal["classical", "learned"] = Field(
        "classical", description="cable segmentation: colour/contrast rules, or the shipped U-Net")


class CellConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str
    description: str = ""
    tick_hz: float = Field(50.0, gt=0, le=1000, description="behaviour-tree ticks per second")
    robot: DeviceSpec
    gripper: DeviceSpec
    cameras: dict[str, DeviceSpec] = Field(default_factory=dict)
    operator: DeviceSpec = Field(default_factory=lambda: DeviceSpec(type="sim"))
    poses: dict[str, PoseVec] = Field(default_factory=dict)
    frames: dict[str, PoseVec] = Field(default_factory=dict)
    limits: Limits = Field(default_factory=Limits)
    perception: PerceptionSettings = Field(default_factory=PerceptionSettings)
    sim: dict[str, Any] = Field(default_factory=dict, description="world settings, checked by cell.sim")

    _path: Path | None = PrivateAttr(default=None)
    _hash: str = PrivateAttr(default="")

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def content_hash(self) -> str:
        """sha256 of the config file's bytes (recorded with every run)."""
        return self._hash

    @property
    def is_sim(self) -> bool:
        return self.robot.type == "sim"

    def named_pose(self, name: str) -> np.ndarray:
        if name not in self.poses:
            raise ConfigError(f"{self._where()}: poses.{name}: no such pose; defined: {', '.join(self.poses) or 'none'}")
        return np.asarray(self.poses[name], dtype=float)

    def named_frame(self, name: str) -> np.ndarray:
        if name not in self.frames:
            raise ConfigError(f"{self._where()}: frames.{name}: no such frame; defined: {', '.join(self.frames) or 'none'}")
        return pose_to_T(self.frames[name])

    def _where(self) -> str:
        return str(self._path) if self._path else f"cell {self.name!r}"


def resolve_cell_path(ref: str | Path, relative_to: Path | None = None) -> Path:
    """A cell reference → file: a path (relative to ``relative_to`` or the cwd), or a bare name in recipes/cells."""
    p = Path(ref)
    candidates = []
    if p.is_absolute():
        candidates.append(p)
    else:
        if relative_to is not None:
            candidates.append(relative_to / p)
        candidates.append(Path.cwd() / p)
        if p.suffix == "":
            candidates.append(CELLS_DIR / f"{p}.yaml")
        candidates.append(CELLS_DIR / p.name)
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise ConfigError(f"{ref}: cell config not found (looked in: {', '.join(str(c) for c in candidates)})")


def load_cell_config(ref: str | Path, relative_to: Path | None = None) -> CellConfig:
    """Load and validate a cell config; every problem in one ConfigError, one line per problem."""
    path = resolve_cell_path(ref, relative_to)
    raw = path.read_bytes()
    try:
        data = yaml.safe_load(raw)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        raise ConfigError(f"{path}{line}: not valid YAML: {getattr(e, 'problem', e)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a cell config is a mapping with name, robot, gripper, cameras, poses, frames")
    try:
        cfg = CellConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError("\n".join(validation_lines(e, str(path), model=CellConfig))) from None
    cfg._path = path
    cfg._hash = hashlib.sha256(raw).hexdigest()
    return cfg
