"""Overlays for people: cable instances drawn on the image (one colour per cable, endpoints marked)."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from perception.types import REFERENCE_SIDE_PX, CableInstance


def instance_colours(n: int) -> list[tuple[int, int, int]]:
    """n well-separated RGB colours (golden-ratio hues)."""
    out = []
    for i in range(n):
        r, g, b = colorsys.hsv_to_rgb((i * 0.618034) % 1.0, 0.9, 1.0)
        out.append((int(r * 255), int(g * 255), int(b * 255)))
    return out


def draw_instances(rgb: np.ndarray, instances: list[CableInstance], mask: np.ndarray | None = None,
                   thickness: int | None = None) -> np.ndarray:
    """RGB copy of `rgb` with the mask tinted (if given), each spline as a coloured line, endpoints as dots and
    each cable's index beside its middle. The lines, dots and labels are sized for the image as a 640×480 view
    shows them (`thickness` 2 px there, proportionally more in a bigger image), so that a 12-Mpx photo's
    overlay reads like a VGA one's when it is viewed whole."""
    out = rgb.copy()
    scale = max(1.0, max(out.shape[:2]) / REFERENCE_SIDE_PX)
    th = int(thickness) if thickness is not None else max(2, int(round(2 * scale)))
    halo, dot = th + max(2, int(round(2 * scale))), th + max(3, int(round(3 * scale)))
    font, off = 0.5 * scale, int(round(4 * scale))
    if mask is not None and mask.shape[:2] == out.shape[:2]:
        fg = mask > 0
        out[fg] = (0.6 * out[fg] + 0.4 * np.array([255, 255, 255])).astype(np.uint8)
    for i, (inst, col) in enumerate(zip(instances, instance_colours(len(instances)))):
        pts = np.round(inst.sample(max(2, int(inst.length_px / 2))) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, (0, 0, 0), halo, cv2.LINE_AA, 4)
        cv2.polylines(out, [pts], False, col, th, cv2.LINE_AA, 4)
        for e in inst.endpoints:
            cv2.circle(out, (int(round(e[0])), int(round(e[1]))), dot, col, -1, cv2.LINE_AA)
        x, y = inst.points[len(inst.points) // 2]
        at = (int(x) + off, int(y) - off)
        cv2.putText(out, str(i), at, cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), max(3, int(round(3 * scale))),
                    cv2.LINE_AA)
        cv2.putText(out, str(i), at, cv2.FONT_HERSHEY_SIMPLEX, font, col, max(1, int(round(scale))), cv2.LINE_AA)
    return out


def draw_tip(rgb: np.ndarray, wire: CableInstance | None, tip_px: np.ndarray | None,
             direction_px: np.ndarray | None, grasp_px: np.ndarray | None = None) -> np.ndarray:
    """RGB copy of `rgb` with a grasped wire (`draw_instances`' style), its tip as a ring and its outward
    direction as an arrow, and the grasp pixel as a cross; what is None is left out (no wire: the cross alone)."""
    out = draw_instances(rgb, [wire]) if wire is not None else rgb.copy()
    scale = max(1.0, max(out.shape[:2]) / REFERENCE_SIDE_PX)
    th = max(2, int(round(2 * scale)))
    if grasp_px is not None:
        g = (int(round(grasp_px[0])), int(round(grasp_px[1])))
        cv2.drawMarker(out, g, (0, 0, 0), cv2.MARKER_CROSS, int(18 * scale), th + 2)
        cv2.drawMarker(out, g, (255, 255, 255), cv2.MARKER_CROSS, int(18 * scale), th)
    if tip_px is not None and direction_px is not None:
        p = np.asarray(tip_px, float)
        q = p + 30.0 * scale * np.asarray(direction_px, float)
        a, b = (int(round(p[0])), int(round(p[1]))), (int(round(q[0])), int(round(q[1])))
        cv2.arrowedLine(out, a, b, (0, 0, 0), th + 2, cv2.LINE_AA, tipLength=0.3)
        cv2.arrowedLine(out, a, b, (255, 255, 0), th, cv2.LINE_AA, tipLength=0.3)
        cv2.circle(out, a, int(round(6 * scale)), (255, 255, 0), th, cv2.LINE_AA)
    return out
