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
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
