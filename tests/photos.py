"""Synthetic photos shared by the perception tests (drawn with OpenCV, known content)."""

from __future__ import annotations

import cv2
import numpy as np


def table_curves(t_end: float = 1.0) -> list[np.ndarray]:
    """The centrelines (N×2 px) of `table_scene`'s two cables, 9 px wide; `t_end` > 1: the same curves run on
    past the cables' ends (a segmenter that sees them longer)."""
    t = np.linspace(0, t_end, int(round(300 * t_end)))
    return [np.stack([60 + 520 * t, 150 + 180 * k + 60 * np.sin(2 * np.pi * t + k)], axis=1) for k in range(2)]


def table_scene(n_strokes: int, seed: int = 0) -> np.ndarray:
    """Two cables on a wooden table whose grain is `n_strokes` short dark strokes (640×480 RGB)."""
    rng = np.random.default_rng(seed)
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[:] = (200, 170, 120)
    for _ in range(n_strokes):
        x, y, length = int(rng.integers(0, 640)), int(rng.integers(0, 480)), int(rng.integers(15, 45))
        cv2.line(rgb, (x, y), (x + length, y + int(rng.integers(-3, 4))), (150, 115, 70), int(rng.integers(2, 4)),
                 cv2.LINE_AA)
    for pts, colour in zip(table_curves(), ((30, 40, 200), (20, 20, 20))):
        cv2.polylines(rgb, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], False, colour, 9, cv2.LINE_AA)
    return rgb


def thick_scene(width: int = 36) -> tuple[np.ndarray, list[np.ndarray]]:
    """Two flat cables `width` px wide on a plain table, 640×480 RGB, and their centrelines (N×2 px)."""
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[:] = (200, 170, 120)
    t = np.linspace(0, 1, 300)
    curves = []
    for k, colour in enumerate(((30, 40, 200), (20, 20, 20))):
        pts = np.stack([40 + 560 * t, 120 + 240 * k + 50 * np.sin(2 * np.pi * t + k)], axis=1)
        cv2.polylines(rgb, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], False, colour, width, cv2.LINE_AA)
        curves.append(pts)
    return rgb, curves


def thin_wire_scene(width_px: float = 3.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A blue wire `width_px` wide across a pale 640×480 board (an S, its centre between pixel rows), drawn 4×
    finer and area-averaged so that each px holds the wire's exact share: (rgb, truth mask — the px more than
    half covered —, the centreline N×2 in px)."""
    rng = np.random.default_rng(seed)
    board = np.full((480, 640, 3), (225, 225, 218), np.float32) + rng.normal(0, 2, (480, 640, 3))
    t = np.linspace(0, 1, 400)
    line = np.stack([60 + 520 * t, 240.3 + 120 * np.sin(2 * np.pi * t)], axis=1)
    fine = np.zeros((480 * 4, 640 * 4), np.uint8)
    # px centre x in the 640-px image sits at 4x + 1.5 in the 4× one; 4 bits of sub-pixel position
    cv2.polylines(fine, [np.round((line * 4 + 1.5) * 16).astype(np.int32).reshape(-1, 1, 2)], False, 255,
                  int(round(width_px * 4)), cv2.LINE_8, 4)
    share = cv2.resize(fine, (640, 480), interpolation=cv2.INTER_AREA).astype(np.float32)[..., None] / 255
    rgb = np.clip(board * (1 - share) + np.float32([40, 60, 200]) * share, 0, 255).astype(np.uint8)
    return rgb, share[..., 0] > 0.5, line
