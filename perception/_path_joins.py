"""Paths cut, joined and extended, for the instance stage (`perception.dlo`, stage 5): `cut_at_frame_turns`
(two cables that meet at the frame), `bridge_gaps` (small gaps in the mask), `follow_the_photo` (longer gaps the
photo shows a cable across, and ends walked on along what it still shows past the mask).

The ends of paths travel between the steps as `path_ends` reads them (points, outward directions, radii), kept
up to date through every join.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from perception._photo_sampling import contrast_support, end_colours, median_along, side_contrast
from perception.curves import end_directions, polyline_lengths, resample_polylines
from perception.types import CableInstance, TimeBudgetExceeded

if TYPE_CHECKING:
    from perception.dlo import DloParams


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


def cut_at_frame_turns(polylines: list[np.ndarray], m: np.ndarray, dt_r: np.ndarray,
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


def _empty_length(a: np.ndarray, b: np.ndarray, dt: np.ndarray) -> float:
    """Length in px of the straight segment a→b that lies on background (distance transform 0)."""
    dist = float(np.linalg.norm(b - a))
    n = max(2, int(np.ceil(dist)) + 1)
    xy = np.round(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)).astype(int)
    xy = np.clip(xy, 0, [dt.shape[1] - 1, dt.shape[0] - 1])
    return dist * float(np.count_nonzero(dt[xy[:, 1], xy[:, 0]] <= 0)) / n


def bridge_gaps(polylines: list[np.ndarray], dt: np.ndarray, dt_r: np.ndarray, p: DloParams,
                 deadline: float) -> tuple[list[np.ndarray], tuple]:
    """Join free ends of different paths that face each other across a small gap (greedy, cheapest first).

    dt: the mask's distance transform (where it is 0 the gap is empty); dt_r: the one the radii are read from.
    Returns the paths and their `path_ends` (for the stages after it).
    """
    if len(polylines) < 2:
        return polylines, path_ends(polylines, dt_r)
    cos_max = np.cos(np.radians(p.gap_max_angle_deg))
    lines: list[np.ndarray | None] = list(polylines)

    ends = _end_records(lines, list(range(len(lines))), dt_r)
    for _ in range(len(lines)):
        if time.perf_counter() > deadline:
            raise TimeBudgetExceeded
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


def path_ends(lines: list[np.ndarray], dt_r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ends of paths as the evidence bridge and the walk read them: (2L×2 points, 2L×2 outward directions,
    L radii), ends ordered (path 0's start, its end, path 1's start, …)."""
    if not lines:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    rs = median_along(dt_r, lines)
    r2 = np.repeat(rs, 2)
    dirs = end_directions([pl for pl in lines for _ in (0, 1)], [True, False] * len(lines), skip=r2,
                           window=np.maximum(8.0, 4 * r2))
    pos = np.array([pl[0] if s else pl[-1] for pl in lines for s in (True, False)], float)
    return pos, np.asarray(dirs), rs


def _end_records(lines: list, lis: list[int], dt_r: np.ndarray, info: tuple | None = None) -> dict[int, list[tuple]]:
    """Per path index in `lis`, its two ends as (path, at its start?, point, outward direction, path radius)
    from `path_ends` (or `info`, the same for these paths when the caller has it)."""
    pos, dirs, rs = info if info is not None else path_ends([lines[li] for li in lis], dt_r)
    return {li: [(li, s, pos[2 * k + (not s)], dirs[2 * k + (not s)], float(rs[k])) for s in (True, False)]
            for k, li in enumerate(lis)}


def _alive_with_ends(lines: list[np.ndarray | None], ends: dict[int, list[tuple]]) -> tuple[list[np.ndarray], tuple]:
    """The paths left after joins (None: joined into another) and their ends in `path_ends`' form."""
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

    known: the paths' `path_ends`, when the caller has them; the result's are returned with the paths.
    fresh: end points (F×2); if given, only pairs with one of these ends are tried (the others were before).
    walked: per path, the length `_walk_ends` added to it (summed over a join; returned with the paths)."""
    walked = list(walked) if walked is not None else [0.0] * len(polylines)
    if len(polylines) < 2:
        return polylines, known if known is not None else path_ends(polylines, dt_r), walked
    cos_max = np.cos(np.radians(p.evidence_max_angle_deg))
    lines: list[np.ndarray | None] = list(polylines)
    rejected: set[tuple] = set()  # pairs of end points whose curve the photo did not support (points stay put
    # through joins, where a path's index and side may come to name another end)

    colour: dict[tuple[int, bool], np.ndarray] = {}  # (line, at its start?) → Lab, for ends that need it

    def colours_of(es: list[tuple]) -> np.ndarray:
        todo = [e for e in es if (e[0], e[1]) not in colour]
        if todo:
            r = np.array([e[4] for e in todo])
            for e, c in zip(todo, end_colours(rgb, [lines[e[0]] for e in todo], [e[1] for e in todo],
                                               np.maximum(8.0, 4 * r))):
                colour[(e[0], e[1])] = c
        return np.array([colour[(e[0], e[1])] for e in es])

    ends = _end_records(lines, list(range(len(lines))), dt_r, known)
    for _ in range(len(lines)):
        if time.perf_counter() > deadline:
            raise TimeBudgetExceeded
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


def _side_offset(radius: np.ndarray) -> np.ndarray:
    """How far beside a cable's centreline the walk and the end location read the surface (px): clear of the
    cable itself even where its mask is only a stripe of it, as the evidence bridge's probe."""
    return np.maximum(radius, 4.5) + 2.0 + 2.5


def _walk_reference(own: np.ndarray, own_lab: np.ndarray, p: DloParams) -> tuple[np.ndarray, np.ndarray]:
    """The walk's test, per end, from the cable itself at a few points just inside that end (E×k contrasts and
    E×k×3 Lab colours, `side_contrast`): a point past the end counts as cable when it differs from both sides by
    more than this threshold — walk_contrast_factor·min_contrast, and at least half what the cable does
    (texture beside a cable is weaker) — and its colour is within walk_max_colour of this colour."""
    threshold = np.maximum(p.walk_contrast_factor * p.min_contrast, 0.5 * np.median(own, axis=1))
    return threshold, own_lab.mean(axis=1)


def _walk_ends(polylines: list[np.ndarray], rgb: np.ndarray, m: np.ndarray, p: DloParams, deadline: float,
               known: tuple, fixed: np.ndarray | None = None) -> tuple[list[np.ndarray], tuple, list[float]]:
    """Extend path ends past the mask along the cable the photo still shows (a segmenter that lost a pale
    stretch or a wire's last centimetres). Each move looks `walk_step_px` × 1 … 5 ahead along three headings
    (the last, ±12°) and takes the heading whose five points differ most from the surface on both sides
    (`side_contrast`); a point counts when its colour is within `walk_max_colour` of the cable's at its end and
    it differs from both sides by more than walk_contrast_factor·min_contrast and by half what the cable's last
    12 px do; two misses in a row end the walk at the last hit, and a walk with fewer than `walk_min_points`
    counted points past the mask adds nothing (a real tip's blurred edge). A walk also ends at the image's
    edge, where it reaches the mask (another cable, or a piece the evidence bridge may join) and after
    `walk_max_px`. Only paths at least `min_length_px` long walk: a stub is not made a cable by walking along an
    edge or a ferrule; nor do the ends `fixed` names (L×2 bool: per path its start and end). All ends walk
    together. known: the paths' `path_ends`; returned updated (a walked end: its last point and heading), with
    the length each path gained."""
    if not polylines:
        return polylines, known, []
    h, w = m.shape
    active = np.repeat(polyline_lengths(polylines) >= p.min_length_px, 2)
    if fixed is not None:
        active &= ~np.asarray(fixed, bool).reshape(-1)
    if not active.any():
        return polylines, known, [0.0] * len(polylines)
    n_ends = len(active)
    start_pos, start_dir, rs = known
    r2 = np.repeat(rs, 2)
    pos, heading = start_pos.copy(), start_dir.copy()
    off = _side_offset(r2)
    turn = np.radians([-12.0, 0.0, 12.0])
    n_turn = len(turn)
    cos_t, sin_t = np.cos(turn), np.sin(turn)
    n_ahead = 5  # points per move, each heading's points on a straight line
    ahead = p.walk_step_px * np.arange(1, n_ahead + 1)
    # The cable itself over its last 12 px, which a walked point must match (`_walk_reference`).
    back = np.array([pl[min(k, len(pl) - 1)] if s else pl[max(len(pl) - 1 - k, 0)]
                     for pl in polylines for s in (True, False) for k in (4, 8, 12)])
    tang = np.repeat(-start_dir, 3, axis=0)
    own, _, own_lab = side_contrast(rgb, back, np.stack([-tang[:, 1], tang[:, 0]], axis=1), np.repeat(off, 3),
                                     p.min_contrast)
    threshold, colour = _walk_reference(own.reshape(-1, 3), own_lab.reshape(-1, 3, 3), p)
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
            raise TimeBudgetExceeded
        d = heading[idx]
        dk = np.stack([d[:, :1] * cos_t - d[:, 1:] * sin_t, d[:, :1] * sin_t + d[:, 1:] * cos_t], axis=-1)
        q = pos[idx, None, None, :] + ahead[None, None, :, None] * dk[:, :, None, :]  # E×n_turn×n_ahead×2
        nrm = np.broadcast_to(np.stack([-dk[..., 1], dk[..., 0]], axis=-1)[:, :, None, :], q.shape)
        contrast, _, lab = side_contrast(rgb, q.reshape(-1, 2), nrm.reshape(-1, 2),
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


def locate_ends(lines: list[np.ndarray], radii: list[float], rgb: np.ndarray, p: DloParams,
                fixed: np.ndarray | None = None) -> tuple[list[np.ndarray], np.ndarray]:
    """The last px of each end read off the photo: from the end (at the mask's edge), straight on along its
    direction in 0.5 px steps up to `end_locate_px`, every point that passes the walk's test (the cable's
    colour at its end, a contrast from both sides above walk_contrast_factor·min_contrast and half the cable's
    own) counts, up to the first that fails; the end moves to where the contrast crosses that threshold, when
    at least two points (1 px) counted. A segmenter whose mask fades before a wire's cut end (a network's
    blur) loses a few px there, fewer than a walk (`walk_min_points` moves of `walk_step_px`) can take back.
    Ends at the image's frame stay, and so do those `fixed` names (L×2 bool: per line its start and end).
    Returns the lines, each extended by a point at its moved ends (the same array where neither moved), and
    the px each end moved (L×2)."""
    gains = np.zeros((len(lines), 2))
    if not lines or p.end_locate_px <= 0:
        return lines, gains
    h, w = rgb.shape[:2]
    r = np.repeat(np.asarray(radii, float), 2)
    at_start = np.tile([True, False], len(lines))
    d = end_directions([pl for pl in lines for _ in (0, 1)], at_start, skip=0.0, window=np.maximum(8.0, 4 * r))
    ends = np.array([e for pl in lines for e in (pl[0], pl[-1])])
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1)
    off = _side_offset(r)
    inside = np.array([2.0, 4.0, 6.0])  # the cable's own colour and contrast, just inside its end
    steps = np.arange(1, int(p.end_locate_px / 0.5) + 1) * 0.5
    back = ends[:, None] - inside[None, :, None] * d[:, None]
    ahead = ends[:, None] + steps[None, :, None] * d[:, None]
    E, S = len(ends), len(steps)
    contrast, _, lab = side_contrast(rgb, np.concatenate([back.reshape(-1, 2), ahead.reshape(-1, 2)]),
                                     np.concatenate([np.repeat(nrm, 3, axis=0), np.repeat(nrm, S, axis=0)]),
                                     np.concatenate([np.repeat(off, 3), np.repeat(off, S)]), p.min_contrast)
    threshold, colour = _walk_reference(contrast[:3 * E].reshape(E, 3), lab[:3 * E].reshape(E, 3, 3), p)
    c_ahead, lab_ahead = contrast[3 * E:].reshape(E, S), lab[3 * E:].reshape(E, S, 3)
    hit = (c_ahead > threshold[:, None]) & (np.linalg.norm(lab_ahead - colour[:, None], axis=-1) <= p.walk_max_colour)
    margin = 2.0
    in_view = ((ahead[..., 0] >= margin) & (ahead[..., 1] >= margin) & (ahead[..., 0] <= w - 1 - margin)
               & (ahead[..., 1] <= h - 1 - margin))
    n_hit = np.logical_and.accumulate(hit & in_view, axis=1).sum(axis=1)
    # The end: where the contrast crosses the threshold between the last hit and the first miss (linear).
    # One hit is the blur of an end the mask already has right: at least two (1 px) move it.
    k = np.clip(n_hit, 1, S - 1)
    rows = np.arange(E)
    c0, c1 = c_ahead[rows, k - 1], c_ahead[rows, k]
    frac = np.clip((c0 - threshold) / np.maximum(c0 - c1, 1e-6), 0.0, 1.0)
    free = np.ones(E, bool) if fixed is None else ~np.asarray(fixed, bool).reshape(-1)
    gain = np.where((n_hit >= 2) & in_view[:, 0] & free, 0.5 * (n_hit + frac), 0.0)
    out = list(lines)
    for i, pts in enumerate(lines):
        g0, g1 = gain[2 * i], gain[2 * i + 1]
        if g0 > 0 or g1 > 0:
            head = [(ends[2 * i] + g0 * d[2 * i])[None]] if g0 > 0 else []
            tail = [(ends[2 * i + 1] + g1 * d[2 * i + 1])[None]] if g1 > 0 else []
            out[i] = np.concatenate(head + [pts] + tail)
    return out, gain.reshape(-1, 2)


def follow_the_photo(polylines: list[np.ndarray], known: tuple, rgb: np.ndarray, m: np.ndarray,
                      dt_r: np.ndarray, p: DloParams, deadline: float) -> tuple[list[np.ndarray], list[float]]:
    """Gaps the photo shows a cable across are bridged; then every end walks on along what the photo still
    shows, and the ends that walked up to another piece are bridged to it. known: the paths' `path_ends`.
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
