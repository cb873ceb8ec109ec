"""Cameras: fixed ones at a cell frame, eye-in-hand ones inside the gripper's hand body.

Poses are given with OpenCV camera axes (x right, y down, z forward) — T_base_cam for a fixed camera,
T_tcp_cam for an eye-in-hand one — and converted here to MuJoCo's camera axes (y up, looking along −z).
"""

from __future__ import annotations

import numpy as np

from cell.sim.parts import R_mj_from_cv, vec


def camera_xml(name: str, T_parent_cam_cv: np.ndarray, fovy: float) -> str:
    R = R_mj_from_cv(T_parent_cam_cv[:3, :3])
    return (f'<camera name="{name}" pos="{vec(T_parent_cam_cv[:3, 3])}" '
            f'xyaxes="{vec(R[:, 0])} {vec(R[:, 1])}" fovy="{fovy:.6g}"/>')


def intrinsics(width: int, height: int, fovy_deg: float) -> np.ndarray:
    """K of a MuJoCo camera: square pixels, principal point at the image centre (pixel-centre convention)."""
    f = (height / 2) / np.tan(np.radians(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
