"""Compiled loops of the instance stage: the skeleton graph's (`perception._skeleton_graph`: small holes
filled, the skeleton cut at its junctions into ordered segments), the photo sampling's
(`perception._photo_sampling`: 3×3 means at points beside a curve and their contrast, `side_contrast`; the
median of an image along paths, `median_along`) and the curves' (`perception.curves.end_directions`).

Each is one pass that numpy would spell as a few dozen whole-array calls (labelling, sparse graphs, a
breadth-first search; gathers, casts and reductions on a few hundred points): the stage is dominated by the
overhead of such calls, and compiled with numba these loops cost a fraction of them. Their results are those
of the numpy code they replace, bit for bit (the float32 arithmetic in the same order). Compiled on first use
and cached beside this file (`cache=True`): a machine pays the compilation once (≈ 5 s), a process the
loading (≈ 0.3 s; `warm_up`, before any image's clock starts).
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def fill_small_holes(m: np.ndarray, max_area: int) -> np.ndarray:
    """`m` (H×W bool) with every hole filled: a 4-connected component of background of at most `max_area` px
    that does not touch the image's border. A flood from each unvisited background pixel stops as soon as its
    component is known not to be a hole (it reached the border, a pixel already known not to be one, or more
    than `max_area` px); what it visited is then marked so, and each pixel is flooded at most a few times."""
    h, w = m.shape
    out = m.copy()
    state = np.zeros((h, w), np.uint8)  # 0 unseen, 1 not a hole, 2 in the current flood, 3 filled
    qy = np.empty(max_area + 1, np.int64)
    qx = np.empty(max_area + 1, np.int64)
    dys = (-1, 0, 0, 1)
    dxs = (0, -1, 1, 0)
    for y0 in range(h):
        for x0 in range(w):
            if m[y0, x0] or state[y0, x0]:
                continue
            n = 1
            qy[0], qx[0] = y0, x0
            state[y0, x0] = 2
            hole = True
            head = 0
            while head < n and hole:
                y, x = qy[head], qx[head]
                head += 1
                if y == 0 or x == 0 or y == h - 1 or x == w - 1:
                    hole = False
                    break
                for k in range(4):
                    ny, nx = y + dys[k], x + dxs[k]
                    if m[ny, nx] or state[ny, nx] == 2:
                        continue
                    if state[ny, nx] == 1 or n == max_area:
                        hole = False
                        break
                    state[ny, nx] = 2
                    qy[n], qx[n] = ny, nx
                    n += 1
            for i in range(n):
                if hole:
                    out[qy[i], qx[i]] = True
                    state[qy[i], qx[i]] = 3
                else:
                    state[qy[i], qx[i]] = 1
    return out


@njit(cache=True, nogil=True)
def _neighbours(idx: np.ndarray, y: int, x: int, nb: np.ndarray) -> int:
    """The ids of the pixel at (y, x)'s graph neighbours, ascending, into `nb`; their number. `idx` is the
    id image padded by one px (-1 off the skeleton). A diagonal neighbour is linked only where neither pixel
    between the two is on the skeleton (else the 4-path through it is the link)."""
    k = 0
    yy, xx = y + 1, x + 1
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            v = idx[yy + dy, xx + dx]
            if v < 0:
                continue
            if dy != 0 and dx != 0 and (idx[yy + dy, xx] >= 0 or idx[yy, xx + dx] >= 0):
                continue
            nb[k] = v
            k += 1
    return k


@njit(cache=True, nogil=True)
def skeleton_segments(skel: np.ndarray):
    """The skeleton (H×W bool) as an 8-neighbour graph of its pixels (ids in raster order), cut at its
    junctions (pixels with three or more links) into simple segments.

    Returns (ys, xs: the pixels' rows and columns; order: the non-junction pixels, segment after segment, each
    segment ordered along itself; bounds: segment s is order[bounds[s]:bounds[s + 1]]; cluster: per pixel its
    junction cluster (connected junction pixels; -1 off any), end_a, end_b: per segment the cluster at its
    first and at its last pixel (the smallest id a neighbour belongs to; -1 for a free end), n_clusters).

    Segments are numbered by their smallest pixel id, clusters by theirs; an open segment runs from its end
    of smaller id, a closed loop from its smallest pixel toward the smaller of that pixel's two neighbours. A
    one-pixel segment between two clusters touches both: end_a the smaller id, end_b the larger.
    """
    h, w = skel.shape
    idx = np.full((h + 2, w + 2), -1, np.int64)
    n = 0
    for y in range(h):
        for x in range(w):
            if skel[y, x]:
                n += 1
    ys = np.empty(n, np.int64)
    xs = np.empty(n, np.int64)
    n = 0
    for y in range(h):
        for x in range(w):
            if skel[y, x]:
                ys[n], xs[n] = y, x
                idx[y + 1, x + 1] = n
                n += 1
    # Everyone's neighbours once (ascending ids), in a CSR layout.
    nbrs = np.empty(8 * n, np.int64)
    start = np.zeros(n + 1, np.int64)
    nb = np.empty(8, np.int64)
    for i in range(n):
        k = _neighbours(idx, ys[i], xs[i], nb)
        nbrs[start[i]:start[i] + k] = nb[:k]
        start[i + 1] = start[i] + k
    junction = np.empty(n, np.bool_)
    for i in range(n):
        junction[i] = start[i + 1] - start[i] >= 3
    # Junction clusters, by a flood over junction-to-junction links from each unlabelled junction pixel.
    cluster = np.full(n, -1, np.int64)
    stack = np.empty(n, np.int64)
    n_clusters = 0
    for i in range(n):
        if not junction[i] or cluster[i] >= 0:
            continue
        cluster[i] = n_clusters
        top = 1
        stack[0] = i
        while top:
            top -= 1
            a = stack[top]
            for j in range(start[a], start[a + 1]):
                b = nbrs[j]
                if junction[b] and cluster[b] < 0:
                    cluster[b] = n_clusters
                    stack[top] = b
                    top += 1
        n_clusters += 1
    # Segments: each non-junction pixel has at most two non-junction neighbours; from the smallest unvisited
    # pixel, find its segment's end of smallest id (none: a loop) and walk from there.
    order = np.empty(n, np.int64)
    bounds = np.zeros(n + 1, np.int64)
    seen = np.zeros(n, np.bool_)
    n_seg = 0
    filled = 0
    for i in range(n):
        if junction[i] or seen[i]:
            continue
        # The segment's pixels (a flood), to find its ends.
        first_end = -1
        smallest = i
        top = 1
        stack[0] = i
        seen[i] = True
        members = 0
        while top:
            top -= 1
            a = stack[top]
            members += 1
            deg = 0
            for j in range(start[a], start[a + 1]):
                b = nbrs[j]
                if junction[b]:
                    continue
                deg += 1
                if not seen[b]:
                    seen[b] = True
                    stack[top] = b
                    top += 1
            if deg <= 1 and (first_end < 0 or a < first_end):
                first_end = a
            if a < smallest:
                smallest = a
        prev = -1
        cur = first_end if first_end >= 0 else smallest
        for _ in range(members):
            order[filled] = cur
            filled += 1
            nxt = -1
            for j in range(start[cur], start[cur + 1]):
                b = nbrs[j]
                if junction[b] or b == prev:
                    continue
                if first_end < 0 and b == smallest:
                    continue  # a loop closes on its first pixel
                nxt = b
                break
            if nxt < 0:
                break
            prev, cur = cur, nxt
        n_seg += 1
        bounds[n_seg] = filled
    end_a = np.full(n_seg, -1, np.int64)
    end_b = np.full(n_seg, -1, np.int64)
    for s in range(n_seg):
        for side in range(2):
            p = order[bounds[s]] if side == 0 else order[bounds[s + 1] - 1]
            lo, hi = -1, -1
            for j in range(start[p], start[p + 1]):
                c = cluster[nbrs[j]]
                if c >= 0:
                    if lo < 0 or c < lo:
                        lo = c
                    if c > hi:
                        hi = c
            if side == 0:
                end_a[s] = lo
                if bounds[s + 1] - bounds[s] == 1:  # one pixel: both ends are this one
                    end_b[s] = hi if hi != lo else -1
                    break
            else:
                end_b[s] = lo
    return ys, xs, order[:filled], bounds[:n_seg + 1], cluster, end_a, end_b, n_clusters


@njit(cache=True, nogil=True)
def _pixel_index(v: float, lo: int, hi: int) -> int:
    """`v` rounded half to even and clipped to lo…hi, as numpy's round, int cast and clip give it (a value
    that is not finite or beyond int64 casts to int64's minimum there, and clips to `lo`)."""
    if not abs(v) < 9.2e18:
        return lo
    i = int(np.rint(v))
    return lo if i < lo else (hi if i > hi else i)


@njit(cache=True, nogil=True)
def side_means(rgb: np.ndarray, centre: np.ndarray, normal: np.ndarray, off: np.ndarray,
               shift: np.ndarray) -> np.ndarray:
    """The 3×3 mean colours (3N×3 uint8: the N points moved `shift` px along their normals, then the N points
    `off` px to their left, then to their right) of `side_contrast`, each at its nearest pixel at least one px
    inside the frame; the mean of the 9 uint8 values as float32, truncated."""
    h, w = rgb.shape[0], rgb.shape[1]
    n = centre.shape[0]
    out = np.empty((3 * n, 3), np.uint8)
    for k in range(3 * n):
        i = k % n
        side = k // n
        g = shift[i] if side == 0 else (off[i] if side == 1 else -off[i])
        x = _pixel_index(centre[i, 0] + normal[i, 0] * g, 1, w - 2)
        y = _pixel_index(centre[i, 1] + normal[i, 1] * g, 1, h - 2)
        for ch in range(3):
            acc = 0
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    acc += rgb[y + dy, x + dx, ch]
            out[k, ch] = np.uint8(np.float32(acc) / np.float32(9.0))
    return out


@njit(cache=True, nogil=True)
def side_distances(lab: np.ndarray, weights: np.ndarray, min_contrast: float):
    """From the Lab colours of `side_means` (3N×3 uint8), weighted (float32): per point, the distance of its
    own colour from the segment between its two sides' colours, whether the sides are within `min_contrast`
    of each other, and its own weighted colour (`side_contrast`'s three results)."""
    n = lab.shape[0] // 3
    d = np.empty(n, np.float32)
    alike = np.empty(n, np.bool_)
    own = np.empty((n, 3), np.float32)
    c = np.empty(3, np.float32)
    left = np.empty(3, np.float32)
    lr = np.empty(3, np.float32)
    tiny = np.float32(1e-6)
    limit = np.float32(min_contrast)  # as numpy compares a float32 array with a Python float
    for i in range(n):
        for ch in range(3):
            c[ch] = np.float32(lab[i, ch]) * weights[ch]
            left[ch] = np.float32(lab[n + i, ch]) * weights[ch]
            lr[ch] = np.float32(lab[2 * n + i, ch]) * weights[ch] - left[ch]
            own[i, ch] = c[ch]
        num = ((c[0] - left[0]) * lr[0] + (c[1] - left[1]) * lr[1]) + (c[2] - left[2]) * lr[2]
        den = (lr[0] * lr[0] + lr[1] * lr[1]) + lr[2] * lr[2]
        u = num / (den if den > tiny else tiny)
        u = np.float32(0.0) if u < 0 else (np.float32(1.0) if u > 1 else u)
        e0 = c[0] - (left[0] + u * lr[0])
        e1 = c[1] - (left[1] + u * lr[1])
        e2 = c[2] - (left[2] + u * lr[2])
        d[i] = np.sqrt((e0 * e0 + e1 * e1) + e2 * e2)
        alike[i] = np.sqrt(den) <= limit
    return d, alike, own


@njit(cache=True, nogil=True)
def end_directions_flat(points: np.ndarray, first: np.ndarray, n: np.ndarray, at_start: np.ndarray,
                        skip: np.ndarray, window: np.ndarray) -> np.ndarray:
    """`perception.curves.end_directions` of the polylines laid end to end in `points` (line e is
    points[first[e]:first[e] + n[e]]): per end, the unit vector out of its line from the points `skip`…
    `skip + window` px inside (E×2)."""
    n_ends = n.shape[0]
    k = np.empty(n_ends, np.int64)
    big = 2
    for e in range(n_ends):
        k[e] = min(int(np.ceil(skip[e] + window[e])) + 2, n[e])
        big = max(big, k[e])
    out = np.empty((n_ends, 2))
    px = np.empty(big)
    py = np.empty(big)
    seg = np.empty(big - 1)
    s = np.empty(big - 1)
    ends = np.empty((2, 2))
    for e in range(n_ends):
        # The end's first k points read outward-in, then its k-th again up to `big` (as numpy pads them).
        for j in range(big):
            jj = min(j, k[e] - 1)
            q = first[e] + (jj if at_start[e] else n[e] - 1 - jj)
            px[j], py[j] = points[q, 0], points[q, 1]
        acc = 0.0
        for j in range(big - 1):
            seg[j] = np.hypot(px[j + 1] - px[j], py[j + 1] - py[j])
            acc += seg[j]
            s[j] = acc
        total = s[big - 2]
        a = min(skip[e], total * 0.3)
        b = min(a + window[e], total)
        for m in range(2):
            arc = a if m == 0 else b
            i = 0
            for j in range(big - 1):
                if s[j] < arc:
                    i += 1
            i = min(i, big - 2)
            frac = (arc - (s[i] - seg[i])) / max(seg[i], 1e-12)
            frac = 0.0 if frac < 0.0 else (1.0 if frac > 1.0 else frac)
            ends[m, 0] = px[i] + frac * (px[i + 1] - px[i])
            ends[m, 1] = py[i] + frac * (py[i + 1] - py[i])
        dx, dy = ends[0, 0] - ends[1, 0], ends[0, 1] - ends[1, 1]
        nd = np.hypot(dx, dy)
        if nd < 1e-9:  # a and b coincide: the chord of the points read
            dx, dy = px[0] - px[big - 1], py[0] - py[big - 1]
            nd = np.hypot(dx, dy) + 1e-12
        if total <= 1e-9:
            out[e, 0], out[e, 1] = 1.0, 0.0
        else:
            out[e, 0], out[e, 1] = dx / nd, dy / nd
    return out


@njit(cache=True, nogil=True)
def positive_medians(value: np.ndarray, points: np.ndarray, first: np.ndarray, n: np.ndarray) -> np.ndarray:
    """`perception._photo_sampling.median_along(value, lines)` of the polylines laid end to
    end in `points`: per line, the median of the image at its points (rounded to pixels) over its positive
    values, or over all where none is positive."""
    h, w = value.shape
    out = np.empty(n.shape[0], value.dtype)
    two = value.dtype.type(2.0)
    for e in range(n.shape[0]):
        v = np.empty(n[e], value.dtype)
        for j in range(n[e]):
            x = _pixel_index(points[first[e] + j, 0], 0, w - 1)
            y = _pixel_index(points[first[e] + j, 1], 0, h - 1)
            v[j] = value[y, x]
        v.sort()
        lo = 0
        while lo < n[e] and v[lo] <= 0:
            lo += 1
        if lo == n[e]:
            lo = 0
        size = n[e] - lo
        out[e] = (v[lo + (size - 1) // 2] + v[lo + size // 2]) / two
    return out


@functools.cache
def warm_up() -> None:
    """Compile (or load from the cache) every loop, on tiny inputs; once per process."""
    m = np.zeros((8, 8), np.bool_)
    m[2:6, 2:6] = True
    m[3, 3] = False
    fill_small_holes(m, 4)
    skeleton_segments(m)
    pts = np.full((1, 2), 4.0)
    px = side_means(np.zeros((8, 8, 3), np.uint8), pts, pts, np.ones(1), np.zeros(1))
    side_distances(px, np.ones(3, np.float32), 1.0)
    one = np.ones(1, np.int64)
    end_directions_flat(np.zeros((1, 2)), one * 0, one, np.ones(1, np.bool_), np.ones(1), np.ones(1))
    positive_medians(np.ones((8, 8), np.float32), pts, one * 0, one)
