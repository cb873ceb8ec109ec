"""Cable foreground masks from RGB images: a learned segmenter (models.CableUNet) and a classical one.

Both take an H×W×3 uint8 RGB image and return a `SegmentationResult` whose mask is H×W uint8 {0, 255}; a bad
image (None, wrong shape or dtype, empty, constant colour such as all-white, NaN) gives ok=False with a reason.

- Learned: the compact U-Net trained by `cell train segmentation` on procedural scenes (+ sim renders). It runs at
  a working resolution whose longer side is `work_side` px (320 for a 640×480 photo: cables 3–10 px wide there,
  as in training), optionally also at coarser scales (the per-pixel maximum of the probability maps); the
  probability at the working resolution, specks removed, is resized back bilinearly and thresholded at 0.5.
- Classical: for plain backgrounds. The background is estimated by a median filter wider than any cable, and a
  pixel is foreground when its colour (Lab) is far from that background; the threshold adapts to the image (Otsu
  on the distance, floored); pixels that are the background in shadow (a darker copy of its colour) are not
  cable; parts wider than any cable are cut away (`remove_thick`: a gripper or a connector
  touching a cable), and of the rest thin elongated components survive, compact blobs and specks do not. All
  this runs on a copy at most 320 px wide; the borders of what survives are then drawn again at the image's
  own resolution (`fine_mask`, which `perception.dlo.perceive_dlo` reports and centres the cables on).

Which one runs is chosen by name (`segment(rgb, method=…)`), e.g. from the cell config's perception section.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import cv2
import numpy as np

from perception.types import REFERENCE_SIDE_PX, SegmentationResult

@functools.cache
def build_lab_tables() -> None:
    """Have OpenCV build its 8-bit Lab tables, once per process: it does so on the first RGB→Lab conversion
    (≈ 50 ms, 20× a 640×480 photo's). Called before an image's clock starts, so that its elapsed_ms is its own
    processing (the network's loading is not counted in it either); not at import, which commands that read no
    image (`cell check`, `cell skills`) would pay."""
    cv2.cvtColor(np.zeros((1, 1, 3), np.uint8), cv2.COLOR_RGB2LAB)


def check_image(rgb: Any) -> str | None:
    """None if `rgb` is a usable H×W×3 uint8 image, else a one-line reason."""
    if rgb is None:
        return "no image"
    if not isinstance(rgb, np.ndarray):
        return f"image is a {type(rgb).__name__}, expected a numpy array"
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        return f"image has shape {rgb.shape}, expected H×W×3"
    if rgb.shape[0] < 16 or rgb.shape[1] < 16:
        return f"image is empty or too small ({rgb.shape[1]}×{rgb.shape[0]} px, need ≥ 16×16)"
    if rgb.dtype != np.uint8:
        if np.issubdtype(rgb.dtype, np.floating) and not np.isfinite(rgb).all():
            return "image contains NaN or infinite values"
        return f"image dtype is {rgb.dtype}, expected uint8"
    # A channel's range is at least twice its standard deviation, so a std above 1 already means "not blank";
    # one pass of cv2.meanStdDev (0.1 ms) instead of numpy's per-channel min/max (≈ 20 ms at 640×480).
    if float(cv2.meanStdDev(np.ascontiguousarray(rgb))[1].max()) > 1.0:
        return None
    lo, hi = rgb.reshape(-1, 3).min(axis=0), rgb.reshape(-1, 3).max(axis=0)
    if int((hi.astype(int) - lo.astype(int)).max()) <= 2:
        return f"image is blank (constant colour {tuple(int(v) for v in lo)})"
    return None


def resize_mask(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A 0/255 mask resized to `size` (w, h): bilinear, then cut at half, so an edge moves by under a px."""
    return np.where(cv2.resize(mask, size, interpolation=cv2.INTER_LINEAR) > 127, 255, 0).astype(np.uint8)


def _clean(mask: np.ndarray, min_area: int, min_elongation: float) -> np.ndarray:
    """Drop components smaller than `min_area` px or less elongated (length²/area) than `min_elongation`.

    A component touching the image border needs only half the elongation: the frame cuts it, so what is seen
    may be the short end of a wire (a stub sticking out of the gripper into the camera's view).
    """
    H, W = mask.shape[:2]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    w, h = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    area = stats[:, cv2.CC_STAT_AREA].astype(np.float64)
    cut = (x == 0) | (y == 0) | (x + w == W) | (y + h == H)
    # A cable's bounding-box diagonal is long relative to its area / diagonal (its width).
    elongation = (w.astype(np.float64) ** 2 + h.astype(np.float64) ** 2) / np.maximum(area, 1.0)
    keep = (area >= min_area) & (elongation >= np.where(cut, min_elongation / 2, min_elongation))
    keep[0] = False  # the background
    return (keep.astype(np.uint8) * np.uint8(255))[labels]


def remove_thick(mask: np.ndarray, max_width_px: float) -> np.ndarray:
    """Clear the parts of a 0/255 mask wider than `max_width_px` (blobs: grippers, connectors, tools).

    A cable is never wider than that; where the distance transform exceeds half of it, the region within that
    distance (the blob's body) is removed, and what stays attached (the cables) is kept.
    """
    half = max_width_px / 2.0
    dt = cv2.distanceTransform((mask > 0).astype(np.uint8), cv2.DIST_L2, 3)
    core = (dt > half).astype(np.uint8)
    if not core.any():
        return mask
    k = int(2 * np.ceil(1.5 * half) + 5)  # corners of a rectangular blob lie √2·half from its core
    body = cv2.dilate(core, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    out = mask.copy()
    out[body > 0] = 0
    return out


LAB_WEIGHTS = np.float32([0.6, 1.0, 1.0])  # L, a, b in colour distances: shading moves lightness more than hue
SHADOW_GAINS = (0.5, 0.97)  # the share of the background's light that a pixel in shadow keeps (`shadow_like`)


def shadow_like(rgb: np.ndarray, background: np.ndarray, max_residual: float,
                gain_range: tuple[float, float] = SHADOW_GAINS) -> np.ndarray:
    """Pixels that look like the background in shadow: a darker copy of its colour (H×W bool).

    A shadow scales the light reaching the surface, so a shadowed pixel p ≈ k·b (RGB, b the local background)
    with a gain k < 1 and little else changed. p is shadow-like when the best gain k = ⟨p, b⟩/⟨b, b⟩ lies in
    `gain_range` and the rest, |p − k·b| / |b|, is below `max_residual`. A cable differs in hue (a residual) or
    is far darker than a shadow (black and dark cables: k below the range).
    """
    p = rgb.astype(np.float32)
    b = background.astype(np.float32) + 1.0
    dot = functools.partial(np.einsum, "...k,...k->...")  # over the colour axis: 3-4× numpy's sum(axis=-1)
    bb = dot(b, b)
    k = dot(p, b) / bb
    r = p - k[..., None] * b
    return (k >= gain_range[0]) & (k <= gain_range[1]) & (dot(r, r) < np.float32(max_residual) ** 2 * bb)


def is_grey(rgb: np.ndarray, max_spread: int = 3, max_share: float = 0.01) -> bool:
    """True for a photo without colour (a mono camera's, or a grey one stored as RGB): at most `max_share` of its
    pixels have channels more than `max_spread` apart (JPEG and a hot pixel leave a few)."""
    r, g, b = cv2.split(np.ascontiguousarray(rgb))
    spread = cv2.max(cv2.max(cv2.absdiff(r, g), cv2.absdiff(g, b)), cv2.absdiff(r, b))
    return cv2.countNonZero((spread > max_spread).view(np.uint8)) <= max_share * spread.size


def segment_classical(rgb: np.ndarray, max_cable_width_px: float = 24.0, min_contrast: float = 12.0,
                      min_area_px: int = 60, shadow_residual: float = 0.05, grey_shadow_min_gain: float = 0.7,
                      reference_side_px: float = REFERENCE_SIDE_PX) -> SegmentationResult:
    """Cables as thin structures that differ in colour from the local background (plain-ish backgrounds).

    max_cable_width_px: widest cable expected (px); sets the background filter size (2× it). It and
    `min_area_px` are px of a view whose longer side is `reference_side_px` (a 640×480 camera); on a bigger
    image they scale up with that side, so that the same view at a higher resolution gives the same mask. A
    smaller image keeps them as they are: it is as likely a crop as a coarser view, and a width limit set too
    wide costs little.
    min_contrast: the least Lab distance (ΔE-like units) counted as foreground.
    shadow_residual: pixels that are the background in shadow within this residual are not foreground
    (`shadow_like`; 0 keeps them). Cables cast soft shadows beside themselves, which would widen the mask
    and shift the centreline toward the shadow.
    grey_shadow_min_gain: in a photo without colour (`is_grey`) every darker pixel is a darker copy of the
    background, so the residual tells a shadow from nothing; there a pixel is shadow only when it keeps at
    least this share of the background's light (a soft contact shadow), and a cable darker than that stays.
    """
    build_lab_tables()
    t0 = time.perf_counter()
    reason = check_image(rgb)
    if reason:
        return SegmentationResult.failure(reason, "classical")
    h, w = rgb.shape[:2]
    scale = min(1.0, 320.0 / max(h, w))
    if reference_side_px > 0 and max(h, w) > reference_side_px:  # the sizes, in this image's px
        max_cable_width_px *= max(h, w) / reference_side_px
        min_area_px *= (max(h, w) / reference_side_px) ** 2
    small = cv2.resize(rgb, (max(16, int(w * scale)), max(16, int(h * scale))), interpolation=cv2.INTER_AREA)
    k = int(max_cable_width_px * scale * 2) | 1
    k = max(5, k)
    lab8 = cv2.cvtColor(small, cv2.COLOR_RGB2LAB)
    bg8 = np.stack([cv2.medianBlur(np.ascontiguousarray(lab8[..., c]), k) for c in range(3)], axis=-1)
    bg = bg8.astype(np.float32)
    lab = lab8.astype(np.float32)
    dist = np.linalg.norm((lab - bg) * LAB_WEIGHTS, axis=-1)
    d8 = np.clip(dist * 4, 0, 255).astype(np.uint8)
    otsu, _ = cv2.threshold(d8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    thr = max(min_contrast, otsu / 4.0)
    fg = dist > thr
    gains = (grey_shadow_min_gain, SHADOW_GAINS[1]) if is_grey(small) else SHADOW_GAINS
    if shadow_residual > 0:
        fg &= ~shadow_like(small, cv2.cvtColor(bg8, cv2.COLOR_LAB2RGB), shadow_residual, gains)
    fg = fg.astype(np.uint8) * 255
    min_area = max(4, int(min_area_px * scale * scale))
    fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    fg = _clean(fg, min_area, min_elongation=6.0)  # compact blobs go whole, before they are cut into slivers
    fg = remove_thick(fg, max_cable_width_px * scale)
    fg = _clean(fg, min_area, min_elongation=6.0)
    mask = resize_mask(fg, (w, h))
    fine = _borders_at_full_resolution(rgb, mask, bg8, thr, shadow_residual, gains) if scale < 1.0 else None
    return SegmentationResult(ok=True, mask=mask, method="classical", fine_mask=fine,
                              elapsed_ms=(time.perf_counter() - t0) * 1e3)


def _borders_at_full_resolution(rgb: np.ndarray, mask: np.ndarray, background_lab: np.ndarray, threshold: float,
                                shadow_residual: float, gains: tuple[float, float]) -> np.ndarray:
    """The classical mask's borders drawn again at the image's own resolution.

    The foreground is found on a copy at most 320 px wide, where a 3 px wire is 1.5 px wide: enlarged back, its
    borders are a coarse px off on either side (the MuJoCo cell's wires came out 25 % too wide). Here each px
    within 2 px of the enlarged mask is tested again, at full resolution, by the same rule (Lab distance from
    the background above `threshold`, not shadow-like); the background itself, which varies slowly, is the
    small copy's, enlarged. What is foreground is still decided by the small copy (components, widths, blobs):
    only px beside it can join, so no new component appears. (Read by the instance stage, these thinner and
    more ragged bands broke faint cables into pieces: the dev photos' count accuracy fell 0.550 → 0.433.)
    """
    h, w = mask.shape
    found = cv2.findNonZero(cv2.dilate(mask, np.ones((5, 5), np.uint8)))
    if found is None:
        return mask
    xs, ys = found.reshape(-1, 2).T
    n = len(xs)
    # The background at those px: the small copy's, read bilinearly there (pixel centres: x + 0.5 = (x' + 0.5)·w/w'),
    # in rows of 4096 (remap's limit is 32767 a side).
    rows = -(-n // 4096)
    sh, sw = background_lab.shape[:2]
    map_x = np.zeros(rows * 4096, np.float32)
    map_y = np.zeros(rows * 4096, np.float32)
    map_x[:n] = (xs.astype(np.float32) + np.float32(0.5)) * np.float32(sw / w) - np.float32(0.5)
    map_y[:n] = (ys.astype(np.float32) + np.float32(0.5)) * np.float32(sh / h) - np.float32(0.5)
    bg_lab = cv2.remap(background_lab, map_x.reshape(rows, 4096), map_y.reshape(rows, 4096), cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE).reshape(1, -1, 3)[:, :n]  # 1×N×3
    flat = ys.astype(np.int64) * w + xs
    px = np.ascontiguousarray(rgb).reshape(-1, 3).take(flat, axis=0)[None]
    diff = (cv2.cvtColor(px, cv2.COLOR_RGB2LAB).astype(np.float32) - bg_lab) * LAB_WEIGHTS
    keep = np.einsum("ijk,ijk->j", diff, diff) > np.float32(threshold) ** 2
    if shadow_residual > 0 and keep.any():
        k = np.flatnonzero(keep)
        pk, bk = px[0].take(k, axis=0)[None], bg_lab[0].take(k, axis=0)[None]  # (fancy indexing is 4× slower)
        keep[k] = ~shadow_like(pk, cv2.cvtColor(bk, cv2.COLOR_LAB2RGB), shadow_residual, gains)[0]
    out = np.zeros(h * w, np.uint8)
    out[flat[keep]] = 255
    return out.reshape(h, w)


_MIRROR_DIMS = {"h": (-1,), "v": (-2,)}  # N×C×H×W dims that mirror an image left to right / top to bottom


class LearnedSegmenter:
    """The trained CableUNet as a callable: `LearnedSegmenter()(rgb) → SegmentationResult`.

    model: a `models.CableUNet` (or None → the weights shipped with the package). work_side: the working
    resolution's longer side in px. threshold: probability for foreground; low_threshold: pixels above it are
    foreground too where they connect to pixels above `threshold` (hysteresis). threads: torch CPU threads.
    scales: working resolutions as factors of `work_side`; the probability is the maximum over them. One scale
    by default: the network is most reliable on cables 2–7 px wide at the working resolution, which is what a
    640×480 photo of a cell holds. `scales=(1.0, 0.5)` adds a half-resolution pass (+25 % compute) that
    catches flat cables wider than that (close-ups) but widens every mask: on held-out procedural scenes and
    sim frames the pooled IoU drops from 0.69 / 0.74 to 0.53 / 0.47 with it (docs/perception.md).
    mirrors: the image is also read mirrored — "h" left to right, "v" top to bottom, one pass each, in one batch
    with the image — and the logits, each mirrored back, are averaged (test-time augmentation: the network's
    errors differ between an image and its mirror, a cable does not). By default top to bottom: on the real dev
    photos the learned pipeline's instance F1 0.808 → 0.846, on held-out procedural scenes its count accuracy
    0.383 → 0.567, for twice the network's time (docs/perception.md, Segmentation); `mirrors=()` is one pass.
    The model is passed in (no global state); loading the default weights happens once per instance.
    """

    def __init__(self, model: Any = None, work_side: int = 320, threshold: float = 0.5, threads: int | None = None,
                 min_area_px: int = 40, scales: tuple[float, ...] = (1.0,), low_threshold: float = 0.3,
                 mirrors: tuple[str, ...] = ("v",)):
        import torch

        if model is None:
            from models.weights import load_segmenter

            model, self.meta = load_segmenter()
        else:
            self.meta = {}
        from models.unet import for_inference

        self.model = for_inference(model.eval())  # BatchNorm folded, channels-last: the same logits, faster
        self.work_side = int(work_side)
        self.threshold = float(threshold)
        self.low_threshold = min(float(low_threshold), self.threshold)
        self.min_area_px = int(min_area_px)
        self.scales = tuple(float(f) for f in scales)
        bad = [m for m in mirrors if m not in _MIRROR_DIMS]
        if bad:
            raise ValueError(f"mirrors: {bad[0]!r} is not a mirror (use 'h' or 'v')")
        self.mirrors = tuple(mirrors)
        if threads:
            torch.set_num_threads(int(threads))

    def __call__(self, rgb: np.ndarray, as_crop: bool = False) -> SegmentationResult:
        """The mask of `rgb`, read at the working resolution; `as_crop`: an image smaller than the reference view
        is read at the scale a reference view is (its px are that view's), not enlarged to the working side."""
        import torch

        t0 = time.perf_counter()
        reason = check_image(rgb)
        if reason:
            return SegmentationResult.failure(reason, "learned")
        h, w = rgb.shape[:2]
        side = max(max(h, w), REFERENCE_SIDE_PX) if as_crop else max(h, w)
        base = None  # the probability at the finest working resolution, the maximum over the scales
        for factor in sorted(self.scales, reverse=True):
            scale = self.work_side * factor / side
            sw, sh = max(16, int(round(w * scale))), max(16, int(round(h * scale)))
            small = cv2.resize(rgb, (sw, sh), interpolation=cv2.INTER_AREA)
            # H×W×3 viewed as N×C×H×W is channels-last already (the layout of the weights); this keeps it so.
            x = torch.from_numpy(np.ascontiguousarray(small)).permute(2, 0, 1)[None].float().div_(255.0)
            if self.mirrors:
                x = torch.cat([x] + [x.flip(_MIRROR_DIMS[m]) for m in self.mirrors])
            x = x.contiguous(memory_format=torch.channels_last)
            with torch.inference_mode():
                out = self.model(x)[:, 0]
                for k, m in enumerate(self.mirrors, start=1):
                    out[0] += out[k].flip(_MIRROR_DIMS[m])  # (H×W: the same dims from the end)
                logits = (out[0] / (1 + len(self.mirrors))).numpy()
            p_small = (1.0 / (1.0 + np.exp(-logits))).astype(np.float32)
            if base is None:
                base = p_small
            else:
                np.maximum(base, cv2.resize(p_small, base.shape[::-1], interpolation=cv2.INTER_LINEAR), out=base)
        # Specks are dropped at the working resolution (a quarter of the pixels of a 640×480 photo); the kept
        # parts are then resized bilinearly to the photo, where nothing else crosses the threshold.
        # Hysteresis (as Canny does for edges): pixels above `low_threshold` count where they connect to pixels
        # above `threshold`. A thin or pale cable's probability sags below 0.5 along stretches (beside a crossing,
        # under a highlight) and one threshold cuts it into pieces.
        bh, bw = base.shape
        # min_area_px is px of the reference view: the same share of any photo's frame, at the working resolution
        # (of a crop: the same px as in that view).
        min_area = max(1, int(round(self.min_area_px * (max(bw, bh) * side / max(h, w) / REFERENCE_SIDE_PX) ** 2)))
        # One labelling does both: a component is kept when it reaches `threshold` and is no speck.
        weak = (base > self.low_threshold).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(weak, connectivity=8)
        keep = np.zeros(n, bool)
        keep[labels[base > self.threshold]] = True
        keep &= stats[:, cv2.CC_STAT_AREA] >= min_area
        keep[0] = False
        base[~keep[labels]] = 0.0
        prob = cv2.resize(base, (w, h), interpolation=cv2.INTER_LINEAR) if (bh, bw) != (h, w) else base
        mask = (prob > self.low_threshold).astype(np.uint8) * np.uint8(255)
        return SegmentationResult(ok=True, mask=mask, method="learned", probability=prob,
                                  elapsed_ms=(time.perf_counter() - t0) * 1e3)


@functools.lru_cache(maxsize=1)
def default_segmenter() -> LearnedSegmenter:
    """The LearnedSegmenter with the package's shipped weights, loaded once per process (read-only afterwards)."""
    return LearnedSegmenter()


def segment(rgb: np.ndarray, method: str = "learned", segmenter: LearnedSegmenter | None = None,
            as_crop: bool = False, **kwargs) -> SegmentationResult:
    """Cable mask by `method` ("learned" | "classical"); `segmenter` reuses a loaded LearnedSegmenter.

    as_crop: the image's px are those of the reference view (a cut from a 640×480 view, or an image resized so
    that its cables are as wide as in one), however small it is. The classical segmenter reads every image
    smaller than that view so; the learned one otherwise reads a small image as a coarser view of a whole
    scene, and enlarges it to its working resolution.
    """
    build_lab_tables()  # the instance stage converts to Lab too: not in the first image's time, either segmenter
    if method == "classical":
        return segment_classical(rgb, **kwargs)
    if method == "learned":
        try:
            seg = segmenter if segmenter is not None else (LearnedSegmenter(**kwargs) if kwargs
                                                           else default_segmenter())
        except (FileNotFoundError, ValueError) as e:
            return SegmentationResult.failure(f"learned segmenter unavailable: {e}", "learned")
        return seg(rgb, as_crop=True) if as_crop else seg(rgb)
    return SegmentationResult.failure(f"unknown segmentation method {method!r} (use 'learned' or 'classical')")
