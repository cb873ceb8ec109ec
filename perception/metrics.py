"""Evaluation of cable perception against ground truth (benchmarks and tests; never used at run time).

Definitions (fixed before looking at any figure):
- mask IoU: |pred ∩ gt| / |pred ∪ gt| of the binary masks.
- instance matching: for a predicted centreline P and a ground-truth one G (both px polylines), coverage =
  share of G's points (every 1 px) within `tol_px` of P, precision = share of P's points within `tol_px` of G.
  Pairs are matched one-to-one (Hungarian on 1 − F) and a match is a true positive when coverage and
  precision are both ≥ `min_share`. Instance F1 = 2·TP / (n_pred + n_gt). Count accuracy = share of images
  whose predicted count equals the ground truth's.
- centreline error: over true-positive pairs, the mean distance from P's points to G, leaving out the points
  of P that project beyond G's ends (an annotation that stops short of a cable's end is not a lateral error).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from perception.dlo import point_to_polyline, resample_polyline


def mask_iou(pred: np.ndarray, gt: np.ndarray) -> tuple[int, int]:
    """(intersection, union) pixel counts, so that IoU can be pooled over a set."""
    p, g = pred > 0, gt > 0
    return int((p & g).sum()), int((p | g).sum())


@dataclass
class InstanceScore:
    n_pred: int
    n_gt: int
    tp: int
    centreline_errors: list[float] = field(default_factory=list)  # px, one per TP pair

    @property
    def f1(self) -> float:
        return 2 * self.tp / (self.n_pred + self.n_gt) if (self.n_pred + self.n_gt) else 1.0


def score_instances(pred: list[np.ndarray], gt: list[np.ndarray], tol_px: float = 5.0,
                    min_share: float = 0.7) -> InstanceScore:
    """Match predicted to ground-truth centrelines (px polylines) and score them (see the module docstring)."""
    P = [resample_polyline(p) for p in pred if len(p) >= 2]
    G = [resample_polyline(g) for g in gt if len(g) >= 2]
    score = InstanceScore(n_pred=len(P), n_gt=len(G), tp=0)
    if not P or not G:
        return score
    cov = np.zeros((len(P), len(G)))
    prec = np.zeros((len(P), len(G)))
    for i, p in enumerate(P):
        for j, g in enumerate(G):
            d_pg, _ = point_to_polyline(p, g)
            d_gp, _ = point_to_polyline(g, p)
            prec[i, j] = float((d_pg <= tol_px).mean())
            cov[i, j] = float((d_gp <= tol_px).mean())
    f = 2 * cov * prec / np.maximum(cov + prec, 1e-12)
    rows, cols = linear_sum_assignment(1 - f)
    for i, j in zip(rows, cols):
        if cov[i, j] >= min_share and prec[i, j] >= min_share:
            score.tp += 1
            d, beyond = point_to_polyline(P[i], G[j])
            inside = d[~beyond] if (~beyond).any() else d
            score.centreline_errors.append(float(inside.mean()))
    return score
