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
from scipy import sparse
from scipy.sparse.csgraph import breadth_first_order, connected_components
from skimage.morphology import skeletonize

from perception._photo_sampling import end_colours
from perception.curves import end_directions
from perception.types import TimeBudgetExceeded

if TYPE_CHECKING:
    from perception.dlo import DloParams

_OFFSETS_HALF = ((0, 1), (1, 0), (1, 1), (1, -1))  # (dy, dx): each undirected 8-neighbour link once


def _fill_small_holes(m: np.ndarray, max_area: int) -> np.ndarray:
    inv = (~m).astype(np.uint8)
    n, labels = cv2.connectedComponents(inv, connectivity=4)  # the areas by bincount: a third of WithStats' time
    small = np.bincount(labels.ravel(), minlength=n) <= max_area
    small[0] = False
    # A hole touching the border is background, not a hole.
    for edge in (labels[0], labels[-1], labels[:, 0], labels[:, -1]):
        small[edge] = False
    return m | small[labels] if small.any() else m


def _skeleton(m: np.ndarray) -> np.ndarray:
    return skeletonize(m)


def _graph(skel: np.ndarray) -> tuple[np.ndarray, np.ndarray, sparse.csr_matrix, np.ndarray, np.ndarray]:
    """Skeleton → (ys, xs, symmetric adjacency, edge ends r, c (each undirected link once)); diagonal links
    are dropped where a 4-path exists."""
    ys, xs = np.nonzero(skel)
    n = len(ys)
    h, w = skel.shape
    idx = np.full((h + 2, w + 2), -1, np.int64)
    idx[ys + 1, xs + 1] = np.arange(n)
    rows, cols = [], []
    for dy, dx in _OFFSETS_HALF:
        nb = idx[ys + 1 + dy, xs + 1 + dx]
        ok = nb >= 0
        if dy and dx:
            ok &= (idx[ys + 1 + dy, xs + 1] < 0) & (idx[ys + 1, xs + 1 + dx] < 0)
        rows.append(np.nonzero(ok)[0])
        cols.append(nb[ok])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    return ys, xs, _symmetric(r, c, n), r, c


def _symmetric(r: np.ndarray, c: np.ndarray, n: int) -> sparse.csr_matrix:
    """n×n CSR adjacency with a link both ways for each (r[i], c[i])."""
    return _csr(np.concatenate([r, c]), np.concatenate([c, r]), n)


def _csr(rows: np.ndarray, cols: np.ndarray, n: int) -> sparse.csr_matrix:
    """n×n CSR matrix with a 1 at each (rows[i], cols[i]) (none given twice), its indices sorted.

    Built as CSR directly, with float64 weights (what scipy.sparse.csgraph works in): through COO, and with the
    graph routines converting the weights, an image's four graphs cost 0.3 ms more (2 % of the stage)."""
    order = np.argsort(rows * max(n, 1) + cols)
    indptr = np.zeros(n + 1, np.int32)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return sparse.csr_matrix((np.ones(len(rows)), cols[order].astype(np.int32), indptr), shape=(n, n))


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


def _walk_cycle(adj: sparse.csr_matrix, nodes: np.ndarray) -> np.ndarray:
    """Order the pixels of a cycle component by walking it (each pixel has two neighbours in the set)."""
    inset = set(int(v) for v in nodes)
    start = int(nodes[0])
    order = [start]
    prev, cur = -1, start
    for _ in range(len(nodes)):
        nxt = [int(v) for v in adj.indices[adj.indptr[cur]:adj.indptr[cur + 1]] if int(v) in inset and v != prev]
        nxt = [v for v in nxt if v != start or len(order) == len(nodes)]
        if not nxt or nxt[0] == start:
            break
        prev, cur = cur, nxt[0]
        order.append(cur)
    return np.array(order, np.int64)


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
    work = _fill_small_holes(work, max_area=12 if not half else 4)
    skel = _skeleton(work)
    if time.perf_counter() > deadline:
        raise TimeBudgetExceeded
    ys, xs, adj, e_r, e_c = _graph(skel)
    n = len(ys)
    if n < 2:
        return "no cable in the image (the mask has no centreline)"
    # Pixel centres of the half-resolution grid map to (2x + 0.5, 2y + 0.5) in the full image.
    coords = np.stack([xs, ys], axis=1).astype(np.float64)
    if half:
        coords = coords * 2.0 + 0.5
    deg = np.diff(adj.indptr)
    junction = deg >= 3
    cxy = np.clip(np.round(coords).astype(int), 0, [w - 1, h - 1])
    rad_px = dt[cxy[:, 1], cxy[:, 0]]

    # Segments: the graph without junction pixels; junction clusters: connected junction pixels (both
    # subgraphs built from the edge list: slicing the sparse matrix costs more than the rest).
    nj = ~junction
    sub_ids = np.nonzero(nj)[0]
    jid = np.nonzero(junction)[0]
    local = np.empty(n, np.int64)
    local[sub_ids] = np.arange(len(sub_ids))
    local[jid] = np.arange(len(jid))
    both = nj[e_r] & nj[e_c]
    s_r, s_c = local[e_r[both]], local[e_c[both]]
    sub = _symmetric(s_r, s_c, len(sub_ids))
    n_seg, seg_lab = connected_components(sub, directed=False)
    jj = junction[e_r] & junction[e_c]
    jsub = _symmetric(local[e_r[jj]], local[e_c[jj]], len(jid))
    n_j, j_lab = connected_components(jsub, directed=False) if len(jid) else (0, np.zeros(0, int))
    pix_cluster = np.full(n, -1, np.int64)
    pix_cluster[jid] = j_lab

    # Order every open segment at once: hop distance from one of its ends, found by one BFS from a virtual
    # root linked to that end of every segment (distance grows monotonically along a simple path).
    n_sub = len(sub_ids)
    sub_deg = np.diff(sub.indptr)
    is_end = sub_deg <= 1
    first_end = np.full(n_seg, -1, np.int64)
    end_ids = np.nonzero(is_end)[0]
    first_end[seg_lab[end_ids[::-1]]] = end_ids[::-1]
    open_seg = first_end >= 0
    starts = first_end[open_seg]
    root = n_sub
    ext = _csr(np.concatenate([s_r, s_c, np.full(len(starts), root)]), np.concatenate([s_c, s_r, starts]), n_sub + 1)
    order, _ = breadth_first_order(ext, root, directed=True, return_predecessors=True)
    hop = np.full(n_sub, np.iinfo(np.int64).max, np.int64)
    hop[order[1:]] = np.arange(1, len(order))  # BFS order is level-monotone: its rank orders each path
    by_seg = np.lexsort((hop, seg_lab))
    bounds = np.searchsorted(seg_lab[by_seg], np.arange(n_seg + 1))
    if n_seg == 0:
        return "no cable in the image (the mask's centreline is all junctions)"
    ordered = sub_ids[by_seg]
    segments: list[np.ndarray] = np.split(ordered, bounds[1:-1])  # ordered full-graph pixel ids
    for s_i in np.nonzero(~open_seg & (np.diff(bounds) > 1))[0]:  # closed loops: walk them
        if time.perf_counter() > deadline:
            raise TimeBudgetExceeded
        segments[s_i] = sub_ids[_walk_cycle(sub, by_seg[bounds[s_i]:bounds[s_i + 1]])]

    # Segment lengths (px), from the steps between successive pixels, all segments at once.
    flat = np.concatenate(segments)
    step = np.hypot(*np.diff(coords[flat], axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    seg_len = (cum[bounds[1:] - 1] - cum[bounds[:-1]]).tolist()
    # Segment ends → the junction clusters they touch: min cluster id, or -1 for a free end (a single pixel
    # between junctions attaches to up to two: the smallest and the largest id).
    first = np.array([pix[0] for pix in segments])
    last = np.array([pix[-1] for pix in segments])
    big = np.iinfo(np.int64).max

    def touching(pix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if adj.nnz == 0:  # isolated pixels: nothing to touch
            return np.full(len(pix), -1), np.full(len(pix), -1)
        k = np.arange(8)
        deg_p = adj.indptr[pix + 1] - adj.indptr[pix]
        nb = adj.indices[np.minimum(adj.indptr[pix][:, None] + k[None], len(adj.indices) - 1)]
        cl = np.where(k[None] < deg_p[:, None], pix_cluster[nb], -1)
        lo = np.where(cl >= 0, cl, big).min(axis=1)
        return np.where(lo == big, -1, lo), cl.max(axis=1)

    lo_a, hi_a = touching(first)
    lo_b, _ = touching(last)
    single = np.array([len(pix) == 1 for pix in segments])
    end_b = np.where(single, np.where(hi_a != lo_a, hi_a, -1), lo_b)
    cluster_r = np.zeros(max(1, n_j))
    if n_j:
        np.maximum.at(cluster_r, j_lab, rad_px[jid])
    return _Segments(pix=segments, pts=[coords[pix] for pix in segments], length=seg_len,
                     end_cluster=np.stack([lo_a, end_b], axis=1).tolist(), rad_px=rad_px, cluster_r=cluster_r,
                     n_clusters=n_j)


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
