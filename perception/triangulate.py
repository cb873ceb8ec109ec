"""Multi-view 3D cable shape by ray triangulation (seed 001 §IV-B, eqs. 2–4; DLO3DS).

Frames: world = the robot base frame (metres); cameras use OpenCV axes (x right, y down, z forward);
T_base_cam (4×4) maps camera coordinates to base coordinates, K is the 3×3 intrinsic matrix (px).

- `pixel_rays`: pixels → unit rays in the base frame (origin = camera centre).
- `intersect_rays` / `intersect_ray_bundles`: eq. (3), x̃ = (Σ V_i)⁻¹ Σ V_i t_ci with V_i = I − v_i v_iᵀ (eq. 2),
  the point nearest (least squares) to n ≥ 2 rays; reusable by any later multi-view work.
- `fit_bspline_3d`: eq. (4), the control points q = B⁺ x̃ of a clamped cubic B-spline over the samples.
- `cable_diameter_m`: the cable's diameter from its radius in px in each view and its depth there (ours).
- `match_views`: of each view's instances, the ones that fit one 3D curve (ours: which instance is the cable
  in each view, where the longest is not).
- `triangulate_cable`: per view a 2D spline (a `CableInstance`), sampled at the same arc-length fractions u_j;
  the views' orientations are aligned (a spline may run either way in an image); the samples triangulated;
  the correspondences then refined by epipolar matching (for each sample of view 0, the point of each other
  view's curve whose ray passes closest to it, searched near the arc-length guess — image arc-length fractions
  differ between views by foreshortening) and by re-projecting the 3D estimate into each view and snapping to
  that view's curve; a 3D B-spline fitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.curves import arc_length, point_to_polyline
from perception.types import CableInstance, Shape3D, Triangulation


@dataclass
class View:
    """One image's 2D cable spline and its camera: K 3×3 px, T_base_cam 4×4 (m), dist OpenCV coefficients or None."""

    instance: CableInstance
    K: np.ndarray
    T_base_cam: np.ndarray
    dist: np.ndarray | None = None


def cable_diameter_m(views: list[View], points: np.ndarray) -> float | None:
    """The cable's diameter (m) from its radius in each view (`CableInstance.radius_px`) and its depth there:
    per view 2 · radius · depth / focal length, the depth the median along the optical axis of the 3D points
    (N×3, base frame; e.g. the triangulated shape) that project onto the view's curve (within 3 px of it: the
    stretch that view saw); the median over the views. None when no view has a radius and such points."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, float).reshape(-1, 3)
    per_view = []
    for v in views:
        r = float(v.instance.radius_px) if v.instance is not None else float("nan")
        T = np.asarray(v.T_base_cam, float)
        K = np.asarray(v.K, float)
        depth = (pts - T[:3, 3]) @ T[:3, 2]
        front = np.isfinite(depth) & (depth > 0)
        if not (np.isfinite(r) and r > 0 and front.any() and len(v.instance.points) >= 2):
            continue
        d, _ = cKDTree(v.instance.sample(400)).query(project_points(pts[front], K, T))
        on = d <= 3.0
        if on.any():
            per_view.append(2.0 * r * float(np.median(depth[front][on])) / (0.5 * (K[0, 0] + K[1, 1])))
    return float(np.median(per_view)) if per_view else None


def pixel_rays(pixels: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray,
               dist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rays through pixels (M×2, x col, y row): (origin 3 m in base frame, M×3 unit directions in base frame)."""
    px = np.asarray(pixels, float).reshape(-1, 2)
    K = np.asarray(K, float)
    if dist is not None and np.any(np.asarray(dist) != 0):
        norm = cv2.undistortPoints(px.reshape(-1, 1, 2), K, np.asarray(dist, float)).reshape(-1, 2)
    else:
        norm = (px - K[:2, 2]) / np.array([K[0, 0], K[1, 1]])
        norm[:, 0] -= K[0, 1] / K[0, 0] * norm[:, 1]  # skew, normally 0
    d_cam = np.concatenate([norm, np.ones((len(norm), 1))], axis=1)
    T = np.asarray(T_base_cam, float)
    d = d_cam @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return T[:3, 3].copy(), d


def project_points(points: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """Base-frame points (M×3 m) → pixels (M×2) of a pinhole camera without distortion."""
    T_cam_base = np.linalg.inv(np.asarray(T_base_cam, float))
    pc = np.asarray(points, float) @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    uvw = pc @ np.asarray(K, float).T
    return uvw[:, :2] / uvw[:, 2:3]


def intersect_ray_bundles(origins: np.ndarray, directions: np.ndarray, min_angle_deg: float = 0.5) -> Triangulation:
    """Eq. (3) for M points at once: origins N×3 (or N×M×3), directions N×M×3 (unit) → M points, base frame.

    A point whose rays are (near-)parallel (largest pairwise angle < min_angle_deg) is NaN with ok still True
    for the others; ok=False only if no point could be triangulated or the input is malformed.
    """
    d = np.asarray(directions, float)
    o = np.asarray(origins, float)
    if d.ndim == 2:
        d = d[:, None, :]
    if d.ndim != 3 or d.shape[2] != 3 or d.shape[0] < 2:
        return Triangulation(ok=False, reason=f"need ≥ 2 rays per point as N×M×3 directions, got {d.shape}")
    if not (np.isfinite(d).all() and np.isfinite(o).all()):
        return Triangulation(ok=False, reason="rays contain NaN or infinite values")
    n, m, _ = d.shape
    if o.ndim == 2:
        o = np.broadcast_to(o[:, None, :], (n, m, 3))
    d = d / np.maximum(np.linalg.norm(d, axis=2, keepdims=True), 1e-12)
    V = np.eye(3)[None, None] - d[..., :, None] * d[..., None, :]  # eq. (2), N×M×3×3
    A = V.sum(axis=0)
    b = np.einsum("nmij,nmj->mi", V, o)
    # Degeneracy: all rays of a point parallel → A is rank 2.
    cosines = np.abs(np.einsum("imk,jmk->mij", d, d))
    spread = np.degrees(np.arccos(np.clip(cosines.min(axis=(1, 2)), -1, 1)))
    good = spread >= min_angle_deg
    pts = np.full((m, 3), np.nan)
    if good.any():
        pts[good] = np.linalg.solve(A[good], b[good][..., None])[..., 0]
    # Residual: RMS distance of the point to its rays.
    diff = pts[None] - o
    perp = diff - np.einsum("nmk,nmk->nm", diff, d)[..., None] * d
    res = np.sqrt((perp**2).sum(axis=2).mean(axis=0))
    if not good.any():
        return Triangulation(ok=False, points=pts, residual_m=res,
                             reason=f"rays are parallel (spread < {min_angle_deg}°): move the camera between views")
    return Triangulation(ok=True, points=pts, residual_m=res)


def intersect_rays(origins: np.ndarray, directions: np.ndarray) -> Triangulation:
    """Eq. (3) for one point: origins N×3, directions N×3 → points 1×3 (base frame), residual_m 1."""
    return intersect_ray_bundles(np.asarray(origins, float), np.asarray(directions, float)[:, None, :])


def clamped_knots(n_ctrl: int, degree: int = 3) -> np.ndarray:
    """Clamped uniform knot vector on [0, 1] for n_ctrl control points."""
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


def fit_bspline_3d(points: np.ndarray, u: np.ndarray, n_ctrl: int = 12, degree: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (4): control points q = B⁺ x̃ (n_ctrl×3) of a clamped B-spline through samples x̃ (M×3) at u (M).

    Returns (knots, control_points). NaN samples are left out of the fit.
    """
    from scipy.interpolate import BSpline

    pts = np.asarray(points, float)
    u = np.asarray(u, float)
    ok = np.isfinite(pts).all(axis=1)
    n_ctrl = int(max(degree + 1, min(n_ctrl, ok.sum())))
    knots = clamped_knots(n_ctrl, degree)
    B = BSpline.design_matrix(np.clip(u[ok], 0, 1), knots, degree).toarray()
    q = np.linalg.pinv(B) @ pts[ok]
    return knots, q


def _closest_param(curve: np.ndarray, u_curve: np.ndarray, px: np.ndarray) -> np.ndarray:
    """For each pixel, the parameter of the nearest point of a densely sampled curve (projection on segments)."""
    a, b = curve[:-1], curve[1:]
    ab = b - a
    L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    t = np.clip(((px[:, None, :] - a[None]) * ab[None]).sum(axis=2) / L2[None], 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    d2 = ((px[:, None, :] - proj) ** 2).sum(axis=2)
    k = d2.argmin(axis=1)
    tk = t[np.arange(len(px)), k]
    return u_curve[k] + tk * (u_curve[k + 1] - u_curve[k])


def _epipolar_params(o0: np.ndarray, d0: np.ndarray, ok: np.ndarray, dk: np.ndarray, dense_u: np.ndarray,
                     u_guess: np.ndarray, window: float = 0.2, prior_m: float = 0.002) -> np.ndarray:
    """For each reference ray (o0, d0_j), the parameter on view k's dense curve whose ray passes closest to it.

    dk: rays (unit, base frame) of view k's dense curve from its centre ok. Only parameters within `window` of
    the arc-length guess are considered, with a small prior (prior_m metres per unit of u) toward the guess,
    which settles the ambiguity where the cable runs along the epipolar lines. Sub-sample by a parabola fit.
    """
    cr = np.cross(d0[:, None, :], dk[None, :, :])  # J×I×3
    n = np.linalg.norm(cr, axis=2)
    base = ok - o0
    dist = np.abs(cr @ base) / np.maximum(n, 1e-12)
    off = np.abs(dense_u[None, :] - u_guess[:, None])
    cost = dist + prior_m * off
    cost[off > window] = np.inf
    i = np.argmin(cost, axis=1)
    out = dense_u[i].astype(float)
    step = dense_u[1] - dense_u[0]
    inner = (i > 0) & (i < len(dense_u) - 1)
    j = np.nonzero(inner)[0]
    c0, c1, c2 = cost[j, i[j] - 1], cost[j, i[j]], cost[j, i[j] + 1]
    den = c0 - 2 * c1 + c2
    good = np.isfinite(den) & (den > 1e-15)
    shift = np.zeros(len(j))
    shift[good] = 0.5 * (c0[good] - c2[good]) / den[good]
    out[j] += np.clip(shift, -0.5, 0.5) * step
    return np.clip(out, 0.0, 1.0)


def _curve_px(view: View, u: np.ndarray) -> np.ndarray:
    """A view's 2D curve at parameters u, in undistorted pixels (the pinhole model the refinement projects with)."""
    px = view.instance.sample(u)
    if view.dist is not None and np.any(np.asarray(view.dist) != 0):
        K = np.asarray(view.K, float)
        px = cv2.undistortPoints(px.reshape(-1, 1, 2), K, np.asarray(view.dist, float), P=K).reshape(-1, 2)
    return px


def _closest_on_polyline(curve: np.ndarray, px: np.ndarray, tree=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For each pixel: (nearest point of a densely sampled polyline, unit tangent there, distance, clamped to an
    end (bool)). The nearest vertex (k-d tree; `tree` = a prebuilt cKDTree of `curve`) and its two segments."""
    from scipy.spatial import cKDTree

    curve = np.asarray(curve, float)
    px = np.asarray(px, float)
    tree = tree if tree is not None else cKDTree(curve)
    _, i = tree.query(px)
    nseg = len(curve) - 1
    best = None
    for k in (np.clip(i - 1, 0, nseg - 1), np.clip(i, 0, nseg - 1)):
        a, ab = curve[k], curve[k + 1] - curve[k]
        L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
        t_raw = ((px - a) * ab).sum(axis=1) / L2
        proj = a + np.clip(t_raw, 0.0, 1.0)[:, None] * ab
        d = np.linalg.norm(px - proj, axis=1)
        clamped = ((k == 0) & (t_raw < 0)) | ((k == nseg - 1) & (t_raw > 1))
        cand = (proj, ab / np.sqrt(L2)[:, None], d, clamped)
        if best is None:
            best = cand
        else:
            take = d < best[2]
            best = tuple(np.where(take[:, None] if x.ndim == 2 else take, y, x) for x, y in zip(best, cand))
    return best


def _project_with_jacobian(X: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinhole projection of base-frame points X (M×3): (pixels M×2, d pixel / d X M×2×3, depth M)."""
    R, C = T_base_cam[:3, :3], T_base_cam[:3, 3]
    Xc = (X - C) @ R
    z = Xc[:, 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    fx, fy, cx, cy, sk = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    u = (fx * Xc[:, 0] + sk * Xc[:, 1]) / zs + cx
    v = fy * Xc[:, 1] / zs + cy
    Jc = np.zeros((len(X), 2, 3))
    Jc[:, 0, 0] = fx / zs
    Jc[:, 0, 1] = sk / zs
    Jc[:, 0, 2] = -(fx * Xc[:, 0] + sk * Xc[:, 1]) / zs**2
    Jc[:, 1, 1] = fy / zs
    Jc[:, 1, 2] = -fy * Xc[:, 1] / zs**2
    return np.stack([u, v], axis=1), Jc @ R.T, z


def refine_reprojection(views: list[View], knots: np.ndarray, q: np.ndarray, n_samples: int = 80,
                        iterations: int = 15, huber_px: float = 1.0, smooth: float = 2.0,
                        degree: int = 3) -> np.ndarray:
    """n-view refinement of a 3D B-spline's control points against every view's 2D curve (ours, after eq. 4).

    Minimises, over the control points q, for every view and every one of `n_samples` points X(u_j) of the
    spline, the distance (px) of its projection to the view's curve measured along the curve's normal (no
    correspondence is fixed: a point may slide along the curve, so each view constrains depth only as much as
    its ray angle to the others allows, and a view whose baseline runs along the cable adds no false depth); where
    the projection falls beyond an end of the curve, the full distance to that end; the spline's two ends
    projected onto each view's two endpoints. Huber weights (`huber_px`): a view's outlier end or a stray stretch
    weighs in linearly, not quadratically. A prior settles what the views leave free: the samples' second
    differences (`smooth`, px per px of second difference at the views' mean focal length over depth), i.e.
    smoothness and evenly spread samples. Where the views' baselines run along a stretch of the cable they
    leave its depth free, and a weak prior lets the spline wander there by millimetres for a tenth of a px of
    change in a view; 2.0 (0.3 before) holds it (docs/perception.md, "3D shape"): stronger (10) bends tight
    curves flat. (A prior toward the arc-length/epipolar correspondences of the first stage, tried at weights
    0.05–1, did not help: 3-view errors grew.) Levenberg–Marquardt (a step that raises the
    cost is retried with more damping), `iterations` rounds at most.
    """
    from scipy.interpolate import BSpline

    u = np.linspace(0.0, 1.0, n_samples)
    Bm = BSpline.design_matrix(u, knots, degree).toarray()  # M×n
    n = Bm.shape[1]
    q = np.array(q, float)
    dense_u = np.linspace(0.0, 1.0, 400)
    curves = [_curve_px(v, dense_u) for v in views]
    from scipy.spatial import cKDTree

    trees = [cKDTree(c) for c in curves]
    Ks = [np.asarray(v.K, float) for v in views]
    Ts = [np.asarray(v.T_base_cam, float) for v in views]
    X = Bm @ q
    flips = []  # whether the spline's X(0) lies at the end of the view's curve
    for c, K, T in zip(curves, Ks, Ts):
        pe, _, _ = _project_with_jacobian(X[[0, -1]], K, T)
        flips.append(np.linalg.norm(pe[0] - c[-1]) + np.linalg.norm(pe[1] - c[0])
                     < np.linalg.norm(pe[0] - c[0]) + np.linalg.norm(pe[1] - c[-1]))
    depth = np.mean([np.mean(_project_with_jacobian(X, K, T)[2]) for K, T in zip(Ks, Ts)])
    f_mean = np.mean([0.5 * (K[0, 0] + K[1, 1]) for K in Ks])
    D2 = (np.eye(n_samples)[:-2] - 2 * np.eye(n_samples)[1:-1] + np.eye(n_samples)[2:]) @ Bm  # (M−2)×n
    S = np.kron(D2, np.eye(3)) * (smooth * f_mean / max(depth, 1e-6))  # on q flattened row-major (n×3)

    def system(qq: np.ndarray, want_jac: bool = True):
        """Robust cost, and the Gauss–Newton normal equations (JᵀWJ, JᵀWr) at qq."""
        Xq = Bm @ qq
        cost = 0.0
        JtJ = np.zeros((3 * n, 3 * n))
        Jtr = np.zeros(3 * n)

        def add(r, J):
            nonlocal cost, JtJ, Jtr
            a = np.abs(r)
            w = np.minimum(1.0, huber_px / np.maximum(a, 1e-12))
            cost += float(np.sum(np.where(a <= huber_px, 0.5 * a**2, huber_px * (a - 0.5 * huber_px))))
            if want_jac:
                JtJ += (J * w[:, None]).T @ J
                Jtr += (J * w[:, None]).T @ r

        for c, tree, K, T, flip in zip(curves, trees, Ks, Ts, flips):
            p, Jp, _ = _project_with_jacobian(Xq, K, T)
            near, tang, _, clamped = _closest_on_polyline(c, p, tree)
            nrm = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
            e = p - near
            JB = lambda Jx, rows=slice(None): (Jx[:, None, :] * Bm[rows][:, :, None]).reshape(len(Jx), 3 * n)
            for dvec, m in ((nrm, np.ones(len(p), bool)), (tang, clamped)):
                r = np.einsum("mk,mk->m", dvec, e) * m
                add(r, JB(np.einsum("mk,mkl->ml", dvec, Jp) * m[:, None]))
            ends = (c[-1], c[0]) if flip else (c[0], c[-1])
            for row, end in ((0, ends[0]), (n_samples - 1, ends[1])):
                r2 = p[row] - end
                nr = float(np.linalg.norm(r2))
                w = min(1.0, huber_px / max(nr, 1e-12))
                cost += 0.5 * nr**2 if nr <= huber_px else huber_px * (nr - 0.5 * huber_px)
                if want_jac:
                    J = (Jp[row][:, None, :] * Bm[row][None, :, None]).reshape(2, 3 * n)
                    JtJ += w * J.T @ J
                    Jtr += w * J.T @ r2
        rs = S @ qq.reshape(-1)
        cost += 0.5 * float(rs @ rs)
        if want_jac:
            JtJ += S.T @ S
            Jtr += S.T @ rs
        return cost, JtJ, Jtr

    cost, JtJ, Jtr = system(q)
    lam = 1e-6 * np.trace(JtJ) / len(JtJ)
    for _ in range(iterations):
        for _try in range(8):
            step = np.linalg.solve(JtJ + lam * np.eye(len(JtJ)), -Jtr).reshape(n, 3)
            new_cost, _, _ = system(q + step, want_jac=False)
            if new_cost <= cost:
                break
            lam *= 10.0
        else:
            break
        q = q + step
        lam = max(lam / 3.0, 1e-12)
        done = new_cost > cost - 1e-6 * max(cost, 1e-12) or np.abs(step).max() < 1e-7
        cost, JtJ, Jtr = system(q)
        if done:
            break
    return q


def reprojection_check(views: list[View], knots: np.ndarray, q: np.ndarray, degree: int = 3,
                       n: int = 200) -> list[tuple[float, float]]:
    """Per view: (90th-percentile distance px of the projected 3D spline to the view's curve, fraction of the
    view's curve within 3 px of the projected spline) — how well the 3D spline explains what each view saw."""
    from scipy.interpolate import BSpline

    X = BSpline(knots, q, degree)(np.linspace(0.0, 1.0, n))
    out = []
    for v in views:
        d = _distances_to_view(v, X)
        out.append((np.inf, 0.0) if d is None else (float(np.percentile(d[0], 90)), float(np.mean(d[1] <= 3.0))))
    return out


def _distances_to_view(view: View, X: np.ndarray, n_curve: int = 200) -> tuple[np.ndarray, np.ndarray] | None:
    """Between a 3D curve X (M×3) projected into a view and the view's curve (`n_curve` points): each projected
    point's distance px to the view's curve, and each of the view's curve points' to the projection; None where
    X reaches behind the camera."""
    p, _, z = _project_with_jacobian(X, np.asarray(view.K, float), np.asarray(view.T_base_cam, float))
    if (z <= 0).any():
        return None
    c = _curve_px(view, np.linspace(0.0, 1.0, n_curve))
    _, _, dist, _ = _closest_on_polyline(c, p)
    _, _, back, _ = _closest_on_polyline(p, c)
    return dist, back


def sightline_share(views: list[View], knots: np.ndarray, q: np.ndarray, max_deg: float = 10.0,
                    degree: int = 3, n: int = 200) -> tuple[float, int]:
    """The share of a 3D spline (of `n` samples evenly spaced in its parameter) whose tangent lies within
    `max_deg` of some view's line of sight to it, and the view it is most often within of.

    Views a few cm apart at 0.3 m see a point along lines of sight a few degrees apart, so a stretch of cable
    that runs toward the cameras projects to a short stub in every view and its depth is what the noise makes of
    it: on the shape bench's segmented masks, the accepted shapes with more than 5 % of their length within 10°
    of a line of sight were all 1.7–36 mm RMS off, their ends rising up along the rays, while every shape within
    1 mm had less (docs/perception.md, 3D shape). A cable lying on a surface seen from above runs across the
    lines of sight."""
    from scipy.interpolate import BSpline

    X = BSpline(knots, q, degree)(np.linspace(0.0, 1.0, n))
    tangent = np.gradient(X, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    along = []
    for v in views:
        ray = X - np.asarray(v.T_base_cam, float)[:3, 3]
        ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
        along.append(np.abs(np.einsum("mk,mk->m", tangent, ray)) > np.cos(np.radians(max_deg)))
    along = np.array(along)
    return float(along.any(axis=0).mean()), int(along.sum(axis=1).argmax())


def length_ratio(views: list[View], knots: np.ndarray, q: np.ndarray, degree: int = 3, n: int = 200) -> float:
    """How much longer a 3D spline is than the views' curves say it can be: its length over the longest of
    the lengths the views' curves imply at its depth (each view's curve length in px × the spline's median depth
    in that view / the view's focal length in px).

    A projection is never longer than its curve over the depth, so a cable lying across the lines of sight
    reads ≈ 1 (up to ≈ 1.12 on the shape bench's renders, lifted up to 2 cm at either end), and a spline that
    wanders up and down the lines of sight where the views leave its depth free reads more: the bench's one
    wild shape that passed every other check (31 mm RMS off, 3 views with ±3 cm baselines, one view's curve
    a fifth off the cable) reads 1.48."""
    from scipy.interpolate import BSpline

    X = BSpline(knots, q, degree)(np.linspace(0.0, 1.0, n))
    length = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum())
    implied = []
    for v in views:
        K = np.asarray(v.K, float)
        z = float(np.median(_project_with_jacobian(X, K, np.asarray(v.T_base_cam, float))[2]))
        implied.append(v.instance.length_px * z / (0.5 * (K[0, 0] + K[1, 1])))
    return length / max(max(implied), 1e-12)


def _pair_residual(a: View, b: View, u: np.ndarray) -> tuple[float, np.ndarray]:
    """How well two views' cables fit one 3D curve at matching arc-length fractions: (the median distance of
    the triangulated samples from their two rays, m — inf where none triangulate —, b's fractions in the
    orientation that gives it)."""
    o0, d0 = pixel_rays(a.instance.sample(u), a.K, a.T_base_cam, a.dist)
    best = (np.inf, u)
    for uu in (u, 1.0 - u):
        o1, d1 = pixel_rays(b.instance.sample(uu), b.K, b.T_base_cam, b.dist)
        tri = intersect_ray_bundles(np.stack([np.broadcast_to(o0, d0.shape), np.broadcast_to(o1, d1.shape)]),
                                    np.stack([d0, d1]))
        score = float(np.nanmedian(tri.residual_m)) if tri.ok and np.isfinite(tri.residual_m).any() else np.inf
        if score < best[0]:
            best = (score, uu)
    return best


def _pair_points(a: View, b: View, u: np.ndarray) -> np.ndarray | None:
    """The 3D points (M×3, base frame) of two views' cables triangulated at matching arc-length fractions
    (`_pair_residual`'s orientation), those behind either camera dropped; None when fewer than half remain."""
    _, ub = _pair_residual(a, b, u)
    oa, da = pixel_rays(a.instance.sample(u), a.K, a.T_base_cam, a.dist)
    ob, db = pixel_rays(b.instance.sample(ub), b.K, b.T_base_cam, b.dist)
    tri = intersect_ray_bundles(np.stack([np.broadcast_to(oa, da.shape), np.broadcast_to(ob, db.shape)]),
                                np.stack([da, db]))
    if not tri.ok:
        return None
    X = tri.points
    front = np.isfinite(X).all(axis=1)
    front[front] &= (np.einsum("mk,mk->m", X[front] - oa, da[front]) > 0) & \
        (np.einsum("mk,mk->m", X[front] - ob, db[front]) > 0)
    return X[front] if front.sum() >= len(u) // 2 else None


def match_views(options: list[list[View]], max_candidates: int = 4, max_px: float = 4.0,
                min_views: int = 3, n_samples: int = 30, photos: list[np.ndarray | None] | None = None,
                min_support: float = 0.8, cameras: list[tuple[np.ndarray, np.ndarray]] | None = None) -> list[View]:
    """One cable across views: of each view's candidates (`options[k]`: the instances seen by view k, each a
    `View` with that view's camera), the ones that show one 3D curve, for `triangulate_cable`.

    A view's longest instance need not be the cable another view's is (clutter, a fragment, another cable).
    Two views alone fit some 3D curve whatever they show — with near-parallel rays even a short piece of
    clutter meets the cable's rays within a millimetre —, so it takes a third: each candidate pair of two
    views (their `max_candidates` longest) is triangulated at matching arc-length fractions, and the curve
    projected into every other view; there, the candidate whose polyline it lies on (median distance within
    `max_px`) joins the set. The set with the most views wins, then the one with the most views holding an
    instance (see `photos`), then the longest in px. Pairs are tried from the first views on until a set holds
    an instance of every view that can be asked. Returns the chosen views in view order.
    A set of fewer than `min_views` views (where that many have candidates) is not evidence of anything — a
    pair that no third view confirms may be two pieces of clutter —, and each view's longest instance is
    returned instead, for `triangulate_cable`'s checks to judge as before (empty when no view has a
    candidate).

    photos (per view, its RGB photo, or None): a view whose instances do not show the pair's curve — the
    segmenter missed the cable there, or found only clutter — confirms it on the photo itself where the curve,
    projected there, runs along a cable: at least `min_support` of it differs in colour from the surface on both
    sides (`contrast_support`, the instance stage's own test). The view then joins the set with the projected
    curve re-centred on its photo (`centre_on_image`) as its cable; a set counts such views after those that
    hold an instance. cameras (per view, (K, T_base_cam)): for views with no candidate at all, whose camera
    `options` cannot carry; without it those views are not tried."""
    for name, given in (("photos", photos), ("cameras", cameras)):
        if given is not None and len(given) != len(options):
            raise ValueError(f"match_views: {len(given)} {name} for {len(options)} views (one per view, None where "
                             "there is none)")
    u = np.linspace(0.0, 1.0, n_samples)
    opts = [sorted(o, key=lambda v: -v.instance.length_px)[:max_candidates] for o in options]
    seen = [k for k, o in enumerate(opts) if o]
    longest = [opts[k][0] for k in seen]
    if len(seen) < 2:
        return longest
    photos = list(photos) if photos is not None else [None] * len(opts)
    cams = [(o[0].K, o[0].T_base_cam, o[0].dist) if o else
            ((cameras[k][0], cameras[k][1], None) if cameras is not None and cameras[k] is not None else None)
            for k, o in enumerate(opts)]
    checkable = [k for k in range(len(opts)) if k in seen or (photos[k] is not None and cams[k] is not None)]
    best = None
    for i, r in enumerate(seen):
        for s in seen[i + 1:]:
            for a in opts[r]:
                for b in opts[s]:
                    X = _pair_points(a, b, u)
                    if X is None:
                        continue
                    chosen = {r: a, s: b}
                    on_photo = 0
                    radius = 0.5 * (a.instance.radius_px + b.instance.radius_px)
                    for k in checkable:
                        if k not in chosen:
                            view, from_photo = _showing(X, opts[k], cams[k], photos[k], radius, max_px, min_support)
                            if view is not None:
                                chosen[k] = view
                                on_photo += from_photo
                    key = (len(chosen), len(chosen) - on_photo, sum(v.instance.length_px for v in chosen.values()))
                    if best is None or key > best[0]:
                        best = (key, chosen)
            if best is not None and best[0][1] == len(checkable):
                return [best[1][k] for k in sorted(best[1])]
    if best is None or best[0][0] < min(min_views, len(checkable)):
        return longest
    return [best[1][k] for k in sorted(best[1])]


def _showing(X: np.ndarray, candidates: list[View], camera: tuple, photo: np.ndarray | None, radius_px: float,
             max_px: float, min_support: float) -> tuple[View | None, bool]:
    """One view's cable for a 3D curve X (M×3) projected into it: the candidate it lies on (median distance within
    `max_px`), else — given the view's photo — the curve re-centred on the photo where the photo shows a cable
    along it (`_confirmed_on_photo`), else None; and whether it came from the photo."""
    K, T, dist = camera
    px = project_points(X, K, T)
    if candidates:
        d = [float(np.median(point_to_polyline(px, c.instance.points)[0])) for c in candidates]
        j = int(np.argmin(d))
        if d[j] <= max_px:
            return candidates[j], False
    found = _confirmed_on_photo(px, photo, radius_px, min_support) if photo is not None else None
    return (View(found, K, T, dist), True) if found is not None else (None, False)


def _confirmed_on_photo(px: np.ndarray, rgb: np.ndarray, radius_px: float, min_support: float,
                        min_contrast: float = 12.0) -> CableInstance | None:
    """A curve projected into a photo (ordered px), as the cable there — re-centred on the photo — when at least
    `min_support` of it runs along a cable on the photo (`contrast_support`); None when it does not, or leaves
    the photo."""
    from perception.dlo import centre_on_image
    from perception._photo_sampling import contrast_support

    h, w = rgb.shape[:2]
    if len(px) < 2 or not np.isfinite(px).all() or (px < 0).any() or (px >= [w, h]).any():
        return None
    length = float(arc_length(px)[-1])
    inst = CableInstance(points=px, radius_px=max(float(radius_px), 1.0), length_px=length)
    dense = CableInstance(points=inst.sample(max(int(length / 2.0), 2)), radius_px=inst.radius_px, length_px=length)
    support, _ = contrast_support([dense], rgb, min_contrast)
    if support[0] < min_support:
        return None
    return centre_on_image(dense, rgb)


def triangulate_cable(views: list[View], n_samples: int = 60, n_ctrl: int = 14, refine_iterations: int = 4,
                      max_residual_m: float = 0.005, refine: bool = True, max_fit_m: float = 0.002,
                      max_reprojection_px: float = 4.0, min_coverage: float = 0.8,
                      sightline_deg: float = 10.0, max_sightline_share: float = 0.05,
                      max_length_ratio: float = 1.3, partial_share: float | None = 0.85) -> Shape3D:
    """3D B-spline of one cable seen in ≥ 2 views (eqs. 2–4), base frame, metres.

    n_samples: arc-length fractions u_j per view; n_ctrl: control points of the 3D spline; refine_iterations:
    re-projection/snap rounds after the first triangulation. A result whose median ray residual exceeds
    max_residual_m fails (the views likely show different cables).
    refine: after eq. (4), refine the control points against every view's curve (`refine_reprojection`; False =
    the paper's triangulate-then-fit alone). Checks, each a failure with its reason: the eq. (4) spline must stay
    within max_fit_m (RMS) of its triangulated samples (gaps between accepted samples leave control points free);
    the final spline, projected into each view, must lie within max_reprojection_px (90th percentile) of that
    view's curve and cover at least min_coverage of it; no more than max_sightline_share of it may run within
    sightline_deg of a view's line of sight (`sightline_share`); it may be at most max_length_ratio times as long
    as the longest view's curve implies at its depth (`length_ratio`).

    partial_share: eqs. 2–4 assume every view shows the whole cable. Where the views together fail and some
    of them (of three or more) show less than this share of the longest view's curve in px — a segmenter that
    lost a stretch there, so that view's curve is a piece — the cable is triangulated from the views that show
    it whole (at least two), and each partial view must confirm the result: its curve lies on the shape's
    projection (90th percentile within max_reprojection_px, at least min_coverage of it within 3 px). If they
    do not, the failure of all the views stands. None: all views or none.
    """
    checks = dict(n_samples=n_samples, n_ctrl=n_ctrl, refine_iterations=refine_iterations,
                  max_residual_m=max_residual_m, refine=refine, max_fit_m=max_fit_m,
                  max_reprojection_px=max_reprojection_px, min_coverage=min_coverage, sightline_deg=sightline_deg,
                  max_sightline_share=max_sightline_share, max_length_ratio=max_length_ratio)
    shape = _triangulate_views(views, **checks)
    if shape.ok or partial_share is None or len(views) < 3 or any(
            v.instance is None or len(v.instance.points) < 2 for v in views):
        return shape
    lengths = np.array([v.instance.length_px for v in views], float)
    whole = lengths >= partial_share * lengths.max()
    if whole.all() or whole.sum() < 2:
        return shape
    sub = _triangulate_views([v for v, w in zip(views, whole) if w], **checks)
    if not sub.ok:
        return shape
    for k in np.flatnonzero(~whole):
        p90, share = _lies_on(views[k], sub.knots, sub.control_points)
        if p90 > max_reprojection_px or share < min_coverage:
            return shape
    return sub


def _lies_on(view: View, knots: np.ndarray, q: np.ndarray, degree: int = 3, n: int = 200) -> tuple[float, float]:
    """(90th-percentile distance px of the view's curve to the projected 3D spline, the share of the curve within
    3 px of it): how well a view that saw only part of the cable lies on the shape (`reprojection_check` asks
    the reverse too, which such a view cannot give)."""
    from scipy.interpolate import BSpline

    d = _distances_to_view(view, BSpline(knots, q, degree)(np.linspace(0.0, 1.0, n)), n)
    return (np.inf, 0.0) if d is None else (float(np.percentile(d[1], 90)), float(np.mean(d[1] <= 3.0)))


def _triangulate_views(views: list[View], n_samples: int, n_ctrl: int, refine_iterations: int,
                       max_residual_m: float, refine: bool, max_fit_m: float, max_reprojection_px: float,
                       min_coverage: float, sightline_deg: float, max_sightline_share: float,
                       max_length_ratio: float) -> Shape3D:
    """`triangulate_cable` of all the views, each taken to show the whole cable."""
    if len(views) < 2:
        return Shape3D(ok=False, reason=f"need ≥ 2 views of the cable, got {len(views)}")
    for i, v in enumerate(views):
        if v.instance is None or len(v.instance.points) < 2:
            return Shape3D(ok=False, reason=f"view {i}: no cable instance")
        if not (np.isfinite(np.asarray(v.K, float)).all() and np.isfinite(np.asarray(v.T_base_cam, float)).all()):
            return Shape3D(ok=False, reason=f"view {i}: K or T_base_cam contains NaN")
    u = np.linspace(0.0, 1.0, n_samples)
    dense_u = np.linspace(0.0, 1.0, 400)
    curves = [v.instance.sample(dense_u) for v in views]

    def rays_at(params: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        origins, dirs = [], []
        for v, curve_u in zip(views, params):
            px = v.instance.sample(curve_u)
            o, d = pixel_rays(px, v.K, v.T_base_cam, v.dist)
            origins.append(np.broadcast_to(o, d.shape))
            dirs.append(d)
        return np.stack(origins), np.stack(dirs)

    # Align every view's direction of travel with view 0's: pick the orientation with the smaller residual.
    params = [u] + [_pair_residual(views[0], v, u)[1] for v in views[1:]]

    # Correspondences along the curves: epipolar matching of every view against view 0, near the arc-length guess.
    o0, d0 = pixel_rays(views[0].instance.sample(u), views[0].K, views[0].T_base_cam, views[0].dist)
    for k, v in enumerate(views[1:], start=1):
        flipped = params[k][0] > params[k][-1]
        ok_, dk = pixel_rays(curves[k], v.K, v.T_base_cam, v.dist)
        params[k] = _epipolar_params(o0, d0, ok_, dk, dense_u, params[k])
        if flipped != (params[k][0] > params[k][-1]) and not np.allclose(params[k], params[k][0]):
            params[k] = 1.0 - u if flipped else u.copy()  # matching broke the order: keep the arc-length guess
    o, d = rays_at(params)
    tri = intersect_ray_bundles(o, d)
    if not tri.ok:
        return Shape3D(ok=False, reason=tri.reason)
    pts = tri.points
    for _ in range(refine_iterations):
        good = np.isfinite(pts).all(axis=1)
        if good.sum() < 4:
            break
        knots, q = fit_bspline_3d(pts[good], u[good], n_ctrl)
        from scipy.interpolate import BSpline

        est = BSpline(knots, q, 3)(u)
        new_params = [params[0]]
        for k, v in enumerate(views[1:], start=1):
            px = project_points(est, v.K, v.T_base_cam)
            new_params.append(_closest_param(curves[k], dense_u, px))
        params = new_params
        o, d = rays_at(params)
        tri = intersect_ray_bundles(o, d)
        if not tri.ok:
            break
        pts = tri.points
    # Samples whose rays miss each other by more than the tolerance, or that lie behind a camera, are outliers
    # (a wrong correspondence, another cable in one view): leave them out of the fit.
    depth_ok = np.ones(len(pts), bool)
    for v, par in zip(views, params):
        o_v, d_v = pixel_rays(v.instance.sample(par), v.K, v.T_base_cam, v.dist)
        depth_ok &= np.einsum("mk,mk->m", pts - o_v, d_v) > 0
    pts = np.where((depth_ok & (tri.residual_m <= max_residual_m))[:, None], pts, np.nan)
    good = np.isfinite(pts).all(axis=1)
    if good.sum() < max(4, n_samples // 2):
        return Shape3D(ok=False, samples=pts, u=u, residual_m=tri.residual_m,
                       reason=f"only {int(good.sum())} of {n_samples} cable samples triangulate consistently "
                              "(different cables in the views?)")
    med = float(np.nanmedian(tri.residual_m))
    if med > max_residual_m:
        return Shape3D(ok=False, samples=pts, u=u, residual_m=tri.residual_m,
                       reason=f"views disagree: median ray residual {med * 1000:.1f} mm > "
                              f"{max_residual_m * 1000:.1f} mm (different cables in the views?)")
    # Parameterise the samples by their own 3D arc length before the final fit.
    gp = pts[good]
    s = arc_length(gp)
    u3 = s / max(s[-1], 1e-12)
    knots, q = fit_bspline_3d(gp, u3, n_ctrl)
    from scipy.interpolate import BSpline

    fit_err = np.linalg.norm(BSpline(knots, q, 3)(u3) - gp, axis=1)
    fit_rms = float(np.sqrt((fit_err**2).mean()))
    if fit_rms > max_fit_m:
        return Shape3D(ok=False, samples=gp, u=u3, residual_m=tri.residual_m[good],
                       reason=f"the 3D spline departs from its triangulated samples by {fit_rms * 1000:.1f} mm RMS "
                              f"(max {fit_err.max() * 1000:.1f} mm; > {max_fit_m * 1000:.1f} mm: gaps or a fold "
                              "in the samples)")
    if refine:
        q = refine_reprojection(views, knots, q)
    for k, (p90, cover) in enumerate(reprojection_check(views, knots, q)):
        if p90 > max_reprojection_px or cover < min_coverage:
            return Shape3D(ok=False, control_points=q, knots=knots, samples=gp, u=u3, residual_m=tri.residual_m[good],
                           reason=f"view {k}: the 3D spline reprojects up to {p90:.1f} px from the cable seen there "
                                  f"(90th pct, limit {max_reprojection_px:.1f} px) and covers {cover:.0%} of it "
                                  f"(need {min_coverage:.0%}): the views disagree")
    share, k = sightline_share(views, knots, q, sightline_deg)
    if share > max_sightline_share:
        return Shape3D(ok=False, control_points=q, knots=knots, samples=gp, u=u3, residual_m=tri.residual_m[good],
                       reason=f"{share:.0%} of the 3D spline runs within {sightline_deg:.0f}° of view {k}'s line of "
                              f"sight (limit {max_sightline_share:.0%}), where the views cannot tell its depth: "
                              "view the cable from farther apart or from its side")
    ratio = length_ratio(views, knots, q)
    if ratio > max_length_ratio:
        return Shape3D(ok=False, control_points=q, knots=knots, samples=gp, u=u3, residual_m=tri.residual_m[good],
                       reason=f"the 3D spline is {ratio:.2f}× as long as the views' curves imply at its depth (limit "
                              f"{max_length_ratio:.2f}×): it runs up and down the lines of sight where the views "
                              "cannot tell its depth; view the cable from farther apart or from its side")
    return Shape3D(ok=True, control_points=q, knots=knots, degree=3, samples=gp, u=u3,
                   residual_m=tri.residual_m[good])
