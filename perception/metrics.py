"""Evaluation of cable perception against ground truth (benchmarks and tests; never used at run time).

Definitions (fixed before looking at any figure):
- mask IoU: |pred ∩ gt| / |pred ∪ gt| of the binary masks.
- instance matching: for a predicted centreline P and a ground-truth one G (both px polylines), coverage =
  share of G's points (every 1 px) within `tol_px` of P, precision = share of P's points within `tol_px` of G.
  Pairs are matched one-to-one (Hungarian on 1 − F) and a match is a true positive when coverage and
  precision are both ≥ `min_share`. Instance F1 = 2·TP / (n_pred + n_gt). Count accuracy = share of images
  whose predicted count equals the ground truth's. A stray is a prediction that lies on no ground-truth cable
  (its precision below `stray_share` against every one): a false instance, or a cable the annotation left out.
- centreline error: over true-positive pairs, the mean distance from P's points to G, leaving out the points
  of P that project beyond G's ends (an annotation that stops short of a cable's end is not a lateral error).
- a render's ground-truth centrelines (set later, after overlays showed cables scored that no mask shows): the
  stretches of each cable that its mask shows, at least as long as the shortest instance (`visible_parts`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from perception.curves import point_to_polyline, resample_polyline


def mask_iou(pred: np.ndarray, gt: np.ndarray) -> tuple[int, int]:
    """(intersection, union) pixel counts, so that IoU can be pooled over a set."""
    p, g = pred > 0, gt > 0
    return int((p & g).sum()), int((p | g).sum())


def _share_within(points: np.ndarray, line: np.ndarray, tree: cKDTree, tol_px: float) -> float:
    """Share of `points` within `tol_px` of the polyline `line` (vertices ≤ 1 px apart, `tree` over them).

    Exact, and fast: a point's distance d to the polyline and d_v to its nearest vertex obey
    d ≤ d_v ≤ √(d² + 0.25), so only points with tol < d_v ≤ √(tol² + 0.25) need the segment-wise distance.
    """
    d_v, _ = tree.query(points, distance_upper_bound=np.sqrt(tol_px**2 + 0.25) + 1e-9)
    inside = d_v <= tol_px
    unsure = ~inside & np.isfinite(d_v)
    if unsure.any():
        inside[unsure] = point_to_polyline(points[unsure], line)[0] <= tol_px
    return float(inside.mean())


@dataclass
class InstanceScore:
    n_pred: int
    n_gt: int
    tp: int
    centreline_errors: list[float] = field(default_factory=list)  # px, one per TP pair
    strays: list[int] = field(default_factory=list)  # indices into `pred` of predictions on no ground-truth cable

    @property
    def f1(self) -> float:
        return 2 * self.tp / (self.n_pred + self.n_gt) if (self.n_pred + self.n_gt) else 1.0


def score_instances(pred: list[np.ndarray], gt: list[np.ndarray], tol_px: float = 5.0,
                    min_share: float = 0.7, stray_share: float = 0.3) -> InstanceScore:
    """Match predicted to ground-truth centrelines (px polylines) and score them (see the module docstring)."""
    kept = [k for k, p in enumerate(pred) if len(p) >= 2]
    P = [resample_polyline(pred[k]) for k in kept]
    G = [resample_polyline(g) for g in gt if len(g) >= 2]
    score = InstanceScore(n_pred=len(P), n_gt=len(G), tp=0)
    if not P or not G:
        score.strays = kept if not G else []
        return score
    cov = np.zeros((len(P), len(G)))
    prec = np.zeros((len(P), len(G)))
    trees_p, trees_g = [cKDTree(p) for p in P], [cKDTree(g) for g in G]
    for i, p in enumerate(P):
        for j, g in enumerate(G):
            prec[i, j] = _share_within(p, g, trees_g[j], tol_px)
            cov[i, j] = _share_within(g, p, trees_p[i], tol_px)
    score.strays = [kept[i] for i in np.flatnonzero(prec.max(axis=1) < stray_share)]
    f = 2 * cov * prec / np.maximum(cov + prec, 1e-12)
    rows, cols = linear_sum_assignment(1 - f)
    for i, j in zip(rows, cols):
        if cov[i, j] >= min_share and prec[i, j] >= min_share:
            score.tp += 1
            d, beyond = point_to_polyline(P[i], G[j])
            inside = d[~beyond] if (~beyond).any() else d
            score.centreline_errors.append(float(inside.mean()))
    return score


def visible_parts(line: np.ndarray, mask: np.ndarray, min_length_px: float, max_gap: int = 2) -> list[np.ndarray]:
    """The stretches of a cable's true centreline `line` (N×2 px, x y: drawn, or projected into a camera) that the
    0/1 or 0/255 mask of what is seen of it shows, each at least `min_length_px` long: a cable that runs under an
    occluder or out of the frame and back is seen as two pieces, and one hidden whole is not seen. A point counts
    as shown where the mask holds a pixel within one px of it (rounding, anti-aliased drawing); runs of up to
    `max_gap` hidden points are bridged."""
    h, w = mask.shape[:2]
    near = cv2.dilate((mask > 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    ij = np.round(line).astype(int)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    shown = np.zeros(len(line), bool)
    shown[inside] = near[ij[inside, 1], ij[inside, 0]]
    # Bridge short hidden runs between shown points, then cut at the rest.
    hidden = np.flatnonzero(~shown)
    if len(hidden):
        starts = hidden[np.r_[True, np.diff(hidden) > 1]]
        ends = hidden[np.r_[np.diff(hidden) > 1, True]]
        for a, b in zip(starts, ends):
            if b - a + 1 <= max_gap and a > 0 and b < len(line) - 1 and inside[a:b + 1].all():
                shown[a:b + 1] = True
    parts = []
    edges = np.flatnonzero(np.diff(np.r_[0, shown.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        piece = line[a:b]
        if len(piece) >= 2 and np.linalg.norm(np.diff(piece, axis=0), axis=1).sum() >= min_length_px:
            parts.append(piece)
    return parts
