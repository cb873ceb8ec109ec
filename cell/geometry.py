"""Pose and transform helpers.

Conventions: a transform ``T_a_b`` is a 4×4 homogeneous matrix mapping b-coordinates to a-coordinates;
a UR pose vector is ``[x, y, z, rx, ry, rz]`` in metres with an axis-angle rotation vector (radians),
exactly as ur_rtde's ``getActualTCPPose``/``moveL`` use it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation


def make_T(R: np.ndarray | Rotation | None = None, t: Sequence[float] | None = None) -> np.ndarray:
    """A 4×4 transform from a rotation (matrix or Rotation) and a translation in metres."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, dtype=float)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float)
    return T


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (no general matrix inverse)."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def pose_to_T(pose: Sequence[float]) -> np.ndarray:
    """UR pose vector [x, y, z, rx, ry, rz] → 4×4 transform."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise ValueError(f"a pose is 6 finite numbers [x, y, z, rx, ry, rz], got {pose!r}")
    return make_T(Rotation.from_rotvec(p[3:]), p[:3])


def T_to_pose(T: np.ndarray) -> np.ndarray:
    """4×4 transform → UR pose vector [x, y, z, rx, ry, rz]."""
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4×4 transform to (N, 3) points."""
    pts = np.asarray(points, dtype=float)
    return pts @ T[:3, :3].T + T[:3, 3]


def pose_error(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """(position error in metres, rotation error in radians) between two UR pose vectors."""
    Ta, Tb = pose_to_T(a), pose_to_T(b)
    dp = float(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]))
    dR = Rotation.from_matrix(Ta[:3, :3].T @ Tb[:3, :3]).magnitude()
    return dp, float(dR)


def interpolate_pose(a: Sequence[float], b: Sequence[float], s: float) -> np.ndarray:
    """Pose at fraction ``s`` ∈ [0, 1] from a to b: linear in position, slerp in rotation."""
    Ta, Tb = pose_to_T(a), pose_to_T(b)
    t = (1 - s) * Ta[:3, 3] + s * Tb[:3, 3]
    Ra, Rb = Rotation.from_matrix(Ta[:3, :3]), Rotation.from_matrix(Tb[:3, :3])
    delta = (Ra.inv() * Rb).as_rotvec()
    R = Ra * Rotation.from_rotvec(s * delta)
    return np.concatenate([t, R.as_rotvec()])
