"""Helpers shared by the DLO-in-hole skills (scan_cable, grasp, correct_tip, insert, pull_test …).

Geometry conventions (seed 001 §V): ``g`` is the gripper (TCP) frame — z out between the fingertips, the
fingers open along ±y, a grasped wire lies along x with its tip towards +x. Poses are UR pose vectors in the
robot base frame (metres, axis-angle); ``T_a_b`` maps b-coordinates to a. Nothing here reads the simulator's
ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from cell.errors import ConfigError
from cell.geometry import inv, T_to_pose
from perception.dlo import DloParams, perceive_dlo
from perception.tip import rot_y, rot_z, select_tip
from perception.types import CableInstance, DloResult, Shape3D

#: Gripper pointing straight down with its x axis along base +x (the cell config's convention).
R_DOWN = np.diag([1.0, -1.0, -1.0])


def blackboard(skill: py_trees.behaviour.Behaviour, read: tuple[str, ...] = (), write: tuple[str, ...] = ()):
    """A blackboard client for ``skill`` with READ access to ``read`` and WRITE access to ``write``."""
    bb = skill.attach_blackboard_client(name=skill.name)
    for key in read:
        bb.register_key(key=key, access=py_trees.common.Access.READ)
    for key in write:
        bb.register_key(key=key, access=py_trees.common.Access.WRITE)
    return bb


def bb_get(bb, key: str) -> Any:
    """The value under ``key`` or None when nothing has written it yet."""
    return bb.get(key) if bb.exists(key) else None


def hole_frame(skill, hole: str) -> np.ndarray:
    """T_base_hole of ``hole`` (``terminal_1`` or ``hole_terminal_1``): the cell config's frame hole_<name>, z
    into the hole; ``skill`` fails with ``unknown_hole`` where the cell has none."""
    try:
        return skill.cell.frame(hole if hole.startswith("hole_") else f"hole_{hole}")
    except ConfigError as e:
        skill.fail("unknown_hole", str(e))


def down_pose(position: np.ndarray, heading: float) -> np.ndarray:
    """UR pose with the TCP at ``position`` (m), pointing down, its x axis at ``heading`` (rad) in the xy plane."""
    T = np.eye(4)
    T[:3, :3] = rot_z(heading) @ R_DOWN
    T[:3, 3] = position
    return T_to_pose(T)


# --- perception of one frame ----------------------------------------------------------------------

def segmenter_for(skill) -> str:
    """The segmentation method a skill uses: its own ``method`` parameter when the recipe sets one, else the
    cell config's ``perception.segmenter``."""
    return getattr(skill.params, "method", None) or skill.cell.config.perception.segmenter


def perceive(rgb: np.ndarray, method: str = "classical", min_length_px: float = 20.0) -> DloResult:
    """Cable instances of one RGB image (`perception.dlo.perceive_dlo`), keeping instances down to
    `min_length_px`: the stub of wire a gripper camera sees is shorter than a photo's cables."""
    return perceive_dlo(rgb, method=method, params=DloParams(min_length_px=min_length_px))


def instance_colour(inst: CableInstance, rgb: np.ndarray) -> np.ndarray:
    """Median RGB (0–1) of the image under an instance's centreline."""
    h, w = rgb.shape[:2]
    px = np.rint(inst.points).astype(int)
    px[:, 0] = np.clip(px[:, 0], 0, w - 1)
    px[:, 1] = np.clip(px[:, 1], 0, h - 1)
    return np.median(rgb[px[:, 1], px[:, 0]].astype(float), axis=0) / 255.0


def colour_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two RGB colours after normalising brightness (chromaticity, so lighting matters less)."""
    a = np.asarray(a, float) / max(float(np.sum(a)), 1e-6)
    b = np.asarray(b, float) / max(float(np.sum(b)), 1e-6)
    return float(np.linalg.norm(a - b))


def pick_by_colour(instances: list[CableInstance], rgb: np.ndarray, colour: tuple[float, float, float],
                   max_distance: float = 0.15, min_length_px: float = 0.0) -> int | None:
    """Index of the longest instance whose colour is within ``max_distance`` (chromaticity) of ``colour``."""
    best, best_len = None, -1.0
    for i, inst in enumerate(instances):
        if inst.length_px < min_length_px:
            continue
        if colour_distance(instance_colour(inst, rgb), colour) > max_distance:
            continue
        if inst.length_px > best_len:
            best, best_len = i, inst.length_px
    return best


# --- the cable's 3D model (what scan_cable leaves on the blackboard) ----------------------------------

@dataclass
class CableModel:
    """The chosen cable's 3D shape, base frame, metres, ordered from the clamped (or far) end to the free tip.

    points: N×3 dense samples of the triangulated spline (seed 001 eq. 4); tip/tip_direction: the free end and
    the unit vector pointing out of it; length_m: the visible length; diameter_m: the wire's diameter from its
    width in the views (`perception.triangulate.cable_diameter_m`; None when it could not be read).
    """

    points: np.ndarray
    shape: Shape3D | None = None
    colour: tuple[float, float, float] | None = None
    diameter_m: float | None = None
    measurements: dict[str, Any] = field(default_factory=dict)

    @property
    def tip(self) -> np.ndarray:
        return self.points[-1]

    @property
    def arc(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])

    @property
    def length_m(self) -> float:
        return float(self.arc[-1])

    def tip_direction(self, window_m: float = 0.004) -> np.ndarray:
        return self.tangent_at(window_m / 2, window_m)

    def point_at(self, distance_from_tip: float) -> np.ndarray:
        """The point ``distance_from_tip`` (m of arc) back from the tip."""
        s = self.arc
        target = s[-1] - distance_from_tip
        return np.array([np.interp(target, s, self.points[:, k]) for k in range(3)])

    def tangent_at(self, distance_from_tip: float, window_m: float = 0.01) -> np.ndarray:
        """Unit tangent (pointing towards the tip) at ``distance_from_tip``, the chord over ±window/2."""
        a = self.point_at(min(self.length_m, distance_from_tip + window_m / 2))
        b = self.point_at(max(0.0, distance_from_tip - window_m / 2))
        d = b - a
        return d / max(float(np.linalg.norm(d)), 1e-12)


def orient_to_tip(points: np.ndarray, anchor: np.ndarray | None) -> np.ndarray:
    """Order points so that the last one is the free tip: the end farther from ``anchor`` (the clamp)."""
    if anchor is None:
        return points
    if np.linalg.norm(points[0] - anchor) > np.linalg.norm(points[-1] - anchor):
        return points[::-1].copy()
    return points


# --- tip estimation in the correction area (seed 001 §V) ----------------------------------------------

@dataclass
class TipInGripper:
    """The wire's tip in the gripper frame: position (m) and unit direction pointing out of the tip."""

    position: np.ndarray
    direction: np.ndarray


def ray_plane(origin: np.ndarray, direction: np.ndarray, plane_point: np.ndarray,
              plane_normal: np.ndarray) -> np.ndarray | None:
    """Intersection of a ray with a plane (base frame, m); None when parallel."""
    den = float(direction @ plane_normal)
    if abs(den) < 1e-9:
        return None
    t = float((plane_point - origin) @ plane_normal) / den
    return origin + t * direction


def pixel_ray(px: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(origin, unit direction) in the base frame of the ray through pixel ``px`` (x col, y row)."""
    d_cam = np.array([(px[0] - K[0, 2]) / K[0, 0], (px[1] - K[1, 2]) / K[1, 1], 1.0])
    d = T_base_cam[:3, :3] @ d_cam
    return T_base_cam[:3, 3].copy(), d / np.linalg.norm(d)


def correction_angles(direction_g: np.ndarray) -> tuple[float, float]:
    """(α, β) of eq. 6: R_z(α) R_y(β) turns the tip direction (gripper frame) onto +x_g exactly."""
    t = np.asarray(direction_g, float) / np.linalg.norm(direction_g)
    alpha = -float(np.arcsin(np.clip(t[1], -1.0, 1.0)))
    beta = float(np.arctan2(t[2], t[0]))
    return alpha, beta


def insertion_gripper_T(T_base_hole: np.ndarray, tip_g: TipInGripper, s: float, rotate: bool) -> np.ndarray:
    """Gripper pose (4×4, base) that puts the tip ``s`` metres along the hole axis from its entry (eqs. 5–6).

    The nominal gripper orientation at the hole points down with x_g along the hole axis (z_hole) and z_g
    against the hole frame's x (up). With ``rotate`` the gripper turns about the tip by R_z(α) R_y(β) so the
    measured tip direction lies on the hole axis; the position then puts the tip on the axis (eq. 5).
    """
    z_h, x_h = T_base_hole[:3, 2], T_base_hole[:3, 0]
    R_nom = np.column_stack([z_h, np.cross(-x_h, z_h), -x_h])
    R = R_nom
    if rotate:
        alpha, beta = correction_angles(tip_g.direction)
        R = R_nom @ rot_z(alpha) @ rot_y(beta)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = T_base_hole[:3, 3] + s * z_h - R @ tip_g.position
    return T


def to_gripper(T_base_g: np.ndarray, p_base: np.ndarray) -> np.ndarray:
    """A base-frame point (m) in the gripper frame."""
    return (inv(T_base_g) @ np.r_[p_base, 1.0])[:3]


def image_tip(instances: list[CableInstance], toward: tuple[float, float], window_px: float,
              index: int | None = None, near_px: np.ndarray | None = None, near_radius_px: float = 60.0,
              mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, CableInstance] | None:
    """The tip in an image: (point px, unit direction px out of the cable, instance), or None.

    The tip is the endpoint farthest along ``toward`` (seed 001: min row in the gripper camera, min column in
    the side camera). With ``near_px`` (where the tip is expected, e.g. the grasp-time model projected) only
    endpoints within ``near_radius_px`` of it compete (None if there is none) — the rest of a grasped wire
    hangs in view too, and a finger may cut it into pieces.

    The direction is the principal axis of the last ``window_px`` of wire: of the mask pixels there when
    ``mask`` is given (symmetric about the centreline, so the spline's end effects do not tilt it), else of
    the centreline points — a long window averages out pixel noise, and the wire's last segment is straight.
    The point is the centreline's end projected onto that axis.
    """
    if near_px is None:
        tip = select_tip(instances, toward=toward, instance_index=index)
        if not tip.ok:
            return None
        inst, end = instances[tip.instance_index], tip.point_px
    else:
        ends = [(float(np.linalg.norm(e - near_px)), float(e @ np.asarray(toward, float)), i, e)
                for i, inst in enumerate(instances) for e in inst.endpoints]
        close = [e for e in ends if e[0] <= near_radius_px]
        if not close:
            return None
        _, _, i, end = max(close, key=lambda e: e[1])
        inst = instances[i]
    pts = inst.points
    if np.linalg.norm(pts[0] - end) < np.linalg.norm(pts[-1] - end):
        pts = pts[::-1]  # now pts[-1] is the tip
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    sel = s >= s[-1] - window_px
    if sel.sum() < 3:
        sel[-3:] = True
    seg = pts[sel]
    samples = seg
    if mask is not None:
        ys, xs = np.nonzero(mask > 0)
        pix = np.column_stack([xs, ys]).astype(float)
        # mask pixels near this stretch of centreline (within the wire's radius + 1.5 px)
        near = np.zeros(len(pix), bool)
        lo, hi = seg.min(axis=0) - inst.radius_px - 3, seg.max(axis=0) + inst.radius_px + 3
        box = np.all((pix >= lo) & (pix <= hi), axis=1)
        if box.any():
            cand = pix[box]
            d2 = np.min(((cand[:, None, :] - seg[None, :, :]) ** 2).sum(axis=2), axis=1)
            near[np.nonzero(box)[0][d2 <= (inst.radius_px + 1.5) ** 2]] = True
        if near.sum() >= 10:
            samples = pix[near]
    centre = samples.mean(axis=0)
    _, _, vt = np.linalg.svd(samples - centre)
    d = vt[0]
    if d @ (pts[-1] - seg[0]) < 0:
        d = -d
    point = centre + float((pts[-1] - centre) @ d) * d  # the end projected on the fitted axis
    return point, d, inst
