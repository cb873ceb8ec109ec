"""Cable tip pose and the tip corrections of seed 001 §V (eqs. 5–6), for the DLO-in-hole skills.

Frames and units: `g` is the gripper (TCP) frame; T_grip_cam (4×4) maps gripper-camera coordinates (OpenCV axes)
to the gripper frame; metres and radians; pixels (x column, y row).

- `select_tip`: the tip is the cable endpoint farthest along an image direction — the paper takes the endpoint
  with the minimum row in the gripper camera (`toward=(0, -1)`) and the minimum column in the side camera
  (`toward=(-1, 0)`); its direction is the spline's end tangent pointing out of the cable.
- `gripper_camera_correction` (Fig. 5): the tip pixel is back-projected onto the plane at the fixed depth
  `depth_m` in front of the gripper camera (the cable hangs from the fingers, so its depth is the static camera–
  gripper distance) and expressed in the gripper frame: (x_t, y_t). dx = x_t − x_g and dy = y_t − y_g with the
  gripper origin x_g = y_g = 0. α is the rotation about z_g that turns the observed tip direction (in the x_g–y_g
  plane) onto the wanted one (the hole's approach direction expressed in the gripper frame).
- `side_camera_correction` (Fig. 6): the side camera is not calibrated; its pixels are scaled to metres by the
  known grasped length L (from the 3D model at grasp time): s = L / (image arc length from grasp to tip). The
  offset of the tip from the grasp point, mapped to gripper axes by the camera's nominal axis alignment, gives
  dz (along z_g); β is the rotation about y_g that turns the observed tip direction (x_g–z_g plane) onto the
  wanted one.
- `grasped_wire`: the wire that leaves the fingers at a known pixel of a camera on the gripper — the
  segmentation's instance that does, or, where the segmenter lost the wire there, the wire read off the photo
  from that pixel on (not in the paper, whose masks come from a segmenter trained on its own cell).
- `tip_frame` (eqs. 5–6): the corrected target frame of the insertion, T_grip_tip = [R_z(α) R_y(β) | (dx, dy,
  dz)], and `gripper_goal_for_tip` the gripper pose that puts that tip frame on a goal frame (e.g. the hole).
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from perception._path_joins import _side_offset, _walk_ends, locate_ends
from perception._photo_sampling import side_contrast
from perception.curves import arc_length, fit_spline, point_to_polyline
from perception.dlo import DloParams, centre_on_image, clear_of_mask, support_mask
from perception.segment import LAB_WEIGHTS
from perception.types import CableInstance, GripperCorrection, SideCorrection, TipEstimate


def tip_of(instance: CableInstance, at_start: bool, tangent_window_px: float | None = None,
           mask: np.ndarray | None = None, rgb: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(tip point px, unit direction px pointing out of the cable) at one end of an instance.

    Without `mask` (the paper's spline tangent): the slope at the tip of a quadratic fitted (least squares, in
    arc length) to the spline's last `tangent_window_px` px (default max(12, 6·radius)). With the cable's
    `mask` (H×W, nonzero = cable, the mask the instance came from): `fit_end_to_mask` refines both from the
    mask's pixels — the spline near an end is the instance stage's extrapolation, the mask is the measurement.
    An end clear of the mask (walked on along the photo by the instance stage) keeps the fit's line and
    direction and the walk's length. With the photo (`rgb`, H×W×3) the fit reads the wire's own pixels at that
    end (`end_pixels`) instead of the mask's, where the wire stands out from the surface there.
    """
    win = tangent_window_px if tangent_window_px is not None else max(12.0, 6.0 * instance.radius_px)
    L = max(instance.length_px, 1e-6)
    f = min(0.6, win / L)
    n = max(5, int(win / 1.5))
    u = np.linspace(0.0, f, n) if at_start else np.linspace(1.0, 1.0 - f, n)
    p = instance.sample(u)
    s = arc_length(p)
    if s[-1] < 1e-6:
        return p[0], np.array([1.0, 0.0])
    deg = 2 if n >= 6 and s[-1] > 4.0 else 1
    A = np.vander(s, deg + 1)  # columns s^deg … 1
    coef, *_ = np.linalg.lstsq(A, p, rcond=None)
    d = -coef[-2]  # d/ds at s = 0 points into the cable; out of it is the opposite
    nd = np.linalg.norm(d)
    if nd < 1e-9:
        d, nd = p[0] - p[-1], np.linalg.norm(p[0] - p[-1]) + 1e-12
    p0, d0 = p[0], d / nd
    own = end_pixels(_check_photo(rgb), instance, p0, d0) if rgb is not None else None
    mask = own if own is not None else mask
    if mask is not None:
        fit = fit_end_to_mask(mask, p0, d0, instance.radius_px, centreline=instance.points, max_window_px=0.6 * L)
        if fit is not None:
            tip, direction = fit
            ahead = float((p0 - tip) @ direction)
            if own is None and ahead > 0.0 and clear_of_mask(mask, p0):
                # The end lies past the mask: the instance stage walked on along the photo where the segmenter
                # lost the wire's last millimetres (`perception.dlo`, `follow_the_photo`). The mask still gives
                # the direction and the line; the walk says how far the wire goes along it. The photo's own
                # pixels are the wire's outline there, the end included: where they stop, the wire does.
                tip = tip + ahead * direction
            return tip, direction
    return p0, d0


def _check_photo(rgb: np.ndarray) -> np.ndarray:
    """`rgb` itself where it is an H×W×3 uint8 photo; else a ValueError that says what it is."""
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        what = (f"shape {rgb.shape}, dtype {rgb.dtype}" if isinstance(rgb, np.ndarray) else type(rgb).__name__)
        raise ValueError(f"rgb: expected an H×W×3 uint8 photo, got {what}")
    return rgb


def end_pixels(rgb: np.ndarray, instance: CableInstance, end_px: np.ndarray, direction_px: np.ndarray,
               window_radii: float = 20.0, past_radii: float = 3.0, margin_px: float = 4.0,
               min_contrast: float = 10.0) -> np.ndarray | None:
    """The wire's own pixels at one end, read off the photo: an H×W bool mask, or None where the wire does not
    stand out from the surface there.

    Around the instance's last `window_radii` radii before `end_px` and `past_radii` radii straight on past it
    (along the outward `direction_px`), within radius + `margin_px` of that line, a pixel is wire where its colour
    is nearer the wire's — the median along the centreline there — than the surface's beside it: the colour
    one radius + 4.5 px to the side of the nearest centreline point, on the pixel's side (Lab, L weighted 0.6, as
    everywhere in the instance stage). A segmenter's mask is a blurred, resampled copy of the wire's outline
    (a network's fades before a cut end and leans toward the brighter side); the photo at its own resolution,
    split by the two colours that meet there, is the outline itself. The wire is the part of that split joined
    to the instance's centreline, opened by 3×3 px first (a textured surface's specks of the wire's colour past
    the end would otherwise carry the tip on). None where the wire's colour is within `min_contrast` of the
    surface's on either side (the split would be noise).
    """
    h, w = rgb.shape[:2]
    r = max(float(instance.radius_px), 1.0)
    pts = np.asarray(instance.points, float)
    if np.linalg.norm(pts[0] - end_px) < np.linalg.norm(pts[-1] - end_px):
        pts = pts[::-1]  # now toward the end
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    line = pts[s >= s[-1] - window_radii * r]
    d = np.asarray(direction_px, float) / max(float(np.linalg.norm(direction_px)), 1e-12)
    past = np.asarray(end_px, float) + np.arange(1.0, past_radii * r + 1.0)[:, None] * d
    line = np.concatenate([line, past])
    if len(line) < 3:
        return None
    t = np.gradient(line, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    reach = r + margin_px
    x0, y0 = (max(int(np.floor(line[:, k].min() - reach - 6.0)), 0) for k in (0, 1))
    x1 = min(int(np.ceil(line[:, 0].max() + reach + 6.0)) + 1, w)
    y1 = min(int(np.ceil(line[:, 1].max() + reach + 6.0)) + 1, h)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2LAB).astype(np.float32) * LAB_WEIGHTS

    def colour_at(q: np.ndarray) -> np.ndarray:
        xy = np.clip(np.round(q).astype(int), [x0, y0], [x1 - 1, y1 - 1])
        return lab[xy[:, 1] - y0, xy[:, 0] - x0]

    n_body = len(line) - len(past)  # the instance's own points; the rest run on past its end
    wire = np.median(colour_at(line[:n_body]), axis=0)
    off = r + 4.5
    left, right = colour_at(line + off * nrm), colour_at(line - off * nrm)
    if min(np.median(np.linalg.norm(left - wire, axis=1)), np.median(np.linalg.norm(right - wire, axis=1))) <= min_contrast:
        return None
    band = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.polylines(band, [np.round((line - [x0, y0]) * 16).astype(np.int32).reshape(-1, 1, 2)], False, 255,
                  max(1, int(round(2 * reach))), cv2.LINE_8, 4)
    ys, xs = np.nonzero(band)
    pix = np.column_stack([xs + x0, ys + y0]).astype(float)
    _, j = cKDTree(line).query(pix)
    side = ((pix - line[j]) * nrm[j]).sum(axis=1) >= 0.0
    surface = np.where(side[:, None], left[j], right[j])
    c = lab[ys, xs]
    is_wire = np.linalg.norm(c - wire, axis=1) < np.linalg.norm(c - surface, axis=1)
    # The wire is one piece: specks of a textured or noisy surface that happen to lie nearer the wire's colour
    # (alone, or as a fringe a px wide) are opened away, and only what stays joined to the wire's body is kept.
    local = np.zeros((y1 - y0, x1 - x0), np.uint8)
    local[ys[is_wire], xs[is_wire]] = 1
    local = cv2.morphologyEx(local, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    _, parts = cv2.connectedComponents(local, connectivity=8)
    body = np.clip(np.round(line[:n_body] - [x0, y0]).astype(int), 0, [x1 - x0 - 1, y1 - y0 - 1])
    keep = np.setdiff1d(np.unique(parts[body[:, 1], body[:, 0]]), [0])
    kept = np.isin(parts[ys, xs], keep)
    # Its width (px across, per px along the line): where it narrows to under half the wire's usual width for
    # 3 px running, from 4 radii before the instance's end on, the wire has ended — what runs on is the surface
    # (a dark stripe, a shadow) touching its end.
    along = arc_length(line)
    a = np.floor(along[j] + ((pix - line[j]) * t[j]).sum(axis=1)).astype(int)
    width = np.bincount(a[kept].clip(0), minlength=int(along[-1]) + 2)
    start = max(int(along[n_body - 1] - 4.0 * r), 1)
    usual = np.median(width[:start])
    if usual > 0:
        narrow = width < 0.5 * usual
        run = np.flatnonzero(narrow[start:-2] & narrow[start + 1:-1] & narrow[start + 2:])
        if run.size:
            kept &= a < start + run[0]
    out = np.zeros((h, w), bool)
    out[ys[kept] + y0, xs[kept] + x0] = True
    return out


def fit_end_to_mask(mask: np.ndarray, tip_px: np.ndarray, direction_px: np.ndarray, radius_px: float,
                    centreline: np.ndarray | None = None, window_radii: float = 16.0,
                    max_window_px: float | None = None, iterations: int = 8) -> tuple[np.ndarray, np.ndarray] | None:
    """Tip point and outward direction of a cable end fitted to the mask's pixels (sub-pixel), or None.

    In a frame along the current direction (t along it, n across it, origin at the current tip), every mask
    pixel of the tube's last `window_radii` radii (capped at `max_window_px`) that lies within radius + 2 px of
    the current centreline enters a least-squares quadratic n(t). A tube is symmetric about its centreline, so
    the fit through all its pixels is the centreline: both of the tube's sides weigh in, the quantisation of the
    mask's edges averages out over hundreds of pixels, and the quadratic follows a constant curvature without
    bias; where the fit's curvature κ turns the wire by more than 0.3 rad over the window, the window shrinks
    to 0.3/κ (at least 6 radii). The direction is the fit's slope at the last pixel along t (the cut end), the
    tip the fit at that t.
    The first round takes the pixels near `centreline` (the instance's spline points, px) — or near the straight
    line through the tip when None —, later rounds those near the previous fit, in the frame of the new tip and
    direction, until the direction moves by < 0.01° (at most `iterations` rounds). None when too few pixels are
    found (keep the spline's estimate then).
    """
    m = np.asarray(mask)
    if m.ndim != 2 or not np.isfinite(radius_px) or radius_px <= 0:
        return None
    tip = np.asarray(tip_px, float).copy()
    d = np.asarray(direction_px, float) / max(float(np.linalg.norm(direction_px)), 1e-12)
    if not (np.isfinite(tip).all() and np.isfinite(d).all()):
        return None
    r = float(radius_px)
    W = max(12.0, window_radii * r)
    if max_window_px is not None:
        W = max(min(W, float(max_window_px)), 4.0 * r)
    reach = W + 2.0 * r + 4.0
    h, w = m.shape
    x0, x1 = int(max(0, np.floor(tip[0] - reach))), int(min(w, np.ceil(tip[0] + reach) + 1))
    y0, y1 = int(max(0, np.floor(tip[1] - reach))), int(min(h, np.ceil(tip[1] + reach) + 1))
    if x0 >= x1 or y0 >= y1:
        return None
    ys, xs = np.nonzero(m[y0:y1, x0:x1])
    pix = np.column_stack([xs + x0, ys + y0]).astype(float)
    if len(pix) < 10:
        return None
    near_line = None
    if centreline is not None:
        line = np.asarray(centreline, float).reshape(-1, 2)
        line = line[np.linalg.norm(line - tip, axis=1) <= reach + 4.0 * r]
        if len(line):
            near_line = point_to_polyline(pix, line)[0] <= r + 2.0
    coef = None  # the centreline n(t) in the current frame, from the previous round
    for _ in range(max(1, iterations)):
        nrm = np.array([-d[1], d[0]])
        rel = pix - tip
        t, n = rel @ d, rel @ nrm
        if coef is not None:
            band = np.abs(n - np.polyval(coef, t)) <= r + 2.0
        elif near_line is not None:
            band = near_line
        else:
            band = np.abs(n) <= r + 2.0
        sel = band & (t >= -W) & (t <= 2.0 * r + 3.0)
        if sel.sum() < max(10.0, 2.0 * W):  # a tube W px long has about 2·radius·W pixels
            return None
        tt, nn = t[sel], n[sel]
        deg = 2 if np.ptp(tt) > 4.0 * r else 1
        c, *_ = np.linalg.lstsq(np.vander(tt, deg + 1), nn, rcond=None)
        t_end = float(tt.max())
        slope = float(np.polyval(np.polyder(c), t_end))
        new_tip = tip + t_end * d + float(np.polyval(c, t_end)) * nrm
        new_d = (d + slope * nrm) / np.sqrt(1.0 + slope * slope)
        # The fitted centreline re-expressed in the new frame selects the next round's pixels.
        ts = np.linspace(t_end - W, t_end, 16)
        pts = tip + np.outer(ts, d) + np.outer(np.polyval(c, ts), nrm)
        rel2 = pts - new_tip
        coef = np.polyfit(rel2 @ new_d, rel2 @ np.array([-new_d[1], new_d[0]]), deg)
        moved = abs(float(np.arctan(slope)))
        tip, d = new_tip, new_d
        # A tight bend is not a parabola over a long window: keep the window's turning angle ≤ 0.3 rad.
        kappa = abs(2.0 * float(c[0])) if deg == 2 else 0.0
        W_bend = max(6.0 * r, 0.3 / kappa) if kappa > 1e-9 else W
        if W_bend < W - 1e-9:
            W, moved = W_bend, np.inf
        if moved < np.radians(0.01):
            break
    return tip, d


def select_tip(instances: list[CableInstance], toward: tuple[float, float] = (0.0, -1.0),
               instance_index: int | None = None, mask: np.ndarray | None = None,
               rgb: np.ndarray | None = None, grasp_px: np.ndarray | None = None) -> TipEstimate:
    """The endpoint farthest along `toward` (px direction; (0, −1) = minimum row) and its outward direction.

    instance_index: restrict to one instance (e.g. the grasped cable); None = search all endpoints.
    grasp_px: where the wire is held (`grasped_wire`'s grasp); when given, only each instance's end farther from
    it competes — a grasped wire's free end, also where the wire curves back against `toward` (its held end may
    lie farther along it).
    mask: the cable mask the instances came from; when given, the chosen end's point and direction are refined
    from the mask's pixels (`fit_end_to_mask`) — the endpoint is still chosen from the splines. rgb: the photo
    they came from; when given, from the wire's own pixels at that end on the photo (`end_pixels`; the mask's
    where the wire does not stand out there).
    """
    if not instances:
        return TipEstimate(ok=False, reason="no cable instance to take a tip from")
    t = np.asarray(toward, float)
    if not np.isfinite(t).all() or np.linalg.norm(t) < 1e-9:
        return TipEstimate(ok=False, reason=f"toward={toward!r} is not a direction")
    idxs = range(len(instances)) if instance_index is None else [instance_index]
    g = None if grasp_px is None else np.asarray(grasp_px, float).reshape(2)
    best = None
    for i in idxs:
        if not 0 <= i < len(instances):
            return TipEstimate(ok=False, reason=f"instance_index {i} out of range (have {len(instances)})")
        ends = (True, False)
        if g is not None:
            near = np.linalg.norm(instances[i].endpoints - g, axis=1)
            ends = (bool(near[0] > near[1]),)  # the free end: the start where the end lies nearer the grasp
        for at_start in ends:
            p, d = tip_of(instances[i], at_start)
            score = float(p @ t)
            if best is None or score > best[0]:
                best = (score, p, d, i, at_start)
    _, p, d, i, at_start = best
    if mask is not None or rgb is not None:
        p, d = tip_of(instances[i], at_start, mask=mask, rgb=rgb)
    return TipEstimate(ok=True, point_px=p, direction_px=d, instance_index=i)


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (rad) rotating vector a onto b about `axis` (right-hand rule), both projected ⟂ axis."""
    axis = axis / np.linalg.norm(axis)
    a = a - (a @ axis) * axis
    b = b - (b @ axis) * axis
    return float(np.arctan2(np.cross(a, b) @ axis, a @ b))


def backproject_at_depth(px: np.ndarray, K: np.ndarray, depth_m: float) -> np.ndarray:
    """Pixel(s) (…×2) → camera-frame point(s) (…×3, m) on the plane z_cam = depth_m."""
    px = np.asarray(px, float)
    K = np.asarray(K, float)
    x = (px[..., 0] - K[0, 2]) / K[0, 0]
    y = (px[..., 1] - K[1, 2]) / K[1, 1]
    return np.stack([x * depth_m, y * depth_m, np.full_like(x, depth_m)], axis=-1)


def gripper_camera_correction(tip: TipEstimate, K: np.ndarray, T_grip_cam: np.ndarray, depth_m: float,
                              wanted_dir_g: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> GripperCorrection:
    """dx, dy (m) and α (rad) of seed 001 §V from the tip seen by the gripper camera.

    tip: from `select_tip` on the gripper-camera image. K: 3×3 px. T_grip_cam: 4×4 gripper←camera.
    depth_m: fixed depth of the cable plane along the camera's optical axis (m). wanted_dir_g: the direction
    the tip must point, in the gripper frame (the hole's approach direction); only its x_g–y_g part matters.
    """
    if not tip.ok:
        return GripperCorrection(ok=False, reason=tip.reason)
    if not np.isfinite(depth_m) or depth_m <= 0:
        return GripperCorrection(ok=False, reason=f"depth_m must be a positive distance (got {depth_m})")
    T = np.asarray(T_grip_cam, float)
    p_cam = backproject_at_depth(tip.point_px, K, depth_m)
    q_cam = backproject_at_depth(tip.point_px + tip.direction_px * 10.0, K, depth_m)
    p_g = T[:3, :3] @ p_cam + T[:3, 3]
    q_g = T[:3, :3] @ q_cam + T[:3, 3]
    d_g = q_g - p_g
    alpha = _signed_angle(d_g, np.asarray(wanted_dir_g, float), np.array([0.0, 0.0, 1.0]))
    return GripperCorrection(ok=True, dx=float(p_g[0]), dy=float(p_g[1]), alpha=alpha, tip_g=p_g)


def side_camera_correction(tip: TipEstimate, grasp_px: np.ndarray, grasped_length_m: float,
                           image_path_px: float | None = None,
                           image_axes_g: np.ndarray = ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
                           wanted_dir_g: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> SideCorrection:
    """dz (m) and β (rad) of seed 001 §V from the uncalibrated side camera.

    tip: from `select_tip` on the side image. grasp_px: pixel of the grasp point (where the cable leaves the
    fingers). grasped_length_m: cable length from the grasp to the tip (m, from the 3D model). image_path_px:
    the image arc length between them along the spline (px; default: the straight distance). image_axes_g: the
    gripper-frame unit vectors of the image's +x (right) and +y (down) directions — the camera's nominal
    mounting (default: right = +x_g, down = −z_g). wanted_dir_g: the tip direction wanted, gripper frame.
    """
    if not tip.ok:
        return SideCorrection(ok=False, reason=tip.reason)
    g = np.asarray(grasp_px, float)
    if not np.isfinite(g).all():
        return SideCorrection(ok=False, reason="grasp_px contains NaN")
    if not np.isfinite(grasped_length_m) or grasped_length_m <= 0:
        return SideCorrection(ok=False, reason=f"grasped_length_m must be positive (got {grasped_length_m})")
    path = float(image_path_px) if image_path_px is not None else float(np.linalg.norm(tip.point_px - g))
    if path < 1.0:
        return SideCorrection(ok=False, reason="tip and grasp point coincide in the side image")
    s = grasped_length_m / path  # metres per pixel at the cable
    A = np.asarray(image_axes_g, float)  # rows: image x, image y → gripper frame
    offset_g = s * ((tip.point_px - g) @ A)
    d_g = tip.direction_px @ A
    beta = _signed_angle(d_g, np.asarray(wanted_dir_g, float), np.array([0.0, 1.0, 0.0]))
    return SideCorrection(ok=True, dz=float(offset_g[2]), beta=beta, metres_per_px=s)


def rot_z(a: float) -> np.ndarray:
    """3×3 rotation about z by `a` radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(b: float) -> np.ndarray:
    """3×3 rotation about y by `b` radians."""
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def tip_frame(dx: float, dy: float, dz: float, alpha: float = 0.0, beta: float = 0.0) -> np.ndarray:
    """Eqs. (5)–(6): T_grip_tip (4×4), the insertion target frame in the gripper frame.

    Position (x_g, y_g, z_g) + (dx, dy, dz) with the gripper origin at 0; orientation R_z(α) R_y(β), so that a
    gripper goal R'_g = R_g R_z(α) R_y(β) (eq. 6) turns the tip onto the wanted direction.
    """
    T = np.eye(4)
    T[:3, :3] = rot_z(alpha) @ rot_y(beta)
    T[:3, 3] = [dx, dy, dz]
    return T


def gripper_goal_for_tip(T_base_goal: np.ndarray, dx: float, dy: float, dz: float) -> np.ndarray:
    """The gripper pose (4×4, base frame) that puts the tip (at offset (dx, dy, dz) in the gripper frame) on the
    goal frame's origin, keeping the goal's orientation for the gripper: T_base_grip = T_base_goal · T(−d).
    With the orientation correction, pass T_base_goal already rotated as in eq. (6)."""
    T = np.array(T_base_goal, float)
    out = T.copy()
    out[:3, 3] = T[:3, 3] - T[:3, :3] @ np.array([dx, dy, dz])
    return out


def grasped_instance(instances: list[CableInstance], grasp_px: np.ndarray, max_dist_px: float = 40.0,
                     toward: tuple[float, float] | None = None, max_turn_deg: float = 60.0) -> int | None:
    """Index of the instance with an endpoint nearest `grasp_px` (where the wire leaves the fingers in the image,
    fixed for a camera on the gripper), or None when no endpoint is within `max_dist_px`. With `toward` (the
    image direction the grasped wire leaves the fingers in, e.g. the gripper's x axis) only instances that leave
    that end within `max_turn_deg` of it compete: a piece of clutter that happens to end by the fingers does not
    leave them along the gripper."""
    g = np.asarray(grasp_px, float)
    t = None if toward is None else np.asarray(toward, float) / max(float(np.linalg.norm(toward)), 1e-12)
    best = None
    for i, inst in enumerate(instances):
        near = np.linalg.norm(inst.endpoints - g, axis=1)
        d = float(near.min())
        if d > max_dist_px or (best is not None and d >= best[0]):
            continue
        if t is not None:
            pts = inst.points if near[0] <= near[1] else inst.points[::-1]
            if _leaving(pts, 3.0 * max(inst.radius_px, 2.0)) @ t < np.cos(np.radians(max_turn_deg)):
                continue
        best = (d, i)
    return None if best is None else best[1]


def _leaving(points: np.ndarray, window_px: float) -> np.ndarray:
    """Unit direction in which an ordered polyline leaves its first point, over its first `window_px` px (at
    least to its second point)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    j = min(max(int(np.searchsorted(s, window_px)), 1), len(points) - 1)
    d = points[j] - points[0]
    return d / max(float(np.linalg.norm(d)), 1e-12)


def grasped_wire(instances: list[CableInstance], rgb: np.ndarray, grasp_px: np.ndarray,
                 toward: tuple[float, float], start_px: float = 12.0, fan_deg: float = 40.0,
                 max_length_px: float = 400.0, min_length_px: float = 20.0,
                 params: DloParams | None = None) -> CableInstance | None:
    """The grasped wire in a view where it leaves the fingers at a known pixel (`grasp_px`) heading about along
    `toward` (a camera on the gripper; the side camera of seed 001 §V), or None when neither the segmentation's
    `instances` nor the photo show one there.

    The wire is the instance that leaves the grasp along `toward` (`grasped_instance`, an end within `start_px`).
    Where there is none — the segmenter lost the wire near the fingers or all of it, or what ends by the fingers
    is clutter lying across them — it is read off the photo from the grasp on: of the headings within `fan_deg`
    of `toward`, the one along which the first 20 px differ most from the surface on both sides starts it, and
    from there it walks on along what the photo shows, as the instance stage walks a path's end past its mask
    (`perception.dlo`, `follow_the_photo`: the cable's colour, a contrast from both sides), up to
    `max_length_px`; where it reaches an instance that runs on along it, that instance is the rest of the wire,
    and one lying across it is walked across. The walked end's last px are read off the photo
    (`locate_ends`), and the wire is centred on the photo (`centre_on_image`). The radius is the instance's,
    or read across the first stretch on the photo. A wire shorter than `min_length_px` is none.
    """
    _check_photo(rgb)
    p = params or DloParams()
    g = np.asarray(grasp_px, float).reshape(-1)
    t = np.asarray(toward, float).reshape(-1)
    if g.shape != (2,) or not np.isfinite(g).all():
        raise ValueError(f"grasp_px: expected a finite pixel (x, y), got {grasp_px!r}")
    if t.shape != (2,) or not np.isfinite(t).all() or np.linalg.norm(t) < 1e-9:
        raise ValueError(f"toward: expected an image direction (dx, dy), got {toward!r}")
    t = t / np.linalg.norm(t)
    k = grasped_instance(instances, g, start_px, toward=t)
    if k is not None:
        return instances[k]
    h, w = rgb.shape[:2]
    # The start: the heading whose first stretch differs most from the surface on both sides.
    turn = np.radians(np.arange(-fan_deg, fan_deg + 1e-9, 4.0))
    heads = np.stack([t[0] * np.cos(turn) - t[1] * np.sin(turn), t[0] * np.sin(turn) + t[1] * np.cos(turn)], 1)
    s = np.arange(3.0, 21.0, 2.0)
    q = g + s[None, :, None] * heads[:, None, :]  # A×S×2
    nrm = np.repeat(np.stack([-heads[:, 1], heads[:, 0]], 1), len(s), axis=0)
    off = float(_side_offset(np.array([4.5]))[0])
    contrast = side_contrast(rgb, q.reshape(-1, 2), nrm, np.full(len(nrm), off), p.min_contrast)[0]
    score = np.median(contrast.reshape(len(heads), len(s)), axis=1)
    a = int(np.argmax(score))
    if score[a] <= p.walk_contrast_factor * p.min_contrast:
        return None
    d = heads[a]
    r = _radius_on_photo(rgb, q[a], d, p.min_contrast)
    wire = g + np.arange(0.0, 17.0)[:, None] * d
    # The walk stops where it reaches an instance (its band on the photo), not at the segmenter's rejects. An
    # instance that does not run on along the wire there (clutter or texture across it) is walked across.
    stops = list(instances)
    walk = replace(p, min_length_px=0.0)
    own = side_contrast(rgb, wire, np.broadcast_to([-d[1], d[0]], wire.shape), np.zeros(len(wire)),
                        p.min_contrast)[2]
    colour = np.median(own, axis=0)  # the wire's colour by the fingers (Lab, L weighted, as the walk reads it)

    def same_colour(points: np.ndarray) -> bool:  # an instance's first px from where the walk met it
        first = points[:max(2, min(len(points), int(3.0 * r)))]
        lab = side_contrast(rgb, first, np.zeros_like(first), np.zeros(len(first)), p.min_contrast)[2]
        return bool(np.linalg.norm(np.median(lab, axis=0) - colour) <= p.walk_max_colour)

    for _ in range(8):
        on_instances = support_mask(stops, (h, w), margin_px=0.0) > 0
        walk = replace(walk, walk_max_px=max_length_px - arc_length(wire)[-1])
        known = (np.stack([wire[0], wire[-1]]), np.stack([-d, d]), np.array([r]))
        lines, known, _ = _walk_ends([wire], rgb, on_instances, walk, np.inf, known, fixed=np.array([[True, False]]))
        wire, end, d = lines[0], known[0][1], known[1][1]
        met = _met(stops, end, d, p.walk_step_px, same_colour)
        if met is None:
            break
        inst, ahead = met
        if ahead is not None:  # it runs on along the wire: the rest of the wire
            wire = np.concatenate([wire, ahead[1:]])
            r = inst.radius_px
            break
        stops = [c for c in stops if c is not inst]
    lines, _ = locate_ends([wire], [r], rgb, p, fixed=np.array([[True, False]]))
    out, tck, length = fit_spline(lines[0], p.spacing_px, p.knot_spacing_px)
    if tck is None or length < min_length_px:
        return None
    return centre_on_image(CableInstance(points=out, radius_px=r, tck=tck, length_px=length), rgb, params=p)


def _met(instances: list[CableInstance], end: np.ndarray, heading: np.ndarray, step_px: float,
         colour_ok, max_turn_deg: float = 30.0) -> tuple[CableInstance, np.ndarray | None] | None:
    """The instance a walk that ended at `end` (heading along unit `heading`) reached — the nearest whose band
    (radius + one step) holds the end — with its points from there on along the heading, or None for those
    that do not run on along the heading there (within `max_turn_deg`) in the wire's colour (`colour_ok` of
    those points): something lying across the wire, or a texture's stripe beside it; None when the walk
    reached none."""
    best = None
    for inst in instances:
        dist = np.linalg.norm(inst.points - end, axis=1)
        j = int(np.argmin(dist))
        if dist[j] <= inst.radius_px + step_px + 1.0 and (best is None or dist[j] < best[0]):
            best = (dist[j], inst, j)
    if best is None:
        return None
    _, inst, j = best
    window = 3.0 * max(inst.radius_px, 2.0)
    for ahead in (inst.points[j:], inst.points[:j + 1][::-1]):
        if len(ahead) >= 2 and _leaving(ahead, window) @ heading >= np.cos(np.radians(max_turn_deg)):
            return (inst, ahead) if colour_ok(ahead) else (inst, None)
    return inst, None


def _radius_on_photo(rgb: np.ndarray, points: np.ndarray, direction: np.ndarray, min_contrast: float,
                     max_px: float = 12.0) -> float:
    """A wire's radius (px) across a straight stretch (points along unit `direction`): on each side of each
    point, where the colour (Lab, `side_contrast`'s) leaves the centre's by half its distance to the colour
    `max_px` out; the median over points and sides. Where the wire does not stand out there, 2 px."""
    nrm = np.array([-direction[1], direction[0]])
    offs = np.arange(0.0, max_px + 0.5, 0.5)
    n, k = len(points), len(offs)
    shift = np.concatenate([offs, -offs])  # right then left of the centre
    pts = np.repeat(points, 2 * k, axis=0)
    lab = side_contrast(rgb, pts, np.broadcast_to(nrm, pts.shape), np.zeros(len(pts)), min_contrast,
                        shift=np.tile(shift, n))[2].reshape(n, 2, k, 3)
    dist = np.linalg.norm(lab - lab[:, :1, :1], axis=-1)  # from each point's centre colour
    far = dist[..., -1:]
    out = dist > 0.5 * far
    edge = np.where(out.any(axis=-1), offs[np.argmax(out, axis=-1)], np.nan)  # first offset past half-way
    edge[far[..., 0] <= min_contrast] = np.nan
    if not np.isfinite(edge).any():
        return 2.0
    return float(max(np.nanmedian(edge) - 0.25, 1.0))
