"""Multi-view 3D cable shape by ray triangulation (seed 001 §IV-B, eqs. 2–4; DLO3DS).

Frames: world = the robot base frame (metres); cameras use OpenCV axes (x right, y down, z forward);
T_base_cam (4×4) maps camera coordinates to base coordinates, K is the 3×3 intrinsic matrix (px).

- `pixel_rays`: pixels → unit rays in the base frame (origin = camera centre).
- `intersect_rays` / `intersect_ray_bundles`: eq. (3), x̃ = (Σ V_i)⁻¹ Σ V_i t_ci with V_i = I − v_i v_iᵀ (eq. 2),
  the point nearest (least squares) to n ≥ 2 rays; reusable by any later multi-view work.
- `fit_bspline_3d`: eq. (4), the control points q = B⁺ x̃ of a clamped cubic B-spline over the samples.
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

from perception.types import CableInstance, Shape3D, Triangulation


@dataclass
class View:
    """One image's 2D cable spline and its camera: K 3×3 px, T_base_cam 4×4 (m), dist OpenCV coefficients or None."""

    instance: CableInstance
    K: np.ndarray
    T_base_cam: np.ndarray
    dist: np.ndarray | None = None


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


def triangulate_cable(views: list[View], n_samples: int = 60, n_ctrl: int = 14, refine_iterations: int = 4,
                      max_residual_m: float = 0.005) -> Shape3D:
    """3D B-spline of one cable seen in ≥ 2 views (eqs. 2–4), base frame, metres.

    n_samples: arc-length fractions u_j per view; n_ctrl: control points of the 3D spline; refine_iterations:
    re-projection/snap rounds after the first triangulation. A result whose median ray residual exceeds
    max_residual_m fails (the views likely show different cables).
    """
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
    params = [u]
    for v in views[1:]:
        best = None
        for flip in (False, True):
            uu = 1.0 - u if flip else u
            o0, d0 = pixel_rays(views[0].instance.sample(u), views[0].K, views[0].T_base_cam, views[0].dist)
            o1, d1 = pixel_rays(v.instance.sample(uu), v.K, v.T_base_cam, v.dist)
            tri = intersect_ray_bundles(np.stack([np.broadcast_to(o0, d0.shape), np.broadcast_to(o1, d1.shape)]),
                                        np.stack([d0, d1]))
            score = float(np.nanmedian(tri.residual_m)) if tri.ok else np.inf
            if best is None or score < best[0]:
                best = (score, uu)
        params.append(best[1])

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
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gp, axis=0), axis=1))])
    u3 = s / max(s[-1], 1e-12)
    knots, q = fit_bspline_3d(gp, u3, n_ctrl)
    return Shape3D(ok=True, control_points=q, knots=knots, degree=3, samples=gp, u=u3,
                   residual_m=tri.residual_m[good])
