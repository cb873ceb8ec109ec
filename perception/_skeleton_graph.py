"""The mask's skeleton as a graph, for the instance stage (`perception.dlo`, stages 1–5a): `skeleton_paths`.

Skeleton pixels become an 8-neighbour graph; the graph cut at its junctions gives simple segments; spurs are
pruned, junctions close together merge into one crossing, the segment ends at each crossing are paired so that
cables go straight through, and the segments are chained through the pairs into one path per cable.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from skimage.morphology import skeletonize

from perception._photo_sampling import end_colours
from perception._kernels import fill_small_holes, skeleton_segments
from perception.curves import end_directions
from perception.types import TimeBudgetExceeded

if TYPE_CHECKING:
    from perception.dlo import DloParams

class _UnionFind:
    def __init__(self, n: int):
        self.p = list(range(n))

    def find(self, a: int) -> int:
        while self.p[a] != a:
            self.p[a] = self.p[self.p[a]]
            a = self.p[a]
        return a

    def union(self, a: int, b: int) -> None:
        self.p[self.find(a)] = self.find(b)


def _best_pairing(cost: np.ndarray, unpaired: float, max_cost: float, deadline: float) -> list[tuple[int, int]]:
    """Pairs of ends minimising Σ pair cost + `unpaired`·(#free ends); exhaustive for ≤ 8 ends, else greedy."""
    n = cost.shape[0]
    if n <= 8:
        best: tuple[float, list] = (float("inf"), [])

        def rec(free: list[int], acc: float, pairs: list) -> None:
            nonlocal best
            if time.perf_counter() > deadline:
                raise TimeBudgetExceeded
            if acc >= best[0]:
                return
            if not free:
                best = (acc, list(pairs))
                return
            i, rest = free[0], free[1:]
            rec(rest, acc + unpaired, pairs)  # i stays free
            for k, j in enumerate(rest):
                if cost[i, j] <= max_cost:
                    pairs.append((i, j))
                    rec(rest[:k] + rest[k + 1:], acc + cost[i, j], pairs)
                    pairs.pop()

        rec(list(range(n)), 0.0, [])
        return best[1]
    pairs, used = [], set()
    order = np.dstack(np.unravel_index(np.argsort(cost, axis=None), cost.shape))[0]
    for i, j in order:
        if i < j and i not in used and j not in used and cost[i, j] <= min(max_cost, 2 * unpaired):
            pairs.append((int(i), int(j)))
            used |= {int(i), int(j)}
    return pairs


@dataclass
class _Segments:
    """The skeleton graph cut at its junctions: simple segments and the junction clusters at their ends."""

    pix: list[np.ndarray]  # per segment, its ordered skeleton pixel ids
    pts: list[np.ndarray]  # per segment, those pixels' centres (x, y) in the mask's px
    length: list[float]  # per segment, px
    end_cluster: list[list[int]]  # per segment, the junction cluster at each of its two ends (-1: a free end)
    rad_px: np.ndarray  # per skeleton pixel, the distance transform there
    cluster_r: np.ndarray  # per junction cluster, its largest radius
    n_clusters: int


def _segments(m: np.ndarray, m255: np.ndarray, dt: np.ndarray, half: bool, deadline: float) -> _Segments | str:
    """Stages 1–2 and the cut of stage 3: the mask's skeleton graph as segments; a str is why there are none."""
    h, w = m.shape
    if half:
        work = cv2.resize(m255, (w // 2, h // 2), interpolation=cv2.INTER_AREA) > 100
    else:
        work = m
    work = fill_small_holes(work, 12 if not half else 4)
    skel = skeletonize(work)
    if time.perf_counter() > deadline:
        raise TimeBudgetExceeded
    ys, xs, order, bounds, pix_cluster, end_a, end_b, n_j = skeleton_segments(skel)
    if len(ys) < 2:
        return "no cable in the image (the mask has no centreline)"
    if len(bounds) < 2:
        return "no cable in the image (the mask's centreline is all junctions)"
    # Pixel centres of the half-resolution grid map to (2x + 0.5, 2y + 0.5) in the full image.
    coords = np.stack([xs, ys], axis=1).astype(np.float64)
    if half:
        coords = coords * 2.0 + 0.5
    cxy = np.clip(np.round(coords).astype(int), 0, [w - 1, h - 1])
    rad_px = dt[cxy[:, 1], cxy[:, 0]]
    segments: list[np.ndarray] = np.split(order, bounds[1:-1])  # ordered pixel ids
    # Segment lengths (px), from the steps between successive pixels, all segments at once.
    step = np.hypot(*np.diff(coords[order], axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    seg_len = (cum[bounds[1:] - 1] - cum[bounds[:-1]]).tolist()
    cluster_r = np.zeros(max(1, n_j))
    jid = np.flatnonzero(pix_cluster >= 0)
    if n_j:
        np.maximum.at(cluster_r, pix_cluster[jid], rad_px[jid])
    return _Segments(pix=segments, pts=[coords[pix] for pix in segments], length=seg_len,
                     end_cluster=np.stack([end_a, end_b], axis=1).tolist(), rad_px=rad_px, cluster_r=cluster_r,
                     n_clusters=int(n_j))


@dataclass
class _Clusters:
    """Junction clusters merged by a union-find, and the segment ends that meet at each merged one."""

    uf: _UnionFind
    alive: list[bool]  # per segment: False once pruned (a spur) or merged away (a bridge inside a crossing)
    ends_at: dict[int, list[tuple[int, int]]]  # merged cluster (its root) → its (segment, side 0|1) ends
    radius: dict[int, float]  # merged cluster → its largest junction radius


def _prune_and_cluster(segs: _Segments, p: DloParams) -> _Clusters:
    """Stage 3: spurs pruned, junctions joined by a short bridge merged into one crossing cluster."""
    uf = _UnionFind(max(1, segs.n_clusters))
    cluster_r = segs.cluster_r
    alive = [True] * len(segs.pix)
    for s_i, (ea, eb) in enumerate(segs.end_cluster):
        L = segs.length[s_i]
        if (ea < 0) != (eb < 0):
            cl = ea if ea >= 0 else eb
            if L < p.spur_factor * cluster_r[cl] + 3:
                alive[s_i] = False
        elif ea >= 0 and eb >= 0 and ea != eb:
            if L < p.merge_factor * max(cluster_r[ea], cluster_r[eb]) + 3:
                alive[s_i] = False
                uf.union(ea, eb)
        elif ea < 0 and eb < 0 and L < p.min_length_px:
            alive[s_i] = False
        elif ea >= 0 and ea == eb and L < p.merge_factor * cluster_r[ea] + 3:
            alive[s_i] = False  # a tiny loop inside a junction (hole in the mask)
    ends_at: dict[int, list[tuple[int, int]]] = {}
    for s_i, (ea, eb) in enumerate(segs.end_cluster):
        if not alive[s_i]:
            continue
        for side, cl in ((0, ea), (1, eb)):
            if cl >= 0:
                ends_at.setdefault(uf.find(cl), []).append((s_i, side))
    radius: dict[int, float] = {}
    for c in range(segs.n_clusters):
        root = uf.find(c)
        radius[root] = max(radius.get(root, 0.0), float(cluster_r[c]))
    return _Clusters(uf=uf, alive=alive, ends_at=ends_at, radius=radius)


class _PairingCost:
    """Stage 4's cost of pairing the segment ends at a crossing cluster; the inward direction (and, with an
    image, the colour) of every end at a cluster of two or more is read once, up front."""

    def __init__(self, segs: _Segments, cl: _Clusters, rgb: np.ndarray | None, p: DloParams, deadline: float):
        self.segs, self.rgb, self.p, self.deadline = segs, rgb, p, deadline
        crossing_ends = [(c, s_i, side) for c, ends in cl.ends_at.items() if len(ends) >= 2 for s_i, side in ends]
        self.direction: dict[tuple[int, int], np.ndarray] = {}
        self.colour: dict[tuple[int, int], np.ndarray] = {}
        if not crossing_ends:
            return
        r_end = np.array([max(1.0, cl.radius.get(c, 1.0)) for c, _, _ in crossing_ends])
        lines = [segs.pts[s_i] for _, s_i, _ in crossing_ends]
        at_start = [side == 0 for _, _, side in crossing_ends]
        dirs = end_directions(lines, at_start, skip=r_end, window=np.maximum(8.0, 3.0 * r_end))
        self.direction = {(s_i, side): d for (_, s_i, side), d in zip(crossing_ends, dirs)}
        if rgb is not None:
            cols = end_colours(rgb, lines, at_start, np.maximum(8.0, 4 * r_end))
            self.colour = {(s_i, side): c for (_, s_i, side), c in zip(crossing_ends, cols)}

    def __call__(self, ends: list[tuple[int, int]]) -> tuple[list[tuple[int, int]], float]:
        """The cheapest pairing of these ends (indices into `ends`) and its cost: bending + ½ misalignment with
        the chord between the ends (+ the colour difference) per pair, `unpaired_cost` per free end."""
        p, pts = self.p, self.segs.pts
        dirs = np.array([self.direction[e] for e in ends])
        tips = np.array([pts[s_i][0] if side == 0 else pts[s_i][-1] for s_i, side in ends])
        bend = (1.0 + dirs @ dirs.T) / 2.0
        chord = tips[None, :, :] - tips[:, None, :]  # [i, j] = tip j − tip i
        cn = np.hypot(chord[..., 0], chord[..., 1])
        u = chord / np.maximum(cn, 1e-12)[..., None]
        align = np.where(cn > 1.0, ((1 - (dirs[:, None, :] * u).sum(-1)) + (1 + (dirs[None, :, :] * u).sum(-1))) / 4.0,
                         0.0)
        cost = bend + 0.5 * align
        if self.rgb is not None:
            cols = np.array([self.colour[e] for e in ends])
            cdist = np.linalg.norm(cols[:, None, :] - cols[None, :, :], axis=2)
            cost += p.colour_weight * np.minimum(1.0, cdist / 60.0)
        seg_of = np.array([s_i for s_i, _ in ends])
        short = np.array([len(pts[s_i]) < 3 for s_i in seg_of])
        cost[(seg_of[:, None] == seg_of[None, :]) & short[:, None]] = np.inf  # a segment's two ends, too short
        np.fill_diagonal(cost, np.inf)
        pairs = _best_pairing(cost, p.unpaired_cost, p.max_pair_cost, self.deadline)
        total = sum(cost[i, j] for i, j in pairs) + p.unpaired_cost * (len(ends) - 2 * len(pairs))
        return pairs, float(total)


def _merge_shallow_crossings(segs: _Segments, cl: _Clusters, cost: _PairingCost, p: DloParams) -> None:
    """A bridge between two junction clusters longer than the merge rule of `_prune_and_cluster` may still be
    the overlap of two cables crossing at a shallow angle (two Y's); it is merged (in `cl`, in place) when
    pairing the ends of both clusters together costs less than pairing each cluster on its own (the bridge's
    ends then belong to nobody)."""
    uf, ends_at = cl.uf, cl.ends_at
    bridges = sorted((segs.length[s_i], s_i) for s_i, (ea, eb) in enumerate(segs.end_cluster)
                     if cl.alive[s_i] and ea >= 0 and eb >= 0 and uf.find(ea) != uf.find(eb)
                     and segs.length[s_i] < p.bridge_factor * float(np.median(segs.rad_px[segs.pix[s_i]])) + 3)
    for _, s_i in bridges:
        ca, cb = (uf.find(c) for c in segs.end_cluster[s_i])
        if ca == cb or len(ends_at.get(ca, ())) < 2 or len(ends_at.get(cb, ())) < 2:
            continue
        joint = [e for e in ends_at[ca] + ends_at[cb] if e[0] != s_i]
        if len(joint) > 8:
            continue
        if cost(joint)[1] + p.unpaired_cost < cost(ends_at[ca])[1] + cost(ends_at[cb])[1]:
            cl.alive[s_i] = False
            uf.union(ca, cb)
            root = uf.find(ca)
            cl.radius[root] = max(cl.radius[ca], cl.radius[cb])
            del ends_at[ca], ends_at[cb]
            ends_at[root] = joint


def _pair_ends(cl: _Clusters, cost: _PairingCost, deadline: float) -> tuple[dict, int]:
    """Stage 4: each cluster's ends paired at the least cost; (end → the end it continues into, the number of
    clusters where two or more cables cross)."""
    partner: dict[tuple[int, int], tuple[int, int]] = {}
    crossings = 0
    for ends in cl.ends_at.values():
        if time.perf_counter() > deadline:
            raise TimeBudgetExceeded
        if len(ends) < 2:
            continue
        pairs, _ = cost(ends)
        if len(pairs) >= 2:
            crossings += 1
        for i, j in pairs:
            partner[ends[i]] = ends[j]
            partner[ends[j]] = ends[i]
    return partner, crossings


def _chain(segs: _Segments, alive: list[bool], partner: dict) -> list[np.ndarray]:
    """Stage 5's first step: the live segments chained through the pairs, one polyline per path (from a free
    end; what is left after those are closed loops)."""
    visited = [not a for a in alive]

    def chain(s_i: int, side: int) -> list[tuple[int, bool]]:  # (segment, reversed?) from this end on
        path = []
        while True:
            visited[s_i] = True
            path.append((s_i, side == 1))
            nxt = partner.get((s_i, 1 - side))
            if nxt is None or visited[nxt[0]]:
                return path
            s_i, side = nxt

    paths: list[list[tuple[int, bool]]] = []
    for s_i in range(len(segs.pix)):
        if visited[s_i]:
            continue
        for side in (0, 1):
            if (s_i, side) not in partner:
                paths.append(chain(s_i, side))
                break
    for s_i in range(len(segs.pix)):
        if not visited[s_i]:
            paths.append(chain(s_i, 0))
    polylines = []
    for path in paths:
        pts = np.concatenate([segs.pts[s][::-1] if rev else segs.pts[s] for s, rev in path], axis=0)
        if len(pts) >= 2:
            polylines.append(pts)
    return polylines


def skeleton_paths(m: np.ndarray, m255: np.ndarray, dt: np.ndarray, half: bool, rgb: np.ndarray | None,
                   p: DloParams, deadline: float) -> tuple[list[np.ndarray], int] | str:
    """Stages 1–5a of `perception.dlo`: the mask's skeleton graph cut into segments, spurs pruned, junctions
    merged into crossings whose ends are paired (by direction and, with `rgb`, colour), the segments chained
    through the pairs. Returns (one polyline per path, the number of crossings where two or more cables cross)
    or, where the mask has no centreline, a str: why."""
    segs = _segments(m, m255, dt, half, deadline)
    if isinstance(segs, str):
        return segs
    clusters = _prune_and_cluster(segs, p)
    cost = _PairingCost(segs, clusters, rgb, p, deadline)
    _merge_shallow_crossings(segs, clusters, cost, p)
    partner, crossings = _pair_ends(clusters, cost, deadline)
    return _chain(segs, clusters.alive, partner), crossings
