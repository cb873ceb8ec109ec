"""The photo sampled along curves, for the instance stage (`perception.dlo`): colours at path ends and along
paths, and the contrast of a curve's centre against the surface on both of its sides.

Only the sampled pixels are filtered and converted to Lab (a whole 640×480 image would cost more than the rest
of the stage); every function reads all its curves in one call.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception._kernels import positive_medians, side_distances, side_means
from perception.segment import LAB_WEIGHTS
from perception.types import CableInstance


def median_along(value: np.ndarray, lines: list[np.ndarray]) -> np.ndarray:
    """Per polyline, the median of the image `value` (H×W) at its points (rounded to pixels) over its positive
    values, where it has any (a cable's radius off the mask, where it was bridged or walked on along the photo,
    is no radius); all lines at once."""
    sizes = np.array([len(pl) for pl in lines])
    if not len(lines):
        return np.zeros(0, value.dtype)
    return positive_medians(value, np.concatenate(lines).astype(np.float64, copy=False), np.cumsum(sizes) - sizes,
                            sizes)


def end_colours(rgb: np.ndarray, lines: list[np.ndarray], at_start: list[bool], length: np.ndarray) -> np.ndarray:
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
    d, alike, _ = side_contrast(rgb, c, nrm, off, min_contrast)
    # A glossy cable's highlight runs along its middle and can be the surface's colour (a white streak on a
    # white table): where the centre does not differ, the cable's colour on both flanks of the streak, half a
    # radius to either side, does.
    weak = np.flatnonzero(d <= min_contrast)
    if len(weak):
        both = np.concatenate([weak, weak])  # both flanks in one sampling
        half = radius[weak] / 2
        flanks = side_contrast(rgb, c[both], nrm[both], off[both], min_contrast,
                                shift=np.concatenate([half, -half]))[0]
        d[weak] = np.maximum(d[weak], np.minimum(flanks[:len(weak)], flanks[len(weak):]))
    first = np.cumsum(sizes) - sizes
    return (np.add.reduceat((d > min_contrast).astype(np.float64), first) / sizes,
            np.add.reduceat(alike.astype(np.float64), first) / sizes)


def side_contrast(rgb: np.ndarray, centre: np.ndarray, normal: np.ndarray, off: np.ndarray,
                   min_contrast: float, shift: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At points (N×2 px) with unit normals, the Lab distance (L weighted 0.6) of the 3×3-averaged colour at the
    point from the segment between the colours `off` px to its left and right, whether those two are alike
    (within `min_contrast`), and the point's own (weighted) Lab colour. The distance is the one from both sides
    when they are alike, ≈ 0 across a blurred step edge, whose middle is a mix of the two sides. `shift` (px
    along the normal, per point) moves where the point's own colour is read, not its sides. Only the sampled
    pixels are filtered and converted."""
    if len(centre) == 0:
        return np.zeros(0, np.float32), np.zeros(0, bool), np.zeros((0, 3), np.float32)
    zero = np.zeros(len(centre)) if shift is None else np.asarray(shift, np.float64)
    px = side_means(np.ascontiguousarray(rgb), np.asarray(centre, np.float64), np.asarray(normal, np.float64),
                    np.asarray(off, np.float64), zero)
    lab = cv2.cvtColor(px[None], cv2.COLOR_RGB2LAB)[0]  # one row: OpenCV splits a conversion by rows
    return side_distances(lab, LAB_WEIGHTS, float(min_contrast))
