"""Cable instances from a binary mask: ordered centrelines, endpoints, radius and a B-spline per cable.

The method is our own mix of the skeleton-graph family summarised in notes/dlo_methods.md (FASTDLO, mBEST):

0. a mask bigger than a 640×480 view is first area-resized to that size (every px figure below is for such a
   view), and the instances found are mapped back to its pixels at the end;
1. mask → clean (specks dropped, pin holes filled) → distance transform (radius) → skeleton (Zhang), on a
   half-resolution mask when the cables are wide enough (the skeleton then costs a quarter);
2. skeleton pixels → 8-neighbour graph (a diagonal link is dropped where an L-shaped 4-path exists, so a
   thin line has degree 2 everywhere); junctions = degree ≥ 3, endpoints = degree 1;
3. the graph cut at the junctions gives simple *segments*; spurs (a free end and a junction, shorter than
   ~2 radii, as mBEST) are removed; junctions joined by a segment shorter than ~2.5 radii merge into one
   *crossing cluster* (an X crossing of two wide cables skeletonises into two Y's and a short bridge); a
   longer bridge (a shallow crossing's overlap) merges its junctions when their ends pair at a lower cost
   together than apart, by more than the cost of one free end;
4. at each cluster the segment ends are paired so that cables go straight through: the pairing minimises the
   summed bending (1 + cos of the two inward directions), the misalignment with the chord between the ends and,
   when an image is given, the colour difference (Lab); an end may stay unpaired (a T: a cable ending at
   another). All pairings are enumerated for ≤ 8 ends (time-boxed), greedy beyond;
5. segments chained through the pairs → one path per cable (loops allowed); a path that reaches the frame and
   turns back there is cut at the turn (two cables that leave the view at one point merge there, and what
   lies beyond the frame is not seen); free path ends that face each other across a small gap (occlusion, a
   segmentation drop-out) are bridged; with the image, across a longer one
   where the photo shows a cable between them, and each end walks on along what the photo still shows past
   the mask (a stretch the segmenter lost); each end is extended along its tangent to where the mask ends
   (the skeleton stops about one radius short of the real tip);
6. each path re-centred between the mask's two edges every 3 px (`centre_on_mask`, sub-pixel; the radius
   reported is half the median distance between them), then a cubic least-squares B-spline (knots every
   `knot_spacing_px` ≈ 12 px; `perception.curves`) per path,
   parameterised by arc-length fraction; points resampled every `spacing_px` along it; paths that are not
   cables are dropped (too short, a short glimpse with both ends at the frame, along the frame, no contrast
   with the surface on both sides).

Per-path work is batched where it is many small array operations (end directions, centring, contrast, crossing
costs): at 10 cables an image, the overhead of a numpy call per cable is what costs.

Never raises on a mask: bad input, an empty or a flooded mask, or an overrun of the time budget gives a
`DloResult` with ok=False and a reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import breadth_first_order, connected_components
from skimage.morphology import skeletonize

from perception.curves import arc_length, fit_spline, fit_splines, resample_polylines
from perception.segment import LAB_WEIGHTS, build_lab_tables
from perception.types import REFERENCE_CABLE_WIDTH_PX, REFERENCE_SIDE_PX, CableInstance, DloResult

_OFFSETS_HALF = ((0, 1), (1, 0), (1, 1), (1, -1))  # (dy, dx): each undirected 8-neighbour link once


@dataclass
class DloParams:
    """Tuning of `extract_instances` (pixels at the mask's resolution)."""

    min_length_px: float = 60.0  # shorter instances are dropped (specks, stubs, glimpses at the frame)
    # An instance whose two ends both lie at the image frame (`at_frame`) — a cable seen crossing a corner or a
    # strip of the view, neither tip in it — is kept only when this × min_length_px long: a stub with its tip
    # in view is something to grasp, a short glimpse of a course is not. A glimpse is short against the view
    # too: the limit is at most max_glimpse_share of the image's longer side (a close-up, whose cables cross
    # most of it).
    min_glimpse_factor: float = 1.5
    max_glimpse_share: float = 0.15
    spacing_px: float = 4.0  # output centreline point spacing
    spur_factor: float = 2.0  # spurs shorter than spur_factor·radius (+3 px) are pruned
    merge_factor: float = 2.5  # junctions closer than merge_factor·radius (+3 px) form one crossing
    bridge_factor: float = 12.0  # … closer than this·its own radius (+3 px): one if their ends pair at less cost
    max_pair_cost: float = 0.9  # an end pairing costlier than this leaves both ends free
    unpaired_cost: float = 0.45  # cost of leaving an end free at a cluster
    colour_weight: float = 0.5  # weight of the Lab colour difference in the pairing cost (with an image)
    # A path that reaches the image frame and turns back there, by more than frame_turn_deg within
    # frame_turn_arc_factor·radius of its length, is cut at the turn: what lies beyond the frame is not seen, so
    # the two stretches are two visible pieces (two cables that meet at the frame, or one that leaves the view and
    # comes back). No cable bends that sharply on its own (0 = no cut).
    frame_turn_deg: float = 90.0
    frame_turn_arc_factor: float = 6.0
    gap_factor: float = 5.0  # free ends closer than gap_factor·radius (+6 px) and aligned are bridged
    gap_max_angle_deg: float = 35.0
    # With an image: free ends up to this far apart that face each other (each tangent within
    # evidence_max_angle_deg of the line between them), of similar width and colour, are joined when the image
    # shows a cable between them — the smooth curve through both ends differs from the surface on both sides
    # along evidence_min_support of its length (a wire the segmenter saw only in pieces: pale insulation, a
    # stripe, a crossing's shadow).
    evidence_gap_px: float = 150.0
    evidence_max_angle_deg: float = 45.0
    evidence_min_support: float = 0.8
    evidence_max_colour: float = 60.0  # Lab distance of the two ends' colours (a two-tone wire shows either)
    # With an image: each path end walks on past the mask while the photo shows a cable there (`_walk_ends`).
    walk_max_px: float = 100.0
    walk_step_px: float = 3.0
    walk_contrast_factor: float = 1.5  # × min_contrast
    walk_min_points: int = 4  # a walk adds nothing unless this many of its points past the mask are hits
    walk_max_colour: float = 30.0  # Lab (L weighted 0.6) from the cable's colour at its end, for a point to count
    knot_spacing_px: float = 12.0  # the spline's knots are about this far apart along the cable (its smoothing)
    subpixel: bool = True  # re-centre each path between the mask's edges (`centre_on_mask`) before its fit
    half_res_min_radius_px: float = 3.0  # skeletonise at half resolution when cables are at least this thick
    max_mask_fraction: float = 0.5  # a mask covering more of the image than this is not a cable mask
    border_margin_px: float = 3.0  # a path running within this of the image border …
    max_border_share: float = 0.5  # … for more than this share of its length is a frame/edge artefact
    min_contrast: float = 10.0  # with an image: Lab distance (L weighted 0.6) of the centre from both sides …
    min_contrast_support: float = 0.5  # … that this share of a cable's length must reach (0 = no check)
    # With an image: an edge between two surfaces (a board's edge on the plate under it, a seam) is dark, differs
    # from both sides and passes the check above; it is dropped when it is this long, this straight (RMS px
    # from its line), and its two sides differ along all but this share of it (a cable lies on one surface).
    seam_min_length_px: float = 160.0
    seam_max_rms_px: float = 1.0
    seam_max_alike: float = 0.1  # (0 = no seam check)
    time_budget_ms: float = 500.0  # hard limit; past it, the result is a failure with a reason
    # The px above are for an image whose longer side is this many px (a 640×480 camera): a bigger mask is read
    # at this size (and the instances mapped back); on a smaller one the lengths min_length_px,
    # seam_min_length_px and knot_spacing_px scale down with its side. So the same view at another resolution
    # gives the same cables (0 = take every value as it is, at the mask's own size).
    reference_side_px: float = REFERENCE_SIDE_PX


class _Timeout(Exception):
    pass


def check_mask(mask: Any) -> str | None:
    """None if `mask` is a usable H×W mask (bool, or uint8 with foreground > 127), else a one-line reason."""
    if mask is None:
        return "no mask"
    if not isinstance(mask, np.ndarray):
        return f"mask is a {type(mask).__name__}, expected a numpy array"
    if mask.ndim == 3 and mask.shape[2] == 1:
        mask = mask[..., 0]
    if mask.ndim != 2:
        return f"mask has shape {mask.shape}, expected H×W"
    if mask.size == 0 or min(mask.shape) < 8:
        return f"mask is empty or too small ({mask.shape[1]}×{mask.shape[0]} px)"
    if mask.dtype not in (np.bool_, np.uint8):
        return f"mask dtype is {mask.dtype}, expected bool or uint8"
    return None


def _as_bool(mask: np.ndarray) -> np.ndarray:
    if mask.ndim == 3:
        mask = mask[..., 0]
    return mask > 127 if mask.dtype == np.uint8 else mask.astype(bool)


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


def _median_along(value: np.ndarray, lines: list[np.ndarray], positive: bool = False) -> np.ndarray:
    """Per polyline, the median of the image `value` at its points (rounded to pixels), all lines at once;
    `positive`: of its positive values only, where it has any (a cable's radius off the mask, where it was
    bridged or walked on along the photo, is no radius)."""
    h, w = value.shape[:2]
    sizes = np.array([len(pl) for pl in lines])
    line_of = np.repeat(np.arange(len(lines)), sizes)
    xy = np.clip(np.round(np.concatenate(lines)).astype(int), 0, [w - 1, h - 1])
    v = value[xy[:, 1], xy[:, 0]]
    v = v[np.lexsort((v, line_of))]  # sorted within each line
    first = np.cumsum(sizes) - sizes
    if positive:
        skip = np.bincount(line_of, weights=v <= 0, minlength=len(lines)).astype(int)
        skip[skip == sizes] = 0
        first, sizes = first + skip, sizes - skip
    return (v[first + (sizes - 1) // 2] + v[first + sizes // 2]) / 2.0


def _end_directions(lines: list[np.ndarray], at_start: list[bool] | np.ndarray, skip: float | np.ndarray,
                    window: float | np.ndarray) -> np.ndarray:
    """E×2 unit vectors pointing out of polylines at one end each, from the points `skip`…`skip+window` px inside.

    lines[e] (N_e×2, points ≥ 1 px apart) is read from its start or, where not at_start[e], from its end; skip
    and window are per end or shared. All ends are computed together (this runs for every segment end at
    every crossing, every path end and every gap candidate).
    """
    E = len(lines)
    skip = np.broadcast_to(np.asarray(skip, float), (E,))
    window = np.broadcast_to(np.asarray(window, float), (E,))
    n = np.array([len(pl) for pl in lines])
    k = np.minimum(np.ceil(skip + window).astype(int) + 2, n)  # points are ≥ 1 px apart: the rest is not needed
    K = max(2, int(k.max()))
    offsets = np.cumsum(n) - n
    j = np.minimum(np.arange(K)[None, :], k[:, None] - 1)  # past an end's k points: its last one again
    idx = offsets[:, None] + np.where(np.asarray(at_start, bool)[:, None], j, n[:, None] - 1 - j)
    p = np.concatenate(lines)[idx]  # E×K×2, each read outward-in
    dd = np.diff(p, axis=1)
    seg = np.hypot(dd[..., 0], dd[..., 1])
    s = np.cumsum(seg, axis=1)  # s[:, i]: arc length at p[:, i + 1]
    total = s[:, -1]
    a = np.minimum(skip, total * 0.3)
    b = np.minimum(a + window, total)

    def at(arc: np.ndarray) -> np.ndarray:  # the point at arc length `arc` along each end's points
        i = np.minimum((s < arc[:, None]).sum(axis=1), K - 2)
        rows = np.arange(E)
        frac = (arc - (s[rows, i] - seg[rows, i])) / np.maximum(seg[rows, i], 1e-12)
        return p[rows, i] + np.clip(frac, 0.0, 1.0)[:, None] * dd[rows, i]

    d = at(a) - at(b)
    nd = np.hypot(d[:, 0], d[:, 1])
    flat = nd < 1e-9
    if flat.any():  # a and b coincide: the chord of the points read
        d[flat] = p[flat, 0] - p[flat, -1]
        nd[flat] = np.hypot(d[flat, 0], d[flat, 1]) + 1e-12
    d = d / nd[:, None]
    d[total <= 1e-9] = (1.0, 0.0)
    return d


def _end_colours(rgb: np.ndarray, lines: list[np.ndarray], at_start: list[bool], length: np.ndarray) -> np.ndarray:
    """E×3 median Lab colours of the first `length` points (px ≥ 1 apart) of polylines at one end each.

    Only the sampled pixels are converted to Lab (the whole image would cost more than the rest of the stage).
    """
    h, w = rgb.shape[:2]
    n = np.array([len(pl) for pl in lines])
    k = np.minimum(np.maximum(2, length.astype(int)), n)
    K = int(k.max())
    offsets = np.cumsum(n) - n
    j = np.arange(K)[None, :]
    jj = np.minimum(j, k[:, None] - 1)
    idx = offsets[:, None] + np.where(np.asarray(at_start, bool)[:, None], jj, n[:, None] - 1 - jj)
    xy = np.clip(np.round(np.concatenate(lines)[idx]).astype(int), 0, [w - 1, h - 1])  # E×K×2
    px = np.ascontiguousarray(rgb[xy[..., 1], xy[..., 0]]).reshape(1, -1, 3)  # one row: OpenCV splits by rows
    lab = cv2.cvtColor(px, cv2.COLOR_RGB2LAB).reshape(len(lines), K, 3).astype(np.float32)
    lab[j.repeat(len(lines), axis=0) >= k[:, None]] = np.nan  # past an end's own points
    # The median of each end's k values: sorted (NaN last), the mean of the two middle ones (np.nanmedian, faster).
    lab.sort(axis=1)
    rows = np.arange(len(lines))
    return (lab[rows, (k - 1) // 2] + lab[rows, k // 2]) / 2.0


def _best_pairing(cost: np.ndarray, unpaired: float, max_cost: float, deadline: float) -> list[tuple[int, int]]:
    """Pairs of ends minimising Σ pair cost + `unpaired`·(#free ends); exhaustive for ≤ 8 ends, else greedy."""
    n = cost.shape[0]
    if n <= 8:
        best: tuple[float, list] = (float("inf"), [])

        def rec(free: list[int], acc: float, pairs: list) -> None:
            nonlocal best
            if time.perf_counter() > deadline:
                raise _Timeout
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


def _extend_to_mask_edges(p: np.ndarray, d: np.ndarray, m: np.ndarray, max_len: np.ndarray) -> np.ndarray:
    """From each point p[i] (k×2) march along unit d[i] in 0.5 px steps while inside mask m, up to max_len[i]
    px; the last inside point of each (p[i] itself when the first step is outside). All ends at once."""
    h, w = m.shape
    n_steps = np.ceil(2.0 * np.asarray(max_len, np.float64) - 1e-9).astype(np.int64)  # steps 0.5 … max_len
    steps = np.arange(1, max(1, int(n_steps.max(initial=1))) + 1) * 0.5
    q = p[:, None, :] + d[:, None, :] * steps[None, :, None]
    xi, yi = np.rint(q[..., 0]).astype(np.int64), np.rint(q[..., 1]).astype(np.int64)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h) & (np.arange(len(steps))[None] < n_steps[:, None])
    inside[inside] = m[yi[inside], xi[inside]]
    n_in = np.where(inside.all(axis=1), inside.shape[1], np.argmin(inside, axis=1))  # steps before the first out
    k = np.arange(len(p))
    return np.where((n_in > 0)[:, None], q[k, np.maximum(n_in - 1, 0)], p)


def centre_on_mask(points: np.ndarray, tangents: np.ndarray, m: np.ndarray, radius: float | np.ndarray,
                   step: float = 0.25, keep: np.ndarray | None = None,
                   widths: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Points moved along their normals to the midpoint of the mask's two edges, to a fraction of a pixel.

    m: H×W mask, bool or float32 in [0, 1]. radius: the cable's radius (px), one for all points or one per
    point (several cables at once). keep: points that keep their place (default: the first and the last).
    widths: also return, per point, the distance between the two edges (px; NaN where the point was not
    centred) — a band k px wide measures k, where its distance transform reads (k + 1) / 2 at the middle.

    The edges are where the bilinearly interpolated mask crosses 0.5 on the normal line, within radius + 3 px;
    the skeleton, by contrast, lies on the pixel grid and leans toward the rounder side of a curved band. A
    point keeps its place when it is off the mask, when no edge lies within reach (wider than a cable there: a
    crossing, cables touching) or when the section is wider than 2·radius + 2 px.
    """
    if m.dtype != np.float32:
        m = m.astype(np.float32)  # (a uint8 remap is not exact enough: 0.70 instead of 0.46 px on sim wires)
    n = len(points)
    radius = np.broadcast_to(np.asarray(radius, np.float64), (n,))
    reach = radius + 3.0
    nrm = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)
    half = int(np.ceil(float(reach.max()) / step))
    offs = step * np.arange(-half, half + 1, dtype=np.float64)  # offs[half] = 0: the point itself
    # The sample grid per coordinate (one N×M array each: a broadcast over an N×M×2 array is ~10× slower).
    map_x = (points[:, :1] + offs[None, :] * nrm[:, :1]).astype(np.float32)
    map_y = (points[:, 1:] + offs[None, :] * nrm[:, 1:]).astype(np.float32)
    v = cv2.remap(m, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    c = half
    outside = v < 0.5
    # lo: the last outside sample before the centre; hi: the first outside sample after it (within reach).
    left = outside[:, :c][:, ::-1]
    right = outside[:, c + 1:]
    lo = c - 1 - left.argmax(axis=1)
    hi = c + 1 + right.argmax(axis=1)
    has_lo = left.any(axis=1) & (offs[np.maximum(lo, 0)] >= -reach - 1e-9)
    has_hi = right.any(axis=1) & (offs[np.minimum(hi, len(offs) - 1)] <= reach + 1e-9)
    rows = np.arange(n)
    lo_c, hi_c = np.clip(lo, 0, len(offs) - 2), np.clip(hi, 1, len(offs) - 1)
    v_lo, v_lo1 = v[rows, lo_c], v[rows, lo_c + 1]
    v_hi, v_hi1 = v[rows, hi_c], v[rows, hi_c - 1]
    a = offs[lo_c] + (0.5 - v_lo) / np.maximum(v_lo1 - v_lo, 1e-6) * step
    b = offs[hi_c - 1] + (v_hi1 - 0.5) / np.maximum(v_hi1 - v_hi, 1e-6) * step
    ok = ~outside[:, c] & has_lo & has_hi & (b - a <= 2 * radius + 2)
    if keep is None:
        ok[[0, -1]] = False
    else:
        ok &= ~keep
    out = points.copy()
    out[ok] += (0.5 * (a + b))[ok, None] * nrm[ok]
    if widths:
        return out, np.where(ok, b - a, np.nan)
    return out


def centre_on_image(instance: CableInstance, rgb: np.ndarray, reach_px: float = 1.5, window_px: float = 6.0,
                    margin_px: float = 1.0, params: DloParams | None = None) -> CableInstance:
    """The instance re-centred on the photo itself, to a fraction of a pixel: for 3D, where it counts.

    A segmenter's mask is a noisy copy of the cable's outline (its edge pixels are where blur, noise and JPEG
    put them), so a centreline centred on the mask wanders by 0.3–0.5 px, and between two views 0.5 px is
    2–3 mm of depth at 0.3 m. The photo's profile across a cable is mirror-symmetric about the cable's axis
    (cable between two stretches of surface): at points every 2 px along the spline, the colour (or grey level)
    is sampled along the normal (bilinear, every ¼ px, lightly blurred) and each point is moved to the shift
    (within `reach_px`, plus a fraction of a sample) at which the profile out to one radius + `margin_px` on
    either side best matches its mirror image: the summed squared difference, averaged over the neighbours
    within `window_px` along the cable, its minimum found to a fraction of a sample. The spline is then refitted
    as the instance stage fits it. On the bench's renders (procedural backgrounds, blur, noise, JPEG) and the
    MuJoCo cell's frames this brought the classical pipeline's centreline from 0.41 / 0.44 px RMS to 0.27 /
    0.28 px of the true projected wire, before that pipeline centred on its full-resolution borders
    (docs/perception.md, "3D shape"). A lopsided surround (a shadow along one
    side, a cable lying alongside) pulls the centre toward it by at most `reach_px`.
    """
    p = params or DloParams()
    n = max(int(round(instance.length_px / 2.0)) + 1, 2)
    pts = instance.sample(n)
    if len(pts) < 3:
        return instance
    t = np.gradient(pts, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    step = 0.25
    ks = int(round(reach_px / step))
    kh = int(round((max(instance.radius_px, 1.0) + margin_px) / step))
    offs = step * np.arange(-(ks + kh), ks + kh + 1)
    c = ks + kh
    map_x = pts[:, :1] + offs[None] * nrm[:, :1]
    map_y = pts[:, 1:] + offs[None] * nrm[:, 1:]
    # Only the photo around the cable is blurred (the window the profiles reach, and the blur's own reach).
    h, w = rgb.shape[:2]
    x0, y0 = (max(int(np.floor(v.min())) - 3, 0) for v in (map_x, map_y))
    x1, y1 = min(int(np.ceil(map_x.max())) + 4, w), min(int(np.ceil(map_y.max())) + 4, h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return instance  # off the photo
    img = cv2.GaussianBlur(np.ascontiguousarray(rgb[y0:y1, x0:x1], dtype=np.float32), (0, 0), 0.7)
    prof = cv2.remap(img, (map_x - x0).astype(np.float32), (map_y - y0).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(len(pts), len(offs), -1)  # N×M×channels
    shifts = np.arange(-ks, ks + 1)
    cost = np.empty((len(pts), len(shifts)))
    for i, s in enumerate(shifts):
        a = prof[:, c + s - kh:c + s + kh + 1]
        cost[:, i] = ((a - a[:, ::-1]) ** 2).sum(axis=(1, 2))
    k = max(int(round(window_px / 2.0)), 1)
    if k > 1:  # the mean over the neighbours along the cable (ends: over those there are)
        box = np.ones(k)
        cost = np.apply_along_axis(np.convolve, 0, cost, box, "same") / np.convolve(np.ones(len(pts)), box,
                                                                                     "same")[:, None]
    rows = np.arange(len(pts))
    best = np.argmin(cost, axis=1)
    j = np.clip(best, 1, len(shifts) - 2)
    lo, mid, hi = cost[rows, j - 1], cost[rows, j], cost[rows, j + 1]
    den = lo - 2 * mid + hi
    sub = np.where(den > 1e-9, 0.5 * (lo - hi) / np.maximum(den, 1e-9), 0.0)
    shift = (shifts[j] + np.clip(sub, -1.0, 1.0)) * step
    shift[cost[rows, best] >= cost[:, ks] * (1 - 1e-6)] = 0.0  # no better match than where it is (an even surface)
    moved = pts + shift[:, None] * nrm
    out, tck, length = fit_spline(moved, p.spacing_px, p.knot_spacing_px)
    if tck is None or len(out) < 2:
        return instance
    return CableInstance(points=out, radius_px=instance.radius_px, tck=tck, length_px=length)


FRAME_MARGIN = 0.02  # a cable end within this share of the image's longer side of its border is at the frame


def at_frame(points: np.ndarray, shape: tuple[int, int], margin: float = FRAME_MARGIN) -> np.ndarray:
    """Per point (N×2 px), whether it lies at the image frame: within `margin` × the longer side of the border.
    A cable end there is where the view stops, not (or not only) where the cable does."""
    h, w = shape[:2]
    return _near_border(np.asarray(points, float), w, h, margin * max(h, w))


def trim_at_frame(instance: CableInstance, shape: tuple[int, int], trim_px: float, margin: float = FRAME_MARGIN,
                  params: DloParams | None = None) -> CableInstance:
    """The instance without its last `trim_px` px at each end that lies at the image frame (`at_frame`), the
    spline refitted.

    Such an end is where the view stops, not where the cable does: its last px hold the mask's cut by the frame
    and the instance stage's treatment of an end (re-grown along the tangent), not the cable's course. For 3D
    from several views this matters: each view's frame cuts the cable at another point, and those last px
    triangulated put the model's end off the wire (`scan_cable`: up to 17 mm on a MuJoCo cell). An instance
    left shorter than 4 × `trim_px` is returned as it is.
    """
    if trim_px <= 0:
        return instance
    p = params or DloParams()
    n = max(int(round(instance.length_px)) + 1, 2)
    pts = instance.sample(np.linspace(0.0, 1.0, n))
    s = arc_length(pts)
    cut = at_frame(pts[[0, -1]], shape, margin)
    if not cut.any() or s[-1] < 4 * trim_px:
        return instance
    keep = np.ones(len(pts), bool)
    if cut[0]:
        keep &= s >= trim_px
    if cut[1]:
        keep &= s <= s[-1] - trim_px
    out, tck, length = fit_spline(pts[keep], p.spacing_px, p.knot_spacing_px)
    if tck is None or len(out) < 2:
        return instance
    return CableInstance(points=out, radius_px=instance.radius_px, tck=tck, length_px=length)


def extract_instances(mask: np.ndarray, rgb: np.ndarray | None = None, params: DloParams | None = None,
                      fine_mask: np.ndarray | None = None) -> DloResult:
    """Cable instances of a binary mask (H×W bool, or uint8 0/255); `rgb` (H×W×3 uint8) helps at crossings.

    fine_mask: the same foreground with truer borders (`SegmentationResult.fine_mask`, the mask's size): the
    centreline is centred between its edges, while the cables' graph, widths and checks are read from `mask`.

    Returns a DloResult whose instances are sorted by length (longest first); points are px (x, y) at the
    mask's resolution. A mask bigger than the reference view (`DloParams.reference_side_px`) is read at that
    view's size and the instances are mapped back to it. elapsed_ms["instances"] is this function's time.
    """
    p = params or DloParams()
    build_lab_tables()
    t0 = time.perf_counter()
    deadline = t0 + p.time_budget_ms / 1e3
    reason = check_mask(mask)
    if reason:
        return DloResult.failure(reason)
    m = _as_bool(mask)
    h, w = m.shape
    # An image that cannot be read beside this mask (another size, not 8-bit RGB) is left out, here, once.
    if not (isinstance(rgb, np.ndarray) and rgb.shape == (h, w, 3) and rgb.dtype == np.uint8):
        rgb = None
    fine = None
    if fine_mask is not None:
        reason = check_mask(fine_mask)
        if reason is None and fine_mask.shape[:2] != (h, w):
            reason = f"is {fine_mask.shape[1]}×{fine_mask.shape[0]} px, the mask {w}×{h}"
        if reason:
            return DloResult.failure(f"fine mask: {reason}")
        fine = _as_bool(fine_mask)
    if p.reference_side_px > 0 and max(h, w) > p.reference_side_px:
        return _extract_downscaled(m, rgb, p, t0, fine)
    if p.reference_side_px > 0 and max(h, w) != p.reference_side_px:
        k = max(h, w) / p.reference_side_px
        p = replace(p, min_length_px=p.min_length_px * k, seam_min_length_px=p.seam_min_length_px * k,
                    knot_spacing_px=p.knot_spacing_px * k, evidence_gap_px=p.evidence_gap_px * k,
                    walk_max_px=p.walk_max_px * k)
    frac = np.count_nonzero(m) / m.size
    if frac == 0.0:
        return DloResult.failure("no cable in the image (the mask is empty)")
    if frac > p.max_mask_fraction:
        return DloResult.failure(f"mask covers {frac:.0%} of the image: not a cable mask (check the segmentation)")
    try:
        result = _extract(m, rgb, p, deadline, fine)
    except _Timeout:
        return DloResult.failure(f"cable graph search exceeded its {p.time_budget_ms:.0f} ms budget (mask too noisy)")
    ms = (time.perf_counter() - t0) * 1e3
    result.elapsed_ms = {"instances": ms}
    return result


def _extract_downscaled(m: np.ndarray, rgb: np.ndarray | None, p: DloParams, t0: float,
                        fine: np.ndarray | None = None) -> DloResult:
    """`extract_instances` of a mask larger than the reference view: run at the reference size (area-averaged,
    so a cable keeps its centre), the instances mapped back to the mask's pixels. Every px constant of the
    stage (pin holes filled, spur and gap allowances, the centring window) then means what it means on a
    640×480 view, and a 12-Mpx photo costs what a VGA one does."""
    h, w = m.shape
    s = p.reference_side_px / max(h, w)
    sw, sh = max(8, int(round(w * s))), max(8, int(round(h * s)))
    small = cv2.resize(m.astype(np.uint8) * np.uint8(255), (sw, sh), interpolation=cv2.INTER_AREA) > 127
    rgb_small = cv2.resize(rgb, (sw, sh), interpolation=cv2.INTER_AREA) if rgb is not None else None
    fine_small = None if fine is None else cv2.resize(
        fine.astype(np.uint8) * np.uint8(255), (sw, sh), interpolation=cv2.INTER_AREA) > 127
    res = extract_instances(small, rgb_small, replace(p, time_budget_ms=max(
        1.0, p.time_budget_ms - (time.perf_counter() - t0) * 1e3)), fine_small)
    _scale_instances(res.instances, w / sw, h / sh)
    res.elapsed_ms = {"instances": (time.perf_counter() - t0) * 1e3}
    return res


def _scale_instances(instances: list[CableInstance], fx: float, fy: float) -> None:
    """Map instances found in an image resized by 1/fx, 1/fy back to the image's own px (in place)."""
    scale = np.array([fx, fy])
    offset = scale / 2.0 - 0.5  # pixel centres: x_full + 0.5 = (x_small + 0.5)·fx
    for inst in instances:
        inst.points = inst.points * scale + offset
        inst.radius_px *= (fx + fy) / 2.0
        inst.length_px *= (fx + fy) / 2.0
        if inst.tck is not None:  # B-spline coefficients map affinely with the curve (partition of unity)
            t, (cx, cy), k = inst.tck
            inst.tck = (t, [np.asarray(cx) * fx + offset[0], np.asarray(cy) * fy + offset[1]], k)


def _extract(m: np.ndarray, rgb: np.ndarray | None, p: DloParams, deadline: float,
             fine: np.ndarray | None = None) -> DloResult:
    """The stages of the module docstring, 1–6, on a checked mask of the reference view's scale (`fine`: the
    mask whose edges the paths are centred between; default `m`)."""
    h, w = m.shape
    m255 = m.astype(np.uint8) * np.uint8(255)  # for the distance transform, the skeleton and the result
    dt = cv2.distanceTransform(m255, cv2.DIST_L2, 5)
    radius_est = 2.0 * float(dt.sum()) / max(1, np.count_nonzero(m))
    half = radius_est >= p.half_res_min_radius_px and min(h, w) >= 64
    segs = _segments(m, m255, dt, half, deadline)
    if isinstance(segs, str):
        return DloResult.failure(segs)
    clusters = _prune_and_cluster(segs, p)
    cost = _PairingCost(segs, clusters, rgb, p, deadline)
    _merge_shallow_crossings(segs, clusters, cost, p)
    partner, crossings = _pair_ends(clusters, cost, deadline)
    polylines = _chain(segs, clusters.alive, partner)

    # The radius is read off `dt_r`: a half-resolution skeleton of a band an odd number of px wide lies 1.5 px
    # off its middle, where the distance transform reads 1.5 px short; its largest value within 2 px is the
    # radius (along a cable it is flat, so this adds nothing at the middle).
    dt_r = cv2.dilate(dt, np.ones((5, 5), np.uint8)) if half else dt
    polylines = _cut_at_frame_turns(polylines, m, dt_r, p)
    polylines, ends = _bridge_gaps(polylines, dt, dt_r, p, deadline)
    walked = [0.0] * len(polylines)  # px each path gained by walking on past the mask
    if rgb is not None:
        polylines, walked = _follow_the_photo(polylines, ends, rgb, m, dt_r, p, deadline)
    paths_r, walked = _trim_and_regrow(polylines, walked, m, dt_r, p, deadline)
    edge_r: list[float | None] = [None] * len(paths_r)
    if p.subpixel:
        paths_r, edge_r = _centre_paths(paths_r, (m if fine is None else fine).astype(np.float32))
    instances = _cable_instances(paths_r, walked, rgb, p, (h, w), edge_r)
    if not instances:
        return DloResult.failure("no cable in the image (no centreline longer than "
                                 f"{p.min_length_px:.0f} px)", mask=m255)
    return DloResult(ok=True, instances=instances, mask=m255, crossings=crossings)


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
        raise _Timeout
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
            raise _Timeout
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
        dirs = _end_directions(lines, at_start, skip=r_end, window=np.maximum(8.0, 3.0 * r_end))
        self.direction = {(s_i, side): d for (_, s_i, side), d in zip(crossing_ends, dirs)}
        if rgb is not None:
            cols = _end_colours(rgb, lines, at_start, np.maximum(8.0, 4 * r_end))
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
            raise _Timeout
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


def _follow_the_photo(polylines: list[np.ndarray], known: tuple, rgb: np.ndarray, m: np.ndarray,
                      dt_r: np.ndarray, p: DloParams, deadline: float) -> tuple[list[np.ndarray], list[float]]:
    """Gaps the photo shows a cable across are bridged; then every end walks on along what the photo still
    shows, and the ends that walked up to another piece are bridged to it. known: the paths' `_path_ends`.
    Returns the paths and the px each gained by walking past the mask."""
    walked = [0.0] * len(polylines)
    if p.evidence_gap_px > 0:
        polylines, known, _ = _bridge_by_evidence(polylines, rgb, dt_r, p, deadline, known)
        walked = [0.0] * len(polylines)
    if p.walk_max_px > 0 and polylines:
        before = known
        polylines, known, walked = _walk_ends(polylines, rgb, m, p, deadline, before)
        moved = np.abs(known[0] - before[0]).sum(axis=1) > 0
        if p.evidence_gap_px > 0 and moved.any():
            polylines, _, walked = _bridge_by_evidence(polylines, rgb, dt_r, p, deadline, known,
                                                       fresh=known[0][moved], walked=walked)
    return polylines, walked


def _trim_and_regrow(polylines: list[np.ndarray], walked: list[float], m: np.ndarray, dt_r: np.ndarray,
                     p: DloParams, deadline: float) -> tuple[list[tuple[np.ndarray, float]], list[float]]:
    """The end of stage 5: each path's radius, its ends trimmed and re-grown to the mask's edge. Returns
    (points, radius) per path long enough to keep, and the px each of those walked past the mask."""
    arcs = [arc_length(pts) for pts in polylines]
    # far too short even after re-growing its ends: not worth a spline
    keep = [s_arc[-1] >= 0.5 * p.min_length_px for s_arc in arcs]
    cands = [(pts, s_arc) for pts, s_arc, k in zip(polylines, arcs, keep) if k]
    cand_walked = [wk for wk, k in zip(walked, keep) if k]  # a walk does not make a stub long enough
    if not cands:
        return [], cand_walked
    # The radius: `dt_r` along each path every 1 px (at the raw points, half-resolution skeleton pixels map onto
    # pixel corners, and rounding them would favour one side); the centring, whose reach the radius sets, then
    # finds both edges. Where it lies on the mask: a path more than half of which was bridged or walked on
    # along the photo would have a radius of 0 (and the contrast check would then take its sides for the
    # cable itself).
    q, sizes = resample_polylines([pts for pts, _ in cands], 1.0)
    radii = _median_along(dt_r, np.split(q, np.cumsum(sizes)[:-1]), positive=True).tolist()
    paths_r: list[tuple[np.ndarray, float]] = []
    for (pts, s_arc), r in zip(cands, radii):
        if time.perf_counter() > deadline:
            raise _Timeout
        length = float(s_arc[-1])
        # The skeleton's last ~radius bends toward a corner of a square-cut end: cut it off, then re-grow the
        # end straight along the direction of the part before it, up to where the mask ends (a straight
        # segment to the new end point; the centring and the fit resample it).
        trim = min(r, 0.15 * length)
        if trim >= 1.0 and length > 2 * trim + 4:
            cut = np.array([trim, length - trim])
            ends = np.stack([np.interp(cut, s_arc, pts[:, 0]), np.interp(cut, s_arc, pts[:, 1])], axis=1)
            pts = np.concatenate([ends[:1], pts[(s_arc > trim) & (s_arc < length - trim)], ends[1:]])
        paths_r.append((pts, r))
    radii = np.array([r for _, r in paths_r])
    dirs = _end_directions([pts for pts, _ in paths_r for _ in (0, 1)], [True, False] * len(paths_r), skip=0.0,
                           window=np.repeat(np.maximum(8.0, 4 * radii), 2))
    ends = np.array([e for pts, _ in paths_r for e in (pts[0], pts[-1])])
    tips = _extend_to_mask_edges(ends, np.asarray(dirs), m, np.repeat(4 * radii + 3, 2))
    grown = np.linalg.norm(tips - ends, axis=1) > 0.25
    for i, (pts, r) in enumerate(paths_r):
        head = [tips[2 * i][None]] if grown[2 * i] else []
        tail = [tips[2 * i + 1][None]] if grown[2 * i + 1] else []
        if head or tail:
            paths_r[i] = (np.concatenate(head + [pts] + tail), r)
    return paths_r, cand_walked


def _cable_instances(paths_r: list[tuple[np.ndarray, float]], walked: list[float], rgb: np.ndarray | None,
                     p: DloParams, shape: tuple[int, int], edge_r: list[float | None]) -> list[CableInstance]:
    """Stage 6's fit and filter: a spline each; what is too short, runs along the frame or (with an image)
    differs from the surface on at most one side is dropped. Longest first. Each instance reports its radius
    between the mask's edges (`edge_r`) where it was measured there: the checks are set in radii of the
    distance transform (half a px more on a pixel-exact band), and keep reading that one."""
    h, w = shape
    glimpse = min(p.min_glimpse_factor * p.min_length_px, p.max_glimpse_share * max(h, w))
    instances, reported = [], []
    fits = fit_splines([pts for pts, _ in paths_r], p.spacing_px, p.knot_spacing_px)
    for (pts, r), (out, tck, length), wk, er in zip(paths_r, fits, walked, edge_r):
        if length - wk < p.min_length_px or len(out) < 2:
            continue
        if _border_share(out, w, h, p.border_margin_px) > p.max_border_share:
            continue  # runs along the frame: an edge or vignetting, not a cable
        if length - wk < glimpse and at_frame(out[[0, -1]], shape).all():
            continue  # a short glimpse of a cable that crosses the view: neither tip in it
        instances.append(CableInstance(points=out, radius_px=r, tck=tck, length_px=length))
        reported.append(r if er is None else er)
    if rgb is not None and instances and (p.min_contrast_support > 0 or p.seam_max_alike > 0):
        # Differs from the surface on at most one side: an edge, a seam or a shadow, not a cable. Either check
        # can be off on its own (its parameter 0).
        support, alike = contrast_support(instances, rgb, p.min_contrast)
        kept = [k for k, (inst, sup, same) in enumerate(zip(instances, support, alike))
                if sup >= p.min_contrast_support and not (same < p.seam_max_alike
                                                          and inst.length_px >= p.seam_min_length_px
                                                          and _straightness_px(inst.points) < p.seam_max_rms_px)]
        instances, reported = [instances[k] for k in kept], [reported[k] for k in kept]
    for inst, r in zip(instances, reported):
        inst.radius_px = r
    instances.sort(key=lambda c: -c.length_px)
    return instances


def _straightness_px(points: np.ndarray) -> float:
    """RMS distance in px of a polyline's points from their principal line."""
    c = points - points.mean(axis=0)
    return float(np.linalg.svd(c, compute_uv=False)[-1] / np.sqrt(len(points)))


def _near_border(points: np.ndarray, w: int, h: int, margin: float) -> np.ndarray:
    """Per point (N×2 px), whether it lies within `margin` px of the image border."""
    x, y = points[:, 0], points[:, 1]
    return (x < margin) | (x > w - 1 - margin) | (y < margin) | (y > h - 1 - margin)


def _border_share(points: np.ndarray, w: int, h: int, margin: float) -> float:
    """Share of a polyline's points within `margin` px of the image border."""
    return float(_near_border(points, w, h, margin).mean())


def _centre_paths(paths_r: list[tuple[np.ndarray, float]],
                  m: np.ndarray) -> tuple[list[tuple[np.ndarray, float]], list[float | None]]:
    """Every path (points every 1 px, radius) re-centred between the mask's edges every 3 px (`centre_on_mask`),
    all paths in one call; paths shorter than 8 px are left as they are. Also, per path, half the median
    distance between the edges where it was centred: its radius on `m` (None where fewer than 3 sections were
    measured: a path bridged or walked on along the photo is measured where it lies on the mask)."""
    todo = [i for i, (pts, _) in enumerate(paths_r) if len(pts) >= 8]
    edge_r: list[float | None] = [None] * len(paths_r)
    if not todo:
        return paths_r, edge_r
    q, sizes = resample_polylines([paths_r[i][0] for i in todo], 3.0)
    bounds = np.cumsum(sizes)
    first = np.repeat(bounds - sizes, sizes)
    k = np.arange(len(q))
    t = q[np.minimum(k + 2, np.repeat(bounds - 1, sizes))] - q[np.maximum(k - 2, first)]  # within each path
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    rs = np.repeat([max(paths_r[i][1], 1.0) for i in todo], sizes)
    keep = np.zeros(len(q), bool)
    keep[bounds - 1] = True  # each path's two ends keep their place
    keep[bounds - sizes] = True
    centred, width = centre_on_mask(q, t, m, rs, keep=keep, widths=True)
    out = list(paths_r)
    for i, q, wd in zip(todo, np.split(centred, bounds[:-1]), np.split(width, bounds[:-1])):
        wd = wd[np.isfinite(wd)]
        if len(wd) >= 3:
            edge_r[i] = 0.5 * float(np.median(wd))
        # An end point keeps its place along the cable (where the mask ends) but not its sideways offset, which
        # is the skeleton's: it moves onto the line of the centred points next to it (else the spline's last
        # knot interval bends toward it).
        for e, nb in ((0, slice(1, 5)), (-1, slice(-5, -1))):
            inner = q[nb]
            if len(inner) >= 2:
                t = inner[-1] - inner[0]
                t /= max(float(np.linalg.norm(t)), 1e-9)
                base = inner[0] if e == 0 else inner[-1]
                q[e] = base + float((q[e] - base) @ t) * t
        out[i] = (q, paths_r[i][1])
    return out, edge_r


def contrast_support(instances: list[CableInstance], rgb: np.ndarray, min_contrast: float,
                     gap_px: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    """Per cable, (the share of its length whose centre colour differs from the surface on *both* sides, the
    share where its two sides are alike — within `min_contrast` of each other).

    At the instances' points (every `spacing_px` along the spline), the (3×3-averaged) colour on the
    centreline — or, where that does not differ, the nearer to the sides of the colours half a radius to either
    side of it (the flanks of a highlight along the middle) — is compared in Lab (L weighted 0.6, so that
    shading counts less than hue) with the colours one radius + `gap_px` to the left and to the right; a point
    supports the cable when that colour is farther than `min_contrast` from every mix of the two side colours.
    A cable lying on a surface differs from it on both sides; a step edge (a table or a sheet of paper ending)
    or a shadow's border is one side, the other, or a blend of the two across the blurred transition. All
    cables are sampled at once.
    """
    c = np.concatenate([inst.points for inst in instances])
    sizes = np.array([len(inst.points) for inst in instances])
    start = np.repeat(np.cumsum(sizes) - sizes, sizes)
    idx = np.arange(len(c))
    # Tangents by central differences within each cable (one-sided at its ends).
    t = c[np.minimum(idx + 1, start + np.repeat(sizes, sizes) - 1)] - c[np.maximum(idx - 1, start)]
    t = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    radius = np.repeat([inst.radius_px for inst in instances], sizes)
    off = radius + gap_px
    d, alike, _ = _side_contrast(rgb, c, nrm, off, min_contrast)
    # A glossy cable's highlight runs along its middle and can be the surface's colour (a white streak on a
    # white table): where the centre does not differ, the cable's colour on both flanks of the streak, half a
    # radius to either side, does.
    weak = np.flatnonzero(d <= min_contrast)
    if len(weak):
        both = np.concatenate([weak, weak])  # both flanks in one sampling
        half = radius[weak] / 2
        flanks = _side_contrast(rgb, c[both], nrm[both], off[both], min_contrast,
                                shift=np.concatenate([half, -half]))[0]
        d[weak] = np.maximum(d[weak], np.minimum(flanks[:len(weak)], flanks[len(weak):]))
    first = np.cumsum(sizes) - sizes
    return (np.add.reduceat((d > min_contrast).astype(np.float64), first) / sizes,
            np.add.reduceat(alike.astype(np.float64), first) / sizes)


def _side_contrast(rgb: np.ndarray, centre: np.ndarray, normal: np.ndarray, off: np.ndarray,
                   min_contrast: float, shift: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At points (N×2 px) with unit normals, the Lab distance (L weighted 0.6) of the 3×3-averaged colour at the
    point from the segment between the colours `off` px to its left and right, whether those two are alike
    (within `min_contrast`), and the point's own (weighted) Lab colour. The distance is the one from both sides
    when they are alike, ≈ 0 across a blurred step edge, whose middle is a mix of the two sides. `shift` (px
    along the normal, per point) moves where the point's own colour is read, not its sides. Only the sampled
    pixels are filtered and converted."""
    h, w = rgb.shape[:2]
    n = len(centre)
    own = centre if shift is None else centre + normal * shift[:, None]
    pts = np.concatenate([own, centre + normal * off[:, None], centre - normal * off[:, None]])
    xy = np.clip(np.round(pts).astype(int), 1, [w - 2, h - 2])
    flat = np.ascontiguousarray(rgb).reshape(-1, 3)
    lin = xy[:, 1] * w + xy[:, 0]
    acc = flat.take(lin - w - 1, axis=0).astype(np.uint16)  # the 3×3 sum, from flat indices (the fastest way)
    for o in (-w, -w + 1, -1, 0, 1, w - 1, w, w + 1):
        acc += flat.take(lin + o, axis=0)
    px = (acc / np.float32(9.0)).astype(np.uint8)[None]  # one row: OpenCV splits a conversion by rows
    lab = cv2.cvtColor(px, cv2.COLOR_RGB2LAB)[0].astype(np.float32) * LAB_WEIGHTS
    c, left, right = lab[:n], lab[n:2 * n], lab[2 * n:]
    lr = right - left
    u = np.clip(((c - left) * lr).sum(axis=1) / np.maximum((lr * lr).sum(axis=1), 1e-6), 0.0, 1.0)
    return np.linalg.norm(c - (left + u[:, None] * lr), axis=1), np.linalg.norm(lr, axis=1) <= min_contrast, c


def _empty_length(a: np.ndarray, b: np.ndarray, dt: np.ndarray) -> float:
    """Length in px of the straight segment a→b that lies on background (distance transform 0)."""
    dist = float(np.linalg.norm(b - a))
    n = max(2, int(np.ceil(dist)) + 1)
    xy = np.round(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)).astype(int)
    xy = np.clip(xy, 0, [dt.shape[1] - 1, dt.shape[0] - 1])
    return dist * float(np.count_nonzero(dt[xy[:, 1], xy[:, 0]] <= 0)) / n


def _border_gaps(points: np.ndarray, w: int, h: int) -> np.ndarray:
    """N×4: each point's (x, y px) distance to the image's left, right, top and bottom edge (pixel edges)."""
    x, y = points[:, 0], points[:, 1]
    return np.stack([x + 0.5, w - 0.5 - x, y + 0.5, h - 0.5 - y], axis=1)


def _reaches_frame(point: np.ndarray, m: np.ndarray, within: float) -> bool:
    """Whether the image border nearest to `point` (x, y px) is at most `within` px away and the mask holds
    every px on the way there (the band runs on into the frame)."""
    h, w = m.shape
    x, y = float(point[0]), float(point[1])
    gaps = _border_gaps(np.array([[x, y]]), w, h)[0]
    side = int(np.argmin(gaps))
    if gaps[side] > within:
        return False
    t = np.arange(0.0, gaps[side] + 1.0)
    step = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))[side]
    xs = np.clip(np.round(x + step[0] * t).astype(int), 0, w - 1)
    ys = np.clip(np.round(y + step[1] * t).astype(int), 0, h - 1)
    return bool(m[ys, xs].all())


def _cut_at_frame_turns(polylines: list[np.ndarray], m: np.ndarray, dt_r: np.ndarray,
                        p: DloParams) -> list[np.ndarray]:
    """Each path cut where it turns back at the image frame (`DloParams.frame_turn_deg`): where its heading
    `frame_turn_arc_factor`·radius / 2 before a point and as far after it (each over a chord of 2 radii; at
    least 12 / 4 px) differ by more than that angle and both of those points lie a radius farther from the
    frame than it (the path turns back into the view, not to run along the frame), at the sharpest point of
    each such run, if the mask `m` runs on from that point to the nearest border, no farther than a pruned
    spur and a radius (`spur_factor` + 1 radii, + 3 px): two bands that meet at the frame merge into one some
    px inside it, and the stub of skeleton from there to the frame is pruned as a spur. All paths at once; a
    cut path's pieces are its points resampled every 1 px (sharing the cut point), the others are returned as
    they are."""
    if p.frame_turn_deg <= 0 or not polylines:
        return polylines
    h, w = m.shape
    # Each path's radius: the mean of the distance transform where it is positive (a rough one is enough here).
    pts = np.concatenate(polylines)
    of = np.repeat(np.arange(len(polylines)), [len(pl) for pl in polylines])
    xy = np.clip(np.round(pts).astype(int), 0, [w - 1, h - 1])
    v = dt_r[xy[:, 1], xy[:, 0]]
    r = np.maximum(np.bincount(of, weights=v, minlength=len(polylines))
                   / np.maximum(np.bincount(of, weights=v > 0, minlength=len(polylines)), 1), 1.0)
    # Only points that near the frame can be cut points (below): the turn is measured there alone, on the paths
    # that have such points, resampled every 1 px.
    reach = (p.spur_factor + 1.0) * r + 3.0
    near = np.unique(of[_border_gaps(pts, w, h).min(axis=1) <= reach[of] + 1.0])
    if not len(near):
        return polylines
    q, sizes = resample_polylines([polylines[i] for i in near], 1.0)
    path_of = np.repeat(near, sizes)
    gap = _border_gaps(q, w, h).min(axis=1)
    k = np.flatnonzero(gap <= reach[path_of])
    bounds = np.cumsum(sizes)
    first, last = np.repeat(bounds - sizes, sizes)[k], np.repeat(bounds - 1, sizes)[k]
    half_chord = np.maximum(2, np.round(r)).astype(int)[path_of[k]]
    half_arc = np.maximum(6, np.round(0.5 * p.frame_turn_arc_factor * r)).astype(int)[path_of[k]]
    inside = (k - half_arc - half_chord >= first) & (k + half_arc + half_chord <= last)
    k, half_chord, half_arc = k[inside], half_chord[inside], half_arc[inside]
    if not len(k):
        return polylines
    a, b = k - half_arc, k + half_arc
    before, after = q[a + half_chord] - q[a - half_chord], q[b + half_chord] - q[b - half_chord]
    cos = (before * after).sum(axis=1) / np.maximum(
        np.linalg.norm(before, axis=1) * np.linalg.norm(after, axis=1), 1e-9)
    # … and turns back into the view: both sides lead away from the frame (a cable that turns to run along it
    # is left whole).
    rk = r[path_of[k]]
    away = (gap[a] >= gap[k] + rk) & (gap[b] >= gap[k] + rk)
    sharp = (cos < np.cos(np.radians(p.frame_turn_deg))) & away
    idx, cos = k[sharp], cos[sharp]
    if not len(idx):
        return polylines
    cuts: dict[int, list[int]] = {}
    for run in np.split(np.arange(len(idx)), np.flatnonzero((np.diff(idx) > 1) | (np.diff(path_of[idx]) != 0)) + 1):
        at = int(idx[run[np.argmin(cos[run])]])
        if _reaches_frame(q[at], m, reach[path_of[at]]):
            cuts.setdefault(int(path_of[at]), []).append(at)
    out: list[np.ndarray] = []
    for i, pl in enumerate(polylines):
        if i not in cuts:
            out.append(pl)
            continue
        j = int(np.searchsorted(near, i))
        edges = [int(bounds[j] - sizes[j])] + cuts[i] + [int(bounds[j] - 1)]
        out += [q[e0:e1 + 1] for e0, e1 in zip(edges[:-1], edges[1:])]
    return out


def _bridge_gaps(polylines: list[np.ndarray], dt: np.ndarray, dt_r: np.ndarray, p: DloParams,
                 deadline: float) -> tuple[list[np.ndarray], tuple]:
    """Join free ends of different paths that face each other across a small gap (greedy, cheapest first).

    dt: the mask's distance transform (where it is 0 the gap is empty); dt_r: the one the radii are read from.
    Returns the paths and their `_path_ends` (for the stages after it).
    """
    if len(polylines) < 2:
        return polylines, _path_ends(polylines, dt_r)
    cos_max = np.cos(np.radians(p.gap_max_angle_deg))
    lines: list[np.ndarray | None] = list(polylines)

    ends = _end_records(lines, list(range(len(lines))), dt_r)
    for _ in range(len(lines)):
        if time.perf_counter() > deadline:
            raise _Timeout
        flat, pts, _, rs = _flat_ends(ends)
        dmat = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        reach = p.gap_factor * np.maximum(rs[:, None], rs[None]) + 6
        best = None
        # Up to twice the reach when the rest of the gap is foreground: a cable lying across this one hides it
        # (a segmenter that sees the top cable leaves the one beneath cut on both sides of it).
        for a, b in zip(*np.nonzero(np.triu(dmat <= 2 * reach, 1))):
            la, _, pa, da, ra = flat[a]
            lb, _, pb, db, rb = flat[b]
            dist = dmat[a, b]
            if la == lb or dist < 1e-6:
                continue
            gap = pb - pa
            # Each end must face the other (ahead of it, within about a width of its tangent line), the two
            # tangents must be nearly anti-parallel, and the widths similar.
            along_a, along_b = float(gap @ da), float(-gap @ db)
            lat_a = abs(float(gap[0] * da[1] - gap[1] * da[0]))
            lat_b = abs(float(gap[0] * db[1] - gap[1] * db[0]))
            lat_max = 1.5 * max(ra, rb) + 2.0
            if min(along_a, along_b) < -max(ra, rb) or max(lat_a, lat_b) > lat_max:
                continue
            if float(-da @ db) < cos_max or abs(ra - rb) > 0.5 * max(ra, rb) + 1.5:
                continue
            if dist > reach[a, b] and _empty_length(pa, pb, dt) > reach[a, b]:
                continue
            c = dist + 2.0 * (lat_a + lat_b)
            if best is None or c < best[0]:
                best = (c, a, b)
        if best is None:
            break
        _, a, b = best
        la, sa = flat[a][0], flat[a][1]
        lb, sb = flat[b][0], flat[b][1]
        first = lines[la] if not sa else lines[la][::-1]  # ends at the gap
        second = lines[lb] if sb else lines[lb][::-1]  # starts at the gap
        lines[la] = np.concatenate([first, second], axis=0)
        lines[lb] = None
        del ends[lb]
        ends[la] = _end_records(lines, [la], dt_r)[la]
    return _alive_with_ends(lines, ends)


def _hermite(a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray, step: float = 2.0) -> np.ndarray:
    """Points every ~`step` px on the cubic from a (leaving along da) to b (arriving against db, b's outward
    tangent), tangent lengths = the chord: the smooth continuation of two cable ends into each other."""
    L = float(np.linalg.norm(b - a))
    t = np.linspace(0.0, 1.0, max(3, int(np.ceil(L / step)) + 1))[:, None]
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * a + h10 * (da * L) + h01 * b + h11 * (-db * L)


def _path_ends(lines: list[np.ndarray], dt_r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ends of paths as the evidence bridge and the walk read them: (2L×2 points, 2L×2 outward directions,
    L radii), ends ordered (path 0's start, its end, path 1's start, …)."""
    if not lines:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    rs = _median_along(dt_r, lines, positive=True)
    r2 = np.repeat(rs, 2)
    dirs = _end_directions([pl for pl in lines for _ in (0, 1)], [True, False] * len(lines), skip=r2,
                           window=np.maximum(8.0, 4 * r2))
    pos = np.array([pl[0] if s else pl[-1] for pl in lines for s in (True, False)], float)
    return pos, np.asarray(dirs), rs


def _end_records(lines: list, lis: list[int], dt_r: np.ndarray, info: tuple | None = None) -> dict[int, list[tuple]]:
    """Per path index in `lis`, its two ends as (path, at its start?, point, outward direction, path radius)
    from `_path_ends` (or `info`, the same for these paths when the caller has it)."""
    pos, dirs, rs = info if info is not None else _path_ends([lines[li] for li in lis], dt_r)
    return {li: [(li, s, pos[2 * k + (not s)], dirs[2 * k + (not s)], float(rs[k])) for s in (True, False)]
            for k, li in enumerate(lis)}


def _alive_with_ends(lines: list[np.ndarray | None], ends: dict[int, list[tuple]]) -> tuple[list[np.ndarray], tuple]:
    """The paths left after joins (None: joined into another) and their ends in `_path_ends`' form."""
    alive = [li for li, pl in enumerate(lines) if pl is not None]
    info = (np.array([ends[li][s][2] for li in alive for s in (0, 1)]).reshape(-1, 2),
            np.array([ends[li][s][3] for li in alive for s in (0, 1)]).reshape(-1, 2),
            np.array([ends[li][0][4] for li in alive], float))
    return [lines[li] for li in alive], info


def _flat_ends(ends: dict[int, list[tuple]]) -> tuple[list[tuple], np.ndarray, np.ndarray, np.ndarray]:
    """`_end_records` as one list, with their points, directions and radii as arrays."""
    flat = [e for li in ends for e in ends[li]]
    return flat, np.array([e[2] for e in flat]), np.array([e[3] for e in flat]), np.array([e[4] for e in flat])


def _bridge_by_evidence(polylines: list[np.ndarray], rgb: np.ndarray, dt_r: np.ndarray, p: DloParams,
                        deadline: float, known: tuple | None = None, fresh: np.ndarray | None = None,
                        walked: list[float] | None = None) -> tuple[list[np.ndarray], tuple, list[float]]:
    """Join free ends of different paths up to `evidence_gap_px` apart when the image shows a cable between
    them (greedy, nearest first; see DloParams.evidence_*). The join is the smooth curve through both ends.

    known: the paths' `_path_ends`, when the caller has them; the result's are returned with the paths.
    fresh: end points (F×2); if given, only pairs with one of these ends are tried (the others were before).
    walked: per path, the length `_walk_ends` added to it (summed over a join; returned with the paths)."""
    walked = list(walked) if walked is not None else [0.0] * len(polylines)
    if len(polylines) < 2:
        return polylines, known if known is not None else _path_ends(polylines, dt_r), walked
    cos_max = np.cos(np.radians(p.evidence_max_angle_deg))
    lines: list[np.ndarray | None] = list(polylines)
    rejected: set[tuple] = set()  # pairs of end points whose curve the photo did not support (points stay put
    # through joins, where a path's index and side may come to name another end)

    colour: dict[tuple[int, bool], np.ndarray] = {}  # (line, at its start?) → Lab, for ends that need it

    def colours_of(es: list[tuple]) -> np.ndarray:
        todo = [e for e in es if (e[0], e[1]) not in colour]
        if todo:
            r = np.array([e[4] for e in todo])
            for e, c in zip(todo, _end_colours(rgb, [lines[e[0]] for e in todo], [e[1] for e in todo],
                                               np.maximum(8.0, 4 * r))):
                colour[(e[0], e[1])] = c
        return np.array([colour[(e[0], e[1])] for e in es])

    ends = _end_records(lines, list(range(len(lines))), dt_r, known)
    for _ in range(len(lines)):
        if time.perf_counter() > deadline:
            raise _Timeout
        flat, pts, dirs, rs = _flat_ends(ends)
        line_of = np.array([e[0] for e in flat])
        gap = pts[None, :] - pts[:, None]  # [a, b] = end b − end a
        dmat = np.hypot(gap[..., 0], gap[..., 1])
        u = gap / np.maximum(dmat, 1e-9)[..., None]
        ok = np.triu((dmat <= p.evidence_gap_px) & (dmat >= 1.0), 1) & (line_of[:, None] != line_of[None, :])
        if fresh is not None:
            new = (np.abs(pts[:, None, :] - fresh[None]).sum(axis=-1) < 1e-9).any(axis=1)
            ok &= new[:, None] | new[None, :]
        # each end must point at the other; a cable keeps its width and its colour
        ok &= ((u * dirs[:, None]).sum(-1) >= cos_max) & (-(u * dirs[None, :]).sum(-1) >= cos_max)
        ok &= np.abs(rs[:, None] - rs[None, :]) <= 0.5 * np.maximum(rs[:, None], rs[None, :]) + 1.5
        ia, ib = np.nonzero(ok)
        if len(ia):
            cdist = np.linalg.norm(colours_of([flat[a] for a in ia]) - colours_of([flat[b] for b in ib]), axis=1)
            keep = cdist <= p.evidence_max_colour
            ia, ib = ia[keep], ib[keep]
        cands = sorted((float(dmat[a, b]), a, b) for a, b in zip(ia, ib)
                       if (tuple(pts[a]), tuple(pts[b])) not in rejected)
        joined = False
        for dist, a, b in cands:
            la, sa, pa, da, ra = flat[a]
            lb, sb, pb, db, rb = flat[b]
            curve = _hermite(pa, da, pb, db)
            # The sides are sampled clear of the cable itself even where its mask is only a stripe of it, and
            # 2 px farther out: the curve's own position is uncertain by that much (ends of a skeleton).
            probe = CableInstance(points=curve, radius_px=max(ra, rb, 4.5) + 2.0)
            support, _ = contrast_support([probe], rgb, p.min_contrast)
            if support[0] < p.evidence_min_support:
                rejected.add((tuple(pa), tuple(pb)))
                continue
            first = lines[la] if not sa else lines[la][::-1]  # ends at the gap
            second = lines[lb] if sb else lines[lb][::-1]  # starts at the gap
            lines[la] = np.concatenate([first, curve[1:-1], second], axis=0)
            lines[lb] = None
            walked[la] += walked[lb]
            del ends[lb]
            ends[la] = _end_records(lines, [la], dt_r)[la]
            for key in [k for k in colour if k[0] in (la, lb)]:
                del colour[key]
            joined = True
            break
        if not joined:
            break
    alive, info = _alive_with_ends(lines, ends)
    return alive, info, [walked[li] for li, pl in enumerate(lines) if pl is not None]


def _walk_ends(polylines: list[np.ndarray], rgb: np.ndarray, m: np.ndarray, p: DloParams, deadline: float,
               known: tuple) -> tuple[list[np.ndarray], tuple, list[float]]:
    """Extend path ends past the mask along the cable the photo still shows (a segmenter that lost a pale
    stretch or a wire's last centimetres). Each move looks `walk_step_px` × 1 … 5 ahead along three headings
    (the last, ±12°) and takes the heading whose five points differ most from the surface on both sides
    (`_side_contrast`); a point counts when its colour is within `walk_max_colour` of the cable's at its end and
    it differs from both sides by more than walk_contrast_factor·min_contrast and by half what the cable's last
    12 px do; two misses in a row end the walk at the last hit, and a walk with fewer than `walk_min_points`
    counted points past the mask adds nothing (a real tip's blurred edge). A walk also ends at the image's
    edge, where it reaches the mask (another cable, or a piece the evidence bridge may join) and after
    `walk_max_px`. Only paths at least `min_length_px` long walk: a stub is not made a cable by walking along an
    edge or a ferrule. All ends walk together. known: the paths' `_path_ends`; returned updated (a walked end:
    its last point and heading), with the length each path gained."""
    if not polylines:
        return polylines, known, []
    h, w = m.shape
    arc = arc_length(np.concatenate(polylines))
    sizes = np.array([len(pl) for pl in polylines])
    first = np.cumsum(sizes) - sizes
    length = arc[first + sizes - 1] - arc[first]
    active = np.repeat(length >= p.min_length_px, 2)
    if not active.any():
        return polylines, known, [0.0] * len(polylines)
    n_ends = len(active)
    start_pos, start_dir, rs = known
    r2 = np.repeat(rs, 2)
    pos, heading = start_pos.copy(), start_dir.copy()
    off = np.maximum(r2, 4.5) + 2.0 + 2.5  # sides clear of the cable, as the evidence bridge's probe
    turn = np.radians([-12.0, 0.0, 12.0])
    n_turn = len(turn)
    cos_t, sin_t = np.cos(turn), np.sin(turn)
    n_ahead = 5  # points per move, each heading's points on a straight line
    ahead = p.walk_step_px * np.arange(1, n_ahead + 1)
    # A point counts when it differs from both sides by more than walk_contrast_factor·min_contrast and by at
    # least half as much as the cable itself does over its last 12 px (texture beside a cable is weaker).
    back = np.array([pl[min(k, len(pl) - 1)] if s else pl[max(len(pl) - 1 - k, 0)]
                     for pl in polylines for s in (True, False) for k in (4, 8, 12)])
    tang = np.repeat(-start_dir, 3, axis=0)
    own, _, own_lab = _side_contrast(rgb, back, np.stack([-tang[:, 1], tang[:, 0]], axis=1), np.repeat(off, 3),
                                     p.min_contrast)
    threshold = np.maximum(p.walk_contrast_factor * p.min_contrast, 0.5 * np.median(own.reshape(-1, 3), axis=1))
    colour = own_lab.reshape(-1, 3, 3).mean(axis=1)  # the cable's colour at its end: a walk keeps to it
    n_moves = int(np.ceil(p.walk_max_px / ahead[-1]))
    walked = np.zeros((n_ends, n_ahead * n_moves, 2))
    beyond = np.zeros((n_ends, n_ahead * n_moves), bool)  # a walked point off the mask (what the walk adds)
    counted = np.zeros((n_ends, n_ahead * n_moves), bool)  # … that differs from the surface (a hit)
    n_walked = np.zeros(n_ends, int)
    kept = np.zeros(n_ends, int)  # walked points up to the last hit
    misses = np.zeros(n_ends, int)
    for _ in range(n_moves):
        idx = np.nonzero(active)[0]
        if not len(idx):
            break
        if time.perf_counter() > deadline:
            raise _Timeout
        d = heading[idx]
        dk = np.stack([d[:, :1] * cos_t - d[:, 1:] * sin_t, d[:, :1] * sin_t + d[:, 1:] * cos_t], axis=-1)
        q = pos[idx, None, None, :] + ahead[None, None, :, None] * dk[:, :, None, :]  # E×n_turn×n_ahead×2
        nrm = np.broadcast_to(np.stack([-dk[..., 1], dk[..., 0]], axis=-1)[:, :, None, :], q.shape)
        contrast, _, lab = _side_contrast(rgb, q.reshape(-1, 2), nrm.reshape(-1, 2),
                                          np.repeat(off[idx], n_turn * n_ahead), p.min_contrast)
        same = np.linalg.norm(lab.reshape(-1, n_turn, n_ahead, 3) - colour[idx, None, None], axis=-1)
        same = same <= p.walk_max_colour
        contrast = np.where(same, contrast.reshape(-1, n_turn, n_ahead), 0.0)
        best = contrast.mean(axis=2).argmax(axis=1)
        rows = np.arange(len(idx))
        qb, cb = q[rows, best], contrast[rows, best]  # E×n_ahead×2, E×n_ahead
        xi = np.round(qb).astype(int)
        outside = (xi[..., 0] < 1) | (xi[..., 1] < 1) | (xi[..., 0] > w - 2) | (xi[..., 1] > h - 2)
        xi = np.clip(xi, 0, [w - 1, h - 1])
        # The mask stops a walk once it is clear of its own end (the skeleton ends about a radius inside it).
        travel = (n_walked[idx, None] + np.arange(1, n_ahead + 1)) * p.walk_step_px
        on_mask = m[xi[..., 1], xi[..., 0]]
        stop = outside | (on_mask & (travel > r2[idx, None] + 3.0))
        # The move's points in order: a point is taken unless it or one before it stops the walk (a stop, or a
        # second miss in a row — counting a miss left from the last move).
        hit = cb > threshold[idx, None]
        second_miss = ~hit & np.concatenate([(misses[idx] >= 1)[:, None], ~hit[:, :-1]], axis=1)
        taken = np.logical_and.accumulate(~(stop | second_miss), axis=1)
        ee, jj = np.nonzero(taken)
        walked[idx[ee], n_walked[idx[ee]] + jj] = qb[ee, jj]
        beyond[idx[ee], n_walked[idx[ee]] + jj] = ~on_mask[ee, jj]
        counted[idx[ee], n_walked[idx[ee]] + jj] = hit[ee, jj]
        good = taken & hit
        has = good.any(axis=1)
        kept[idx[has]] = n_walked[idx[has]] + n_ahead - np.argmax(good[has, ::-1], axis=1)
        n_walked[idx] += taken.sum(axis=1)
        misses[idx] = ~hit[:, -1]
        active[idx[~taken.all(axis=1)]] = False
        pos[idx], heading[idx] = qb[:, -1], dk[rows, best]
    # A walk must go on past the mask for a while: the first px past a cable's real end still show some of it
    # (its blurred edge), and a walk of one or two points there would only overshoot the tip.
    upto = np.arange(beyond.shape[1]) < kept[:, None]
    short = (beyond & counted & upto).sum(axis=1) < p.walk_min_points
    kept[short], upto[short] = 0, False
    out = []
    for i, pl in enumerate(polylines):
        head, tail = walked[2 * i, :kept[2 * i]], walked[2 * i + 1, :kept[2 * i + 1]]
        out.append(np.concatenate([head[::-1], pl, tail], axis=0) if len(head) or len(tail) else pl)
    moved = kept > 0
    end_pos = np.where(moved[:, None], walked[np.arange(n_ends), np.maximum(kept - 1, 0)], start_pos)
    gained = ((beyond & upto).sum(axis=1) * p.walk_step_px).reshape(-1, 2).sum(axis=1)
    return out, (end_pos, np.where(moved[:, None], heading, start_dir), rs), gained.tolist()


def support_mask(instances: list[CableInstance], shape: tuple[int, int], margin_px: float = 3.0) -> np.ndarray:
    """0/255 mask of the bands (radius + `margin_px` either side) around the instances' centrelines."""
    out = np.zeros(shape[:2], np.uint8)
    for inst in instances:
        width = max(1, int(round(2 * (inst.radius_px + margin_px))))
        pts = np.round(inst.points * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, 255, width, cv2.LINE_8, 4)
    return out


def perceive_dlo(rgb: np.ndarray, segmenter: Any = None, method: str = "learned",
                 params: DloParams | None = None, auto_min_explained: float = 0.95,
                 cable_width_px: float | None = None) -> DloResult:
    """Image → mask (`perception.segment`) → cable instances; elapsed_ms = {segment, instances, total}.

    cable_width_px: the cables' width in this image's px, where it is known to be beyond what the segmenters
    are made for (thick cables, close-ups: wider than `REFERENCE_CABLE_WIDTH_PX` in a 640×480 view). The image
    is then perceived at the size where they are that wide, and the result mapped back to its px. None: the
    image as it is (cables up to ≈ 20 px wide in a 640×480 view).

    method: "learned" | "classical" | "auto". Auto runs the classical segmenter and keeps its result when the
    cables it found explain at least `auto_min_explained` of its foreground: the classical rule assumes a plain
    surface, and a textured or cluttered one shows as foreground that the instance stage rejects. Otherwise
    the learned one runs too, and of the two results the one with fewer loose ends per px of cable is kept
    (`loose_ends_per_px`; the classical one on a tie): a real cable ends at the frame or at its tip, while a
    segmentation that breaks cables into pieces, or takes grain and clutter for cables, leaves ends all over
    the view. A classical result with no cable stands (the network finds "cables" in pure noise); so does it
    when the learned result has none. `result.segmenter` says which was kept.
    """
    if cable_width_px is not None:
        return _perceive_wide(rgb, segmenter, method, params, auto_min_explained, cable_width_px)
    return _perceive_by(rgb, segmenter, method, params, auto_min_explained)


def _perceive_by(rgb: np.ndarray, segmenter: Any, method: str, params: DloParams | None,
                 auto_min_explained: float, as_crop: bool = False) -> DloResult:
    """`perceive_dlo` of the image as it is (`as_crop`: see `perception.segment.segment`)."""
    if method != "auto":
        res, _ = _perceive(rgb, segmenter, method, params, as_crop)
        return res
    first, explained = _perceive(rgb, None, "classical", params, as_crop)
    if not first.ok or explained >= auto_min_explained:
        return first
    second, _ = _perceive(rgb, segmenter, "learned", params, as_crop)
    shape = rgb.shape[:2]
    better = second.ok and loose_ends_per_px(second.instances, shape) < loose_ends_per_px(first.instances, shape)
    kept = second if better else first
    kept.elapsed_ms = {k: first.elapsed_ms.get(k, 0.0) + second.elapsed_ms.get(k, 0.0)
                       for k in ("segment", "instances", "total")}
    return kept


def _perceive_wide(rgb: np.ndarray, segmenter: Any, method: str, params: DloParams | None,
                   auto_min_explained: float, cable_width_px: float) -> DloResult:
    """`perceive_dlo` of an image whose cables are `cable_width_px` wide: resized so that they are
    `REFERENCE_CABLE_WIDTH_PX` wide, where they are wider than that in a 640×480 view of the scene."""
    from perception.segment import check_image, resize_mask

    if not np.isfinite(cable_width_px) or cable_width_px <= 0:
        return DloResult.failure(f"cable width must be a positive number of px, not {cable_width_px}")
    h, w = rgb.shape[:2] if check_image(rgb) is None else (0, 0)
    if not h or cable_width_px * REFERENCE_SIDE_PX / max(h, w) <= REFERENCE_CABLE_WIDTH_PX:
        return _perceive_by(rgb, segmenter, method, params, auto_min_explained)  # (a bad image: its failure)
    t0 = time.perf_counter()
    f = REFERENCE_CABLE_WIDTH_PX / cable_width_px
    size = (max(16, int(round(w * f))), max(16, int(round(h * f))))
    small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    resizing = time.perf_counter() - t0
    # The resized image is smaller than the reference view, and its px are that view's px (cables as wide):
    # it is read as a cut from such a view, every size as it is, not as a coarser view of the whole scene.
    res = _perceive_by(small, segmenter, method, replace(params or DloParams(), reference_side_px=0.0),
                       auto_min_explained, as_crop=True)
    t1 = time.perf_counter()
    _scale_instances(res.instances, w / size[0], h / size[1])
    if res.mask is not None:
        res.mask = resize_mask(res.mask, (w, h))
    extra = (resizing + time.perf_counter() - t1) * 1e3  # the resizing, down and back (counted as segmentation)
    res.elapsed_ms = {"segment": res.elapsed_ms.get("segment", 0.0) + extra,
                      "instances": res.elapsed_ms.get("instances", 0.0),
                      "total": res.elapsed_ms.get("total", 0.0) + extra}
    return res


def loose_ends_per_px(instances: list[CableInstance], shape: tuple[int, int], margin: float = FRAME_MARGIN) -> float:
    """Cable ends inside the view (not `at_frame`) per px of cable.

    inf for no cable. A whole cable in view has two such ends, one that leaves the frame one or none; every
    break of a cable into pieces adds two, and every piece of grain or clutter taken for a cable one or two.
    """
    length = sum(i.length_px for i in instances)
    if not instances or length <= 0:
        return float("inf")
    ends = np.array([e for i in instances for e in (i.points[0], i.points[-1])], float)
    return float((~at_frame(ends, shape, margin)).sum()) / length


def _perceive(rgb: np.ndarray, segmenter: Any, method: str, params: DloParams | None,
              as_crop: bool = False) -> tuple[DloResult, float]:
    """One segmenter's `perceive_dlo`, and the share of its foreground that the accepted cables explain."""
    from perception.segment import segment

    seg = segment(rgb, method=method, segmenter=segmenter, as_crop=as_crop)
    # The segmenter's own time: loading the shipped network (≈ 2 s, once per process, for the first image that
    # needs it) is not this image's.
    seg_ms = seg.elapsed_ms
    t1 = time.perf_counter()
    if not seg.ok:
        res = DloResult.failure(seg.reason or "segmentation failed",
                                elapsed_ms={"segment": seg_ms, "instances": 0.0, "total": seg_ms})
        res.segmenter = method
        return res, 0.0
    res = extract_instances(seg.mask, rgb, params, seg.fine_mask)
    # The mask returned is the segmentation's foreground near the accepted cables: what the instance stage
    # rejected (specks, edges, frame artefacts) is not reported as cable. Its borders are the finest the
    # segmenter drew (`fine_mask`); the share explained is of the mask the instance stage read. The band's
    # margin is 3 px of the reference view, as the instance stage reads a bigger mask at that size.
    explained = 0.0
    fine = seg.fine_mask if seg.fine_mask is not None else seg.mask
    if res.ok:
        foreground = np.count_nonzero(seg.mask)
        ref = (params or DloParams()).reference_side_px
        scale = max(1.0, max(seg.mask.shape) / ref) if ref > 0 else 1.0
        support = support_mask(res.instances, seg.mask.shape, margin_px=3.0 * scale)
        explained = np.count_nonzero(seg.mask & support) / foreground if foreground else 0.0
        res.mask = fine & support
    else:
        res.mask = fine
    res.segmenter = seg.method or method
    t2 = time.perf_counter()
    res.elapsed_ms = {"segment": seg_ms, "instances": (t2 - t1) * 1e3, "total": seg_ms + (t2 - t1) * 1e3}
    return res, explained
