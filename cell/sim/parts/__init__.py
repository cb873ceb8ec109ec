"""Scene parts of the simulated cell. Each part owns its MJCF fragment, every name under its prefix.

A part returns a `Fragment`: XML snippets for the sections of one MJCF document (assets, worldbody,
equality, actuator, sensor) that `cell.sim.scene` concatenates. World coordinates are the robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class Fragment:
    asset: list[str] = field(default_factory=list)
    worldbody: list[str] = field(default_factory=list)
    equality: list[str] = field(default_factory=list)
    actuator: list[str] = field(default_factory=list)
    sensor: list[str] = field(default_factory=list)


def vec(v) -> str:
    """Numbers as an MJCF attribute value."""
    return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """3×3 rotation → MuJoCo quaternion (w, x, y, z)."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def R_mj_from_cv(R_cv: np.ndarray) -> np.ndarray:
    """Camera rotation with OpenCV axes (x right, y down, z forward) → MuJoCo camera axes (y up, looks along −z)."""
    return np.asarray(R_cv) @ np.diag([1.0, -1.0, -1.0])
