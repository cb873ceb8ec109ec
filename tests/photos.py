"""Synthetic photos shared by the perception tests (drawn with OpenCV, known content)."""

from __future__ import annotations

import cv2
import numpy as np


def table_curves() -> list[np.ndarray]:
    """The centrelines (N×2 px) of `table_scene`'s two cables, 9 px wide."""
    t = np.linspace(0, 1, 300)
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
