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
   with the surface on both sides); with the image, before the fit, each path's ends are read off the
   photo's last px (`locate_ends`: a mask that fades before a cut end).

This module holds the parameters, the public functions and the order of the steps, and steps 0, 5's trim and 6;
`perception._skeleton_graph` is steps 1–4 and the chaining of 5 (`skeleton_paths`), `perception._path_joins` the
rest of 5 (cuts at the frame, the gap bridges, the walk) and 6's end location, `perception._photo_sampling` what
they read off the photo; their inner pixel and point loops are compiled in `perception._kernels`.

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

from perception._path_joins import bridge_gaps, cut_at_frame_turns, follow_the_photo, locate_ends
from perception._photo_sampling import contrast_support, median_along
from perception._skeleton_graph import skeleton_paths
from perception._kernels import warm_up
from perception.curves import (arc_length, end_directions, fit_spline, fit_splines, polyline_lengths,
                               resample_polylines)
from perception.segment import build_lab_tables
from perception.types import (REFERENCE_CABLE_WIDTH_PX, REFERENCE_SIDE_PX, CableInstance, DloResult,
                              TimeBudgetExceeded)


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
    # With an image: each path end walks on past the mask while the photo shows a cable there (`_path_joins`).
    walk_max_px: float = 100.0
    walk_step_px: float = 3.0
    walk_contrast_factor: float = 1.5  # × min_contrast
    walk_min_points: int = 4  # a walk adds nothing unless this many of its points past the mask are hits
    walk_max_colour: float = 30.0  # Lab (L weighted 0.6) from the cable's colour at its end, for a point to count
    # With an image: each end's last px are read off the photo in 0.5 px steps, by the walk's test, up to this
    # far past where the mask or the walk stopped (`locate_ends`; 0 = off).
    end_locate_px: float = 12.0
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


def clear_of_mask(mask: np.ndarray, point: np.ndarray, reach_px: int = 2) -> bool:
    """Whether no mask pixel lies within `reach_px` (a square) of `point` (x, y px): an end that walked on past
    the mask along the photo (`follow_the_photo`, at least `walk_min_points` steps), not one that sits on the
    mask's edge and rounds off it."""
    x, y = int(round(float(point[0]))), int(round(float(point[1])))
    patch = mask[max(0, y - reach_px):max(0, y + reach_px + 1), max(0, x - reach_px):max(0, x + reach_px + 1)]
    return not np.any(patch)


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
    warm_up()  # the compiled loops: their first use in a process is no image's time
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
    except TimeBudgetExceeded:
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
    found = skeleton_paths(m, m255, dt, half, rgb, p, deadline)
    if isinstance(found, str):
        return DloResult.failure(found)
    polylines, crossings = found

    # The radius is read off `dt_r`: a half-resolution skeleton of a band an odd number of px wide lies 1.5 px
    # off its middle, where the distance transform reads 1.5 px short; its largest value within 2 px is the
    # radius (along a cable it is flat, so this adds nothing at the middle).
    dt_r = cv2.dilate(dt, np.ones((5, 5), np.uint8)) if half else dt
    polylines = cut_at_frame_turns(polylines, m, dt_r, p)
    polylines, ends = bridge_gaps(polylines, dt, dt_r, p, deadline)
    walked = [0.0] * len(polylines)  # px each path gained by walking on past the mask
    if rgb is not None:
        polylines, walked = follow_the_photo(polylines, ends, rgb, m, dt_r, p, deadline)
    paths_r, walked = _trim_and_regrow(polylines, walked, m, dt_r, p, deadline)
    edge_r: list[float | None] = [None] * len(paths_r)
    if p.subpixel:
        paths_r, edge_r = _centre_paths(paths_r, (m if fine is None else fine).astype(np.float32))
    located = np.zeros((len(paths_r), 2))  # px each end moved when read off the photo's last px
    # Only paths long enough to be kept: the located px do not count toward the length checks.
    todo = (np.flatnonzero(polyline_lengths([pts for pts, _ in paths_r]) - np.asarray(walked) >= p.min_length_px)
            .tolist() if rgb is not None and paths_r else [])
    if todo:
        # Not the walked ends: a walk already stops within a step of where the photo's wire does, and the
        # direction to read on along would be that of its ±12° moves.
        walked_end = np.array([[clear_of_mask(m, paths_r[i][0][0]), clear_of_mask(m, paths_r[i][0][-1])]
                               for i in todo])
        lines, moved = locate_ends([paths_r[i][0] for i in todo], [paths_r[i][1] for i in todo], rgb, p,
                                   walked_end)
        for i, pts, g in zip(todo, lines, moved):
            paths_r[i] = (pts, paths_r[i][1])
            located[i] = g
            walked[i] += float(g.sum())  # not counted by the length checks
    instances = _cable_instances(paths_r, walked, rgb, p, (h, w), edge_r, located)
    if not instances:
        return DloResult.failure("no cable in the image (no centreline longer than "
                                 f"{p.min_length_px:.0f} px)", mask=m255)
    return DloResult(ok=True, instances=instances, mask=m255, crossings=crossings)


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
    radii = median_along(dt_r, np.split(q, np.cumsum(sizes)[:-1])).tolist()
    paths_r: list[tuple[np.ndarray, float]] = []
    for (pts, s_arc), r in zip(cands, radii):
        if time.perf_counter() > deadline:
            raise TimeBudgetExceeded
        length = float(s_arc[-1])
        # The skeleton's last ~radius bends toward a corner of a square-cut end: cut it off, then re-grow the
        # end straight along the direction of the part before it, up to where the mask ends (a straight
        # segment to the new end point; the centring and the fit resample it).
        # An end that walked on past the mask along the photo (`follow_the_photo`) has no skeleton corner: it
        # keeps its length, which the filters still read as trimmed (a walk does not make a stub long enough).
        trim = min(r, 0.15 * length)
        if trim >= 1.0 and length > 2 * trim + 4:
            on = [not clear_of_mask(m, pts[0]), not clear_of_mask(m, pts[-1])]
            cand_walked[len(paths_r)] += trim * (2 - sum(on))
            cut = np.array([trim if on[0] else 0.0, length - trim if on[1] else length])
            ends = np.stack([np.interp(cut, s_arc, pts[:, 0]), np.interp(cut, s_arc, pts[:, 1])], axis=1)
            pts = np.concatenate([ends[:1], pts[(s_arc > cut[0]) & (s_arc < cut[1])], ends[1:]])
        paths_r.append((pts, r))
    radii = np.array([r for _, r in paths_r])
    dirs = end_directions([pts for pts, _ in paths_r for _ in (0, 1)], [True, False] * len(paths_r), skip=0.0,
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
                     p: DloParams, shape: tuple[int, int], edge_r: list[float | None],
                     located: np.ndarray) -> list[CableInstance]:
    """Stage 6's fit and filter: a spline each; what is too short, runs along the frame or (with an image)
    differs from the surface on at most one side is dropped. Longest first. Each instance reports its radius
    between the mask's edges (`edge_r`) where it was measured there: the checks are set in radii of the
    distance transform (half a px more on a pixel-exact band), and keep reading that one. located: per path,
    the px its two ends moved on the photo (`locate_ends`), which the seam check leaves out (a straight edge
    read on a few px past where it was found is still the edge it was)."""
    h, w = shape
    glimpse = min(p.min_glimpse_factor * p.min_length_px, p.max_glimpse_share * max(h, w))
    instances, reported, ends_moved = [], [], []
    fits = fit_splines([pts for pts, _ in paths_r], p.spacing_px, p.knot_spacing_px)
    for (pts, r), (out, tck, length), wk, er, g in zip(paths_r, fits, walked, edge_r, located):
        if length - wk < p.min_length_px or len(out) < 2:
            continue
        if _border_share(out, w, h, p.border_margin_px) > p.max_border_share:
            continue  # runs along the frame: an edge or vignetting, not a cable
        if length - wk < glimpse and at_frame(out[[0, -1]], shape).all():
            continue  # a short glimpse of a cable that crosses the view: neither tip in it
        instances.append(CableInstance(points=out, radius_px=r, tck=tck, length_px=length))
        reported.append(r if er is None else er)
        ends_moved.append(g)
    if rgb is not None and instances and (p.min_contrast_support > 0 or p.seam_max_alike > 0):
        # Differs from the surface on at most one side: an edge, a seam or a shadow, not a cable. Either check
        # can be off on its own (its parameter 0).
        support, alike = contrast_support(instances, rgb, p.min_contrast)
        kept = [k for k, (inst, sup, same, g) in enumerate(zip(instances, support, alike, ends_moved))
                if sup >= p.min_contrast_support and not (same < p.seam_max_alike
                                                          and inst.length_px >= p.seam_min_length_px
                                                          and _straightness_px(_inner(inst.points, g))
                                                          < p.seam_max_rms_px)]
        instances, reported = [instances[k] for k in kept], [reported[k] for k in kept]
    for inst, r in zip(instances, reported):
        inst.radius_px = r
    instances.sort(key=lambda c: -c.length_px)
    return instances


def _inner(points: np.ndarray, cut: np.ndarray) -> np.ndarray:
    """A polyline without its first cut[0] and last cut[1] px (all of it where that would leave < 2 points)."""
    if not cut.any():
        return points
    s = arc_length(points)
    keep = (s >= cut[0]) & (s <= s[-1] - cut[1])
    return points[keep] if keep.sum() >= 2 else points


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
                 cable_width_px: float | None = None, auto_tie: float = 0.05) -> DloResult:
    """Image → mask (`perception.segment`) → cable instances; elapsed_ms = {segment, instances, total}.

    cable_width_px: the cables' width in this image's px, where it is known to be beyond what the segmenters
    are made for (thick cables, close-ups: wider than `REFERENCE_CABLE_WIDTH_PX` in a 640×480 view). The image
    is then perceived at the size where they are that wide, and the result mapped back to its px. None: the
    image as it is (cables up to ≈ 20 px wide in a 640×480 view).

    method: "learned" | "classical" | "auto". Auto runs the classical segmenter and keeps its result when the
    cables it found explain at least `auto_min_explained` of its foreground: the classical rule assumes a plain
    surface, and a textured or cluttered one shows as foreground that the instance stage rejects. Otherwise
    the learned one runs too, and of the two results the one with fewer loose ends per px of cable is kept
    (`loose_ends_per_px`; the classical one on a tie, and within `auto_tie` of one: the same cables, measured
    a few px longer or shorter by the two segmenters, are no evidence for either): a real cable ends at the
    frame or at its tip, while a segmentation that breaks cables into pieces, or takes grain and clutter for
    cables, leaves ends all over the view. A classical result with no cable stands (the network finds "cables" in pure noise); so does it
    when the learned result has none. `result.segmenter` says which was kept.
    """
    auto = (auto_min_explained, auto_tie)
    if cable_width_px is not None:
        return _perceive_wide(rgb, segmenter, method, params, auto, cable_width_px)
    return _perceive_by(rgb, segmenter, method, params, auto)


def _perceive_by(rgb: np.ndarray, segmenter: Any, method: str, params: DloParams | None,
                 auto: tuple[float, float], as_crop: bool = False) -> DloResult:
    """`perceive_dlo` of the image as it is (`as_crop`: see `perception.segment.segment`; `auto`: its
    auto_min_explained and auto_tie)."""
    if method != "auto":
        res, _ = _perceive(rgb, segmenter, method, params, as_crop)
        return res
    min_explained, tie = auto
    first, explained = _perceive(rgb, None, "classical", params, as_crop)
    if not first.ok or explained >= min_explained:
        return first
    second, _ = _perceive(rgb, segmenter, "learned", params, as_crop)
    shape = rgb.shape[:2]
    better = second.ok and (loose_ends_per_px(second.instances, shape)
                            < (1.0 - tie) * loose_ends_per_px(first.instances, shape))
    kept = second if better else first
    kept.elapsed_ms = {k: first.elapsed_ms.get(k, 0.0) + second.elapsed_ms.get(k, 0.0)
                       for k in ("segment", "instances", "total")}
    return kept


def _perceive_wide(rgb: np.ndarray, segmenter: Any, method: str, params: DloParams | None,
                   auto: tuple[float, float], cable_width_px: float) -> DloResult:
    """`perceive_dlo` of an image whose cables are `cable_width_px` wide: resized so that they are
    `REFERENCE_CABLE_WIDTH_PX` wide, where they are wider than that in a 640×480 view of the scene."""
    from perception.segment import check_image, resize_mask

    if not np.isfinite(cable_width_px) or cable_width_px <= 0:
        return DloResult.failure(f"cable width must be a positive number of px, not {cable_width_px}")
    h, w = rgb.shape[:2] if check_image(rgb) is None else (0, 0)
    if not h or cable_width_px * REFERENCE_SIDE_PX / max(h, w) <= REFERENCE_CABLE_WIDTH_PX:
        return _perceive_by(rgb, segmenter, method, params, auto)  # (a bad image: its failure)
    t0 = time.perf_counter()
    f = REFERENCE_CABLE_WIDTH_PX / cable_width_px
    size = (max(16, int(round(w * f))), max(16, int(round(h * f))))
    small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    resizing = time.perf_counter() - t0
    # The resized image is smaller than the reference view, and its px are that view's px (cables as wide):
    # it is read as a cut from such a view, every size as it is, not as a coarser view of the whole scene.
    res = _perceive_by(small, segmenter, method, replace(params or DloParams(), reference_side_px=0.0), auto,
                       as_crop=True)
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
    # needs it) is not this image's; nor is loading the instance stage's compiled loops (≈ 0.3 s, once).
    seg_ms = seg.elapsed_ms
    warm_up()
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
