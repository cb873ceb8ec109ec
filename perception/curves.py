"""Polylines and least-squares B-splines: the curve geometry under the cable instances (`perception.dlo`), the
metrics and the tip.

Points are N×2 arrays of (x, y) px. A spline is fitted by `fit_spline` (one curve) or `fit_splines` (many in
one banded solve, the same result): cubic, clamped, with uniform knots in arc-length fraction about every
`knot_px` px, so a fixed amount of smoothing whatever the curve.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.interpolate import make_lsq_spline
from scipy.linalg import solveh_banded

from perception._kernels import end_directions_flat


def step_lengths(points: np.ndarray) -> np.ndarray:
    """The lengths of a polyline's steps (N×D → N−1): the values of the norms of np.diff(points, axis=0), at a
    third of np.linalg.norm's cost (this runs for every path of every image)."""
    d = points[1:] - points[:-1]
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def arc_length(points: np.ndarray) -> np.ndarray:
    """Arc length from the first point at each point of a polyline (N×D → N, starting at 0)."""
    s = np.zeros(len(points))
    np.cumsum(step_lengths(np.asarray(points, float)), out=s[1:])
    return s


def polyline_lengths(lines: list[np.ndarray]) -> np.ndarray:
    """The arc length of each polyline (L), all in one pass over their points."""
    sizes = np.array([len(pl) for pl in lines])
    first = np.cumsum(sizes) - sizes
    arc = arc_length(np.concatenate(lines))
    return arc[first + sizes - 1] - arc[first]


def resample_polyline(points: np.ndarray, spacing: float = 1.0) -> np.ndarray:
    """Polyline (N×D: px, or a 3D curve in m) resampled every `spacing` of arc length (first and last points
    kept)."""
    points = np.asarray(points, float)
    s = arc_length(points)
    if s[-1] <= 0:
        return points[:1]
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, k]) for k in range(points.shape[1])], axis=1)


def resample_polylines(lines: list[np.ndarray], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Several polylines resampled as `resample_polyline` does, in one pass: (all points, concatenated; the
    number of points of each line). A line of zero length gives its first point."""
    n = np.array([len(pl) for pl in lines])
    pts = np.concatenate(lines).astype(float)
    step = step_lengths(pts)
    ends = np.cumsum(n) - 1
    step[ends[:-1]] = 1.0  # a unit gap between one line's last point and the next one's first (never sampled)
    s = np.concatenate([[0.0], np.cumsum(step)])
    s0, s1 = s[ends - n + 1], s[ends]
    length = s1 - s0
    m = np.where(length > 0, np.maximum(2, np.ceil(length / spacing).astype(int) + 1), 1)
    frac = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)  # 0 … m_i − 1 within each line
    t = np.repeat(s0, m) + np.repeat(length / np.maximum(m - 1, 1), m) * frac
    out = np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], axis=1)
    return out, m


def point_to_polyline(points: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance of each point (N×2) to the polyline (M×2, M ≥ 1), and whether its nearest point is one of the
    line's two ends approached from beyond, i.e. the point projects past an end; never for a one-point line)."""
    pts = np.asarray(points, float)
    line = np.asarray(line, float)
    if len(line) == 1:
        return np.linalg.norm(pts - line[0], axis=1), np.zeros(len(pts), bool)
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    t_raw = ((pts[:, None, :] - a[None]) * ab[None]).sum(axis=2) / L2[None]
    t = np.clip(t_raw, 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    d = np.linalg.norm(pts[:, None, :] - proj, axis=2)
    k = d.argmin(axis=1)
    rows = np.arange(len(pts))
    beyond = ((k == 0) & (t_raw[rows, k] < 0)) | ((k == len(ab) - 1) & (t_raw[rows, k] > 1))
    return d[rows, k], beyond


def _spline_setup(points: np.ndarray, spacing: float,
                  knot_px: float) -> tuple[np.ndarray, np.ndarray | None, int, np.ndarray | None]:
    """What `fit_spline` and `fit_splines` fit: (the points, resampled every spacing/2 px where two lie further
    apart than `spacing`; their arc length from the first; the degree, cubic where 4 points allow; the clamped
    knots, uniform in arc-length fraction about every `knot_px` px, or fewer: at least two points per span on
    average). The knots are None for fewer than 2 points
    or a curve of zero length."""
    pts = np.asarray(points, float)
    if len(pts) < 2:
        return pts, None, 0, None
    if step_lengths(pts).max() > spacing:
        pts = resample_polyline(pts, spacing / 2)
    s = arc_length(pts)
    if s[-1] <= 1e-9:
        return pts, s, 0, None
    k = min(3, len(pts) - 1)
    # At least two points per knot span on average: with as many coefficients as points the least-squares
    # system is near singular wherever a span holds none (points 3 px apart, knots scaled down to 3 px on a
    # small image), and the curve goes wild there.
    n_inner = max(0, min(round(float(s[-1]) / knot_px) - 1, (len(pts) - 1) // 2 - k))
    return pts, s, k, _clamped_knots(k, n_inner)


@functools.lru_cache(maxsize=256)
def _clamped_knots(k: int, n_inner: int) -> np.ndarray:
    """Clamped knots of degree k with n_inner uniform inner knots on [0, 1] (read-only: shared between calls)."""
    knots = np.concatenate([np.zeros(k + 1), np.linspace(0.0, 1.0, n_inner + 2)[1:-1], np.ones(k + 1)])
    knots.flags.writeable = False
    return knots


def fit_spline(points: np.ndarray, spacing: float, knot_px: float) -> tuple[np.ndarray, tuple | None, float]:
    """Least-squares cubic B-spline through ordered points → (points every `spacing` px, tck, length px).

    Points further apart than `spacing` are first resampled every spacing/2 px, so that the spline parameter u
    (their chord length) is the arc-length fraction to within the noise; the knots are uniform in u, about every
    `knot_px` px of the curve. A fixed knot spacing is a fixed amount of smoothing whatever the curve (FITPACK's
    smoothing spline adds knots until a residual target is met: 2–3× the time, and on a noisy arc a worse fit),
    and one banded least-squares solve. `tck` is in `splprep`'s form, so `splev` evaluates it.
    """
    return _fit_prepared(*_spline_setup(points, spacing, knot_px), spacing)


def _fit_prepared(pts: np.ndarray, s: np.ndarray | None, k: int, knots: np.ndarray | None,
                  spacing: float) -> tuple[np.ndarray, tuple | None, float]:
    """`fit_spline` of what `_spline_setup` returned (points, arc length, degree, knots)."""
    if knots is None:
        return pts[:1], None, 0.0
    u = s / s[-1]
    try:
        spl = make_lsq_spline(u, pts, knots, k=k)
    except (ValueError, np.linalg.LinAlgError):  # a degenerate curve: keep the polyline
        return resample_polyline(pts, spacing), None, float(s[-1])
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    out = spl(np.linspace(0.0, 1.0, n))
    if _leaves_its_points(out, pts):
        return resample_polyline(pts, spacing), None, float(s[-1])
    length = float(step_lengths(out).sum())
    return out, (spl.t, [spl.c[:, 0], spl.c[:, 1]], k), length


def _leaves_its_points(curve: np.ndarray, pts: np.ndarray, margin_px: float = 8.0) -> bool:
    """Whether a fitted curve leaves its points' bounding box by more than `margin_px` (or is not finite): a
    least-squares fit that a badly spread set of points leaves near singular, kept from the output."""
    if not np.isfinite(curve).all():
        return True
    return bool((curve.min(axis=0) < pts.min(axis=0) - margin_px).any()
                or (curve.max(axis=0) > pts.max(axis=0) + margin_px).any())


def _cubic_basis(t: np.ndarray, span: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The 4 non-zero cubic B-spline basis values at each parameter `u` (P×4), for points whose knot span is
    `span` (indices into the flat knot array `t`, with t[span] ≤ u < t[span + 1]): Cox–de Boor as in Piegl &
    Tiller's BasisFuns, vectorised over points that may belong to different knot vectors laid end to end."""
    left = u[:, None] - t[span[:, None] + 1 - np.arange(4)]  # left[j] = u − t[span + 1 − j]
    right = t[span[:, None] + np.arange(4)] - u[:, None]  # right[j] = t[span + j] − u
    basis = np.zeros((len(u), 4))
    basis[:, 0] = 1.0
    for j in range(1, 4):
        saved = np.zeros(len(u))
        for r in range(j):
            temp = basis[:, r] / (right[:, r + 1] + left[:, j - r])
            basis[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        basis[:, j] = saved
    return basis


def fit_splines(lines: list[np.ndarray], spacing: float, knot_px: float) -> list[tuple[np.ndarray, tuple | None, float]]:
    """`fit_spline` for many paths at once: the same least-squares cubic B-splines (the same knots, so the same
    unique solution), with one banded Cholesky solve for all of them (their normal equations form one
    block-diagonal band) and the basis evaluated for all points together. A path too short for a cubic, or
    whose normal equations are singular, is fitted on its own (`_fit_prepared`, from the same set-up)."""
    out: list = [None] * len(lines)
    setups, idx = [], []  # (points, arc length, degree, knots) of the paths fitted together
    for i, line in enumerate(lines):
        pts = np.asarray(line, float)
        pts = pts[np.isfinite(pts).all(axis=1)]  # never expected; a non-finite point would break the knot search
        setup = _spline_setup(pts, spacing, knot_px)
        if setup[3] is None or setup[2] < 3:
            out[i] = _fit_prepared(*setup, spacing)
            continue
        setups.append(setup)
        idx.append(i)
    if not idx:
        return out
    pts_all = [st[0] for st in setups]
    us = [st[1] / st[1][-1] for st in setups]
    arc = [float(st[1][-1]) for st in setups]
    knots = [st[3] for st in setups]
    n_coef = np.array([len(t) - 4 for t in knots])
    n_inner = n_coef - 4
    coef0 = np.concatenate([[0], np.cumsum(n_coef)[:-1]])  # each path's first coefficient in the joint system
    knot0 = np.concatenate([[0], np.cumsum(n_coef + 4)[:-1]])
    t_flat = np.concatenate(knots)

    def spans(u: np.ndarray, which: np.ndarray) -> np.ndarray:
        local = 3 + np.minimum(np.floor(u * (n_inner[which] + 1)).astype(int), n_inner[which])
        return knot0[which] + local, coef0[which] + local - 3

    sizes = np.array([len(u) for u in us])
    which = np.repeat(np.arange(len(idx)), sizes)
    u = np.concatenate(us)
    y = np.concatenate(pts_all)
    span, first = spans(u, which)
    basis = _cubic_basis(t_flat, span, u)
    n_total = int(n_coef.sum())
    # Normal equations BᵀB c = Bᵀy in upper banded form (ab[3 + i − j, j] = (BᵀB)[i, j], i ≤ j ≤ i + 3).
    ab = np.zeros((4, n_total))
    for a in range(4):
        for b in range(a, 4):
            ab[3 - (b - a)] += np.bincount(first + b, basis[:, a] * basis[:, b], minlength=n_total)
    rhs = np.stack([sum(np.bincount(first + a, basis[:, a] * y[:, d], minlength=n_total) for a in range(4))
                    for d in range(2)], axis=1)
    # A coefficient that no point reaches makes its path's block singular: such paths are fitted on their own
    # (an identity block stands in for theirs here).
    bad = np.zeros(len(idx), bool)
    np.logical_or.at(bad, np.repeat(np.arange(len(idx)), n_coef), ab[3] < 1e-9)
    if bad.any():
        cols = np.concatenate([np.arange(coef0[k], coef0[k] + n_coef[k]) for k in np.flatnonzero(bad)])
        ab[:, cols] = 0.0
        ab[3, cols] = 1.0
        rhs[cols] = 0.0
    try:
        coef = solveh_banded(ab, rhs, check_finite=False)
    except np.linalg.LinAlgError:  # some path's system is singular: every path on its own
        for k, i in enumerate(idx):
            out[i] = _fit_prepared(*setups[k], spacing)
        return out
    n_out = np.maximum(2, np.ceil(np.array(arc) / spacing).astype(int) + 1)
    which_o = np.repeat(np.arange(len(idx)), n_out)
    frac = np.arange(int(n_out.sum())) - np.repeat(np.cumsum(n_out) - n_out, n_out)
    u_o = frac / np.repeat(n_out - 1, n_out)
    span_o, first_o = spans(u_o, which_o)
    basis_o = _cubic_basis(t_flat, span_o, u_o)
    xy = np.einsum("pk,pkd->pd", basis_o, coef[first_o[:, None] + np.arange(4)])
    for k, (i, piece) in enumerate(zip(idx, np.split(xy, np.cumsum(n_out)[:-1]))):
        if bad[k] or _leaves_its_points(piece, pts_all[k]):
            out[i] = _fit_prepared(*setups[k], spacing)
            continue
        c = coef[coef0[k]:coef0[k] + n_coef[k]]
        out[i] = (piece, (knots[k], [c[:, 0].copy(), c[:, 1].copy()], 3),
                  float(step_lengths(piece).sum()))
    return out


def end_directions(lines: list[np.ndarray], at_start: list[bool] | np.ndarray, skip: float | np.ndarray,
                    window: float | np.ndarray) -> np.ndarray:
    """E×2 unit vectors pointing out of polylines at one end each, from the points `skip`…`skip+window` px inside.

    lines[e] (N_e×2, points ≥ 1 px apart) is read from its start or, where not at_start[e], from its end; skip
    and window are per end or shared. All ends are computed together (this runs for every segment end at
    every crossing, every path end and every gap candidate).
    """
    E = len(lines)
    if E == 0:
        return np.zeros((0, 2))
    n = np.array([len(pl) for pl in lines])
    return end_directions_flat(np.concatenate(lines).astype(np.float64, copy=False), np.cumsum(n) - n, n,
                               np.broadcast_to(np.asarray(at_start, bool), (E,)).copy(),
                               np.broadcast_to(np.asarray(skip, np.float64), (E,)).copy(),
                               np.broadcast_to(np.asarray(window, np.float64), (E,)).copy())
