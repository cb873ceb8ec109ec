"""Procedural cable images with exact masks, heavily domain-randomised, for training the segmenter from scratch.

No pretrained weights and no real training photos are available, so the network must learn "cable" from
geometry and shading alone: smooth tubes of near-constant width with a cylindrical shading profile, drawn over
backgrounds chosen to be hard (textured noise, wood-like grain, cloth, paper sheets with straight edges, clutter
blobs, lighting gradients) and then degraded (blur, sensor noise, JPEG). Every sample is a pure function of its
`numpy.random.Generator`, so a dataset is reproducible from one seed.

Image scale: samples are drawn at the segmenter's working resolution (a 640×480 photo is segmented at 320×240),
so cable widths here are 1.5–10 px, i.e. 3–20 px in a full-size photo.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class SynthSample:
    """One training sample: rgb H×W×3 uint8 (RGB), mask H×W uint8 {0, 1}, centrelines: list of N×2 (x, y) px."""

    rgb: np.ndarray
    mask: np.ndarray
    centrelines: list[np.ndarray]


def _smooth_noise(rng: np.random.Generator, h: int, w: int, cells: int) -> np.ndarray:
    """Value noise in [0, 1]: a cells×cells random grid upsampled bicubically to h×w."""
    g = rng.random((max(2, cells), max(2, cells))).astype(np.float32)
    n = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    n -= n.min()
    return n / max(float(n.max()), 1e-6)


def _random_colour(rng: np.random.Generator) -> np.ndarray:
    """An RGB colour in [0, 255]: saturated hues, greys, near-white and near-black all occur."""
    kind = rng.random()
    if kind < 0.55:
        hsv = np.uint8([[[rng.integers(0, 180), rng.integers(120, 256), rng.integers(60, 256)]]])
    elif kind < 0.8:
        hsv = np.uint8([[[rng.integers(0, 180), rng.integers(0, 80), rng.integers(20, 256)]]])
    else:
        hsv = np.uint8([[[rng.integers(0, 180), rng.integers(0, 256), rng.integers(10, 90)]]])
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32)


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A float32 H×W×3 background in [0, 255] mixing plain, noisy, grain and cloth textures."""
    base = _random_colour(rng) if rng.random() < 0.7 else np.full(3, rng.uniform(170, 250), np.float32)
    img = np.broadcast_to(base, (h, w, 3)).astype(np.float32).copy()
    kind = rng.integers(0, 5)
    if kind == 1:  # blotchy value noise
        n = _smooth_noise(rng, h, w, int(rng.integers(3, 30)))
        img *= (0.6 + 0.8 * n)[..., None]
    elif kind == 2:  # wood-like grain: stretched noise, then sinusoidal rings
        n = _smooth_noise(rng, h, w, int(rng.integers(4, 12)))
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        ang = rng.uniform(0, np.pi)
        u = xx * np.cos(ang) + yy * np.sin(ang)
        rings = 0.5 + 0.5 * np.sin(u * rng.uniform(0.05, 0.4) + 8 * n)
        img *= (0.75 + 0.4 * rings)[..., None]
    elif kind == 3:  # cloth / carpet: fine high-frequency noise blurred a little
        n = rng.random((h, w)).astype(np.float32)
        n = cv2.GaussianBlur(n, (0, 0), rng.uniform(0.5, 1.5))
        img *= (0.7 + 0.6 * n)[..., None]
    elif kind == 4:  # two-tone mix of two colours through smooth noise
        other = _random_colour(rng)
        n = _smooth_noise(rng, h, w, int(rng.integers(2, 8)))[..., None]
        img = img * n + other * (1 - n)
    # Paper sheets / table edges: large rectangles give long straight high-contrast edges (not cables).
    for _ in range(int(rng.integers(0, 3))):
        col = _random_colour(rng) if rng.random() < 0.5 else np.full(3, rng.uniform(200, 255), np.float32)
        cx, cy = rng.uniform(-0.2, 1.2) * w, rng.uniform(-0.2, 1.2) * h
        rect = ((cx, cy), (rng.uniform(0.4, 1.5) * w, rng.uniform(0.4, 1.5) * h), rng.uniform(0, 180))
        pts = cv2.boxPoints(rect).astype(np.int32)
        layer = np.zeros((h, w), np.uint8)
        cv2.fillPoly(layer, [pts], 1)
        img[layer > 0] = col * rng.uniform(0.85, 1.05)
    return img


def _clutter(rng: np.random.Generator, img: np.ndarray, cover: np.ndarray | None = None) -> None:
    """Distractors that are not cables: filled blobs, polygons, and short thick bars (screws, tools, labels).

    `cover`, if given, is a mask whose pixels under the drawn distractors are cleared (occluded cable).
    """
    h, w = img.shape[:2]
    layer = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(0, 7))):
        col = tuple(float(c) for c in _random_colour(rng))
        kind = rng.integers(0, 3)
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        if kind == 0:
            axes = (int(rng.integers(4, w // 5)), int(rng.integers(4, h // 5)))
            ang = float(rng.uniform(0, 180))
            cv2.ellipse(img, c, axes, ang, 0, 360, col, -1, cv2.LINE_AA)
            cv2.ellipse(layer, c, axes, ang, 0, 360, 1, -1)
        elif kind == 1:
            n = int(rng.integers(3, 7))
            pts = np.array(c) + rng.normal(0, w / 10, (n, 2))
            cv2.fillPoly(img, [pts.astype(np.int32)], col, cv2.LINE_AA)
            cv2.fillPoly(layer, [pts.astype(np.int32)], 1)
        else:  # short, thick, straight, square-ended: a screw, a label, a tool — at most 3× as long as wide
            width = float(rng.integers(6, 16))
            rect = (c, (width * rng.uniform(1.2, 3.0), width), float(rng.uniform(0, 180)))
            box = cv2.boxPoints(rect).astype(np.int32)
            cv2.fillPoly(img, [box], col, cv2.LINE_AA)
            cv2.fillPoly(layer, [box], 1)
    if cover is not None:
        cover[layer > 0] = 0


def _cable_path(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A smooth random curve (N×2 float px): a walk whose curvature is itself a smoothed random signal."""
    length = rng.uniform(0.3, 1.6) * max(h, w)
    step = 2.0
    n = max(8, int(length / step))
    # Curvature (rad/px) as smoothed noise; occasional near-straight cables, occasional tight loops.
    scale = rng.choice([0.002, 0.01, 0.025, 0.05])
    k = rng.normal(0, scale, n)
    k = np.convolve(k, np.ones(15) / 15, mode="same") * 3
    k += rng.normal(0, scale / 2)
    heading = rng.uniform(0, 2 * np.pi) + np.cumsum(k * step)
    start = np.array([rng.uniform(-0.1, 1.1) * w, rng.uniform(-0.1, 1.1) * h])
    pts = start + np.cumsum(np.stack([np.cos(heading), np.sin(heading)], 1) * step, axis=0)
    return pts


def _draw_cable(rng: np.random.Generator, img: np.ndarray, mask: np.ndarray, pts: np.ndarray, width: float) -> None:
    """Draw one cable (shaded tube, rimmed or flat; optional stripe, specular highlight, shadow, ferrule).

    The cable's pixels are set in `mask` (ferrules excluded).
    """
    h, w = mask.shape
    shift = 4  # cv2 sub-pixel drawing: coordinates ×16
    ipts = np.round(pts * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
    wi = max(1, int(round(width)))
    colour = _random_colour(rng)
    if rng.random() < 0.5:  # drop shadow under directional light
        off = rng.normal(0, width * 0.6, 2)
        shadow = np.zeros((h, w), np.float32)
        cv2.polylines(shadow, [np.round((pts + off) * 16).astype(np.int32).reshape(-1, 1, 2)], False, 1.0,
                      wi + 2, cv2.LINE_AA, shift)
        shadow = cv2.GaussianBlur(shadow, (0, 0), max(0.5, width * 0.5)) * rng.uniform(0.2, 0.6)
        img *= (1 - shadow)[..., None]
    body = np.zeros((h, w), np.uint8)
    cv2.polylines(body, [ipts], False, 1, wi, cv2.LINE_8, shift)
    colour = np.asarray(colour, np.float32)
    style = rng.random()
    if style < 0.5:  # a shaded tube: Lambert-like profile across the width, from the body's distance transform
        alpha = np.zeros((h, w), np.float32)
        cv2.polylines(alpha, [ipts], False, 1.0, wi, cv2.LINE_AA, shift)
        dt = cv2.distanceTransform(body, cv2.DIST_L2, 3)
        rho = np.clip(1.0 - dt / max(width / 2.0, 0.5), 0.0, 1.0)
        ambient = rng.uniform(0.3, 0.8)
        shade = ambient + (1 - ambient) * np.sqrt(1.0 - rho**2)
        tube = colour[None, None, :] * shade[..., None]
        a = alpha[..., None]
        img[:] = img * (1 - a) + tube * a
    elif style < 0.75:  # dark rim + flat body
        rim = tuple(float(c) * rng.uniform(0.3, 0.8) for c in colour)
        cv2.polylines(img, [ipts], False, rim, wi, cv2.LINE_AA, shift)
        if wi >= 3:
            cv2.polylines(img, [ipts], False, tuple(float(c) for c in colour), max(1, wi - 2), cv2.LINE_AA, shift)
    else:  # flat colour
        cv2.polylines(img, [ipts], False, tuple(float(c) for c in colour), wi, cv2.LINE_AA, shift)
    if rng.random() < 0.2 and wi >= 3:  # two-tone (earth wire): a second colour along half the width
        c2 = tuple(float(c) for c in _random_colour(rng))
        normal_off = rng.uniform(-0.25, 0.25) * width
        d = np.gradient(pts, axis=0)
        nrm = np.stack([-d[:, 1], d[:, 0]], 1) / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-9)
        p2 = np.round((pts + nrm * normal_off) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [p2], False, c2, max(1, wi // 2), cv2.LINE_AA, shift)
    if rng.random() < 0.7 and wi >= 3:  # specular highlight, offset toward the light
        hl = np.minimum(np.array(colour) * 0.5 + 140, 255)
        d = np.gradient(pts, axis=0)
        nrm = np.stack([-d[:, 1], d[:, 0]], 1) / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-9)
        p3 = np.round((pts + nrm * width * 0.2) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [p3], False, tuple(float(c) for c in hl), max(1, wi // 4), cv2.LINE_AA, shift)
    mask |= body
    if rng.random() < 0.3:  # a metal ferrule / terminal at one end: part of the wire, not of the cable mask
        end = pts[-1]
        d = pts[-1] - pts[-min(4, len(pts))]
        d = d / (np.linalg.norm(d) + 1e-9)
        tip = end + d * width * rng.uniform(1.5, 4)
        grey = float(rng.uniform(120, 230))
        e0 = (int(end[0] * 16), int(end[1] * 16))
        e1 = (int(tip[0] * 16), int(tip[1] * 16))
        cv2.line(img, e0, e1, (grey, grey, grey * rng.uniform(0.8, 1.0)), max(1, int(wi * 0.8)), cv2.LINE_AA, shift)
        cv2.line(mask, e0, e1, 0, max(1, int(wi * 0.8)), cv2.LINE_8, shift)


def motion_blur_kernel(length: int, angle_deg: float) -> np.ndarray:
    """A motion blur of `length` px at `angle_deg` for cv2.filter2D: a line through the middle of an odd kernel
    (filter2D's anchor), so that the blur smears the photo without moving it. A line of even length ends in
    half pixels there. (The k×k kernel this replaces, of even k, shifted its photos by up to 0.5 px against
    their ground truth.)"""
    size = length | 1
    c = size // 2
    ker = np.zeros((size, size), np.float32)
    ker[c, c - length // 2:c + length // 2 + 1] = 1.0
    if length % 2 == 0:
        ker[c, [c - length // 2, c + length // 2]] = 0.5
    ker = cv2.warpAffine(ker, cv2.getRotationMatrix2D((float(c), float(c)), angle_deg, 1.0), (size, size))
    return ker / max(float(ker.sum()), 1e-6)


def _degrade(rng: np.random.Generator, img: np.ndarray) -> np.ndarray:
    """Lighting gradient, colour cast, blur, sensor noise and JPEG; returns uint8 RGB."""
    h, w = img.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = rng.uniform(0, 2 * np.pi)
    grad = (xx * np.cos(a) + yy * np.sin(a)) / max(h, w)
    light = 1 + rng.uniform(-0.5, 0.5) * (grad - grad.mean())
    if rng.random() < 0.3:  # vignetting / spot light
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (max(h, w) ** 2)
        light *= 1 + rng.uniform(-0.5, 0.3) * np.exp(-r2 * rng.uniform(1, 6))
    img = img * light[..., None] * rng.uniform(0.6, 1.3) * rng.uniform(0.85, 1.15, 3)
    img = img + rng.uniform(-30, 30)
    if rng.random() < 0.5:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.3))
    if rng.random() < 0.15:  # motion blur
        img = cv2.filter2D(img, -1, motion_blur_kernel(int(rng.integers(3, 7)), float(rng.uniform(0, 180))))
    img = img + rng.normal(0, rng.uniform(0, 10), img.shape)
    out = np.clip(img, 0, 255).astype(np.uint8)
    if rng.random() < 0.6:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 95))])
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return out


def make_sample(rng: np.random.Generator, height: int = 192, width: int = 192,
                widths: tuple[float, float] = (1.5, 10.0)) -> SynthSample:
    """Draw one randomised cable scene of height×width px (RGB uint8, mask {0,1}, centrelines in px); cable
    widths are log-uniform in `widths` px."""
    img = _background(rng, height, width)
    _clutter(rng, img)
    mask = np.zeros((height, width), np.uint8)
    lines = []
    n_cables = int(rng.choice([0, 1, 2, 3, 4, 5, 6, 8], p=[0.04, 0.16, 0.2, 0.18, 0.14, 0.12, 0.1, 0.06]))
    for _ in range(n_cables):
        pts = _cable_path(rng, height, width)
        cw = float(np.exp(rng.uniform(np.log(widths[0]), np.log(widths[1]))))
        _draw_cable(rng, img, mask, pts, cw)
        lines.append(pts)
    if rng.random() < 0.3:  # clutter on top of cables (occluders)
        _clutter(rng, img, cover=mask)
    rgb = _degrade(rng, img)
    return SynthSample(rgb=rgb, mask=mask, centrelines=lines)


def sample_for_index(seed: int, index: int, height: int = 192, width: int = 192,
                     widths: tuple[float, float] = (1.5, 10.0)) -> SynthSample:
    """The sample with this index in the dataset of this seed (independent of order and worker)."""
    return make_sample(np.random.default_rng([int(seed), int(index)]), height, width, widths)
