"""Overlays for people: cable instances drawn on the image (one colour per cable, endpoints marked)."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from perception.types import CableInstance


def instance_colours(n: int) -> list[tuple[int, int, int]]:
    """n well-separated RGB colours (golden-ratio hues)."""
    out = []
    for i in range(n):
        r, g, b = colorsys.hsv_to_rgb((i * 0.618034) % 1.0, 0.9, 1.0)
        out.append((int(r * 255), int(g * 255), int(b * 255)))
    return out


def draw_instances(rgb: np.ndarray, instances: list[CableInstance], mask: np.ndarray | None = None,
                   thickness: int = 2) -> np.ndarray:
    """RGB copy of `rgb` with the mask tinted (if given), each spline as a coloured line, endpoints as dots."""
    out = rgb.copy()
    if mask is not None and mask.shape[:2] == out.shape[:2]:
        fg = mask > 0
        out[fg] = (0.6 * out[fg] + 0.4 * np.array([255, 255, 255])).astype(np.uint8)
    for i, (inst, col) in enumerate(zip(instances, instance_colours(len(instances)))):
        pts = np.round(inst.sample(max(2, int(inst.length_px / 2))) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, (0, 0, 0), thickness + 2, cv2.LINE_AA, 4)
        cv2.polylines(out, [pts], False, col, thickness, cv2.LINE_AA, 4)
        for e in inst.endpoints:
            cv2.circle(out, (int(round(e[0])), int(round(e[1]))), thickness + 3, col, -1, cv2.LINE_AA)
        x, y = inst.points[len(inst.points) // 2]
        cv2.putText(out, str(i), (int(x) + 4, int(y) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, str(i), (int(x) + 4, int(y) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.5, col, 1, cv2.LINE_AA)
    return out
