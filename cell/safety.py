"""Pure safety checks and clamps applied to every robot and gripper command.

`Robot` and `Gripper` in `cell.devices.base` call these before handing a command to an implementation,
so no device — real or simulated — can skip them. Checks raise `SafetyError` with a one-line reason;
clamps return the value that is actually sent.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from cell.errors import SafetyError


class Limits(BaseModel):
    """Cell limits from the cell config's ``limits:`` block (base frame, SI units)."""

    model_config = ConfigDict(extra="forbid")

    workspace_min: tuple[float, float, float] = (-0.8, -0.8, -0.02)
    workspace_max: tuple[float, float, float] = (0.8, 0.8, 0.9)
    max_linear_speed: float = Field(0.5, gt=0, description="m/s")
    max_linear_accel: float = Field(2.0, gt=0, description="m/s²")
    max_joint_speed: float = Field(2.0, gt=0, description="rad/s")
    max_joint_accel: float = Field(4.0, gt=0, description="rad/s²")
    max_gripper_force: float = Field(140.0, gt=0, description="N")

    @model_validator(mode="after")
    def _box(self) -> "Limits":
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max)):
            raise ValueError("limits.workspace_min must be below workspace_max on every axis")
        return self


def check_pose(pose: Sequence[float], limits: Limits) -> np.ndarray:
    """The pose as an array, or SafetyError if it is malformed or its position leaves the workspace box."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise SafetyError(f"pose must be 6 finite numbers [x, y, z, rx, ry, rz], got {list(pose)!r}")
    lo, hi = np.asarray(limits.workspace_min), np.asarray(limits.workspace_max)
    if np.any(p[:3] < lo) or np.any(p[:3] > hi):
        raise SafetyError(
            f"target position {np.round(p[:3], 4).tolist()} m is outside the workspace box "
            f"{list(limits.workspace_min)}..{list(limits.workspace_max)} (cell config limits)"
        )
    return p


def clamp(value: float, maximum: float) -> float:
    """|value| limited to ``maximum`` (keeps the sign)."""
    return float(np.clip(value, -maximum, maximum))


def clamp_twist(v: Sequence[float], limits: Limits) -> np.ndarray:
    """A [vx, vy, vz, wx, wy, wz] twist scaled down so its linear part respects max_linear_speed."""
    tw = np.asarray(v, dtype=float)
    if tw.shape != (6,) or not np.all(np.isfinite(tw)):
        raise SafetyError(f"a twist is 6 finite numbers, got {list(v)!r}")
    n = float(np.linalg.norm(tw[:3]))
    if n > limits.max_linear_speed:
        tw = tw * (limits.max_linear_speed / n)
    return tw
