"""Result dataclasses of the perception functions.

Every result carries ``ok`` and, when not ok, a one-line ``reason`` — perception never raises on a bad image;
the skill turns ``reason`` into a FAILURE cause. Pixel coordinates are (x column, y row), origin at the top-left
pixel's centre. Metric quantities are metres and radians unless a name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The longer side, in px, of the view that perception's px figures (cable widths, lengths, speck areas) are
#: written for: a 640×480 camera. Bigger images are read at that size or have the figures scaled up.
REFERENCE_SIDE_PX = 640.0
#: A cable's width, in px of that view, for which perception's figures are written: wires of 1–2 mm seen from
#: a few decimetres are 8–10 px wide there. Both segmenters handle cables up to about twice as wide; an image of
#: wider ones is perceived at the size where they are this wide (`perceive_dlo(…, cable_width_px=…)`).
REFERENCE_CABLE_WIDTH_PX = 10.0


class TimeBudgetExceeded(Exception):
    """Raised inside the instance stage once its time budget (`DloParams.time_budget_ms`) is spent;
    `extract_instances` turns it into a result with ok=False and a reason, so no caller ever sees it."""


@dataclass
class SegmentationResult:
    """Binary cable mask. mask: H×W uint8 in {0, 255} at the input image's size (None when not ok).

    fine_mask: the same foreground with its borders traced at the image's own resolution, where the segmenter
    found it on a smaller copy (classical; None otherwise). `perceive_dlo` reports it; the instance stage reads
    `mask`, whose smoother band keeps a thin or faint cable in one piece.
    """

    ok: bool
    mask: np.ndarray | None = None
    reason: str | None = None
    method: str = ""
    elapsed_ms: float = 0.0
    probability: np.ndarray | None = None  # H×W float32 in [0, 1], learned segmenter only
    fine_mask: np.ndarray | None = None

    @classmethod
    def failure(cls, reason: str, method: str = "", elapsed_ms: float = 0.0) -> "SegmentationResult":
        return cls(ok=False, reason=reason, method=method, elapsed_ms=elapsed_ms)


@dataclass
class CableInstance:
    """One cable seen in one image.

    points: N×2 float px, ordered from endpoints[0] to endpoints[1] along the cable, sampled from the B-spline
    about every `spacing_px`. radius_px: half the median width between the mask's two edges across the
    centreline (`perception.dlo.centre_on_mask`; the distance transform's median where too little of it was
    measured).
    tck / u: the scipy `splprep` B-spline (x(u), y(u)), u ∈ [0, 1] proportional to arc length.
    """

    points: np.ndarray
    radius_px: float
    tck: tuple | None = None
    length_px: float = 0.0

    @property
    def endpoints(self) -> np.ndarray:
        """2×2 px: the first and last centreline point."""
        return np.stack([self.points[0], self.points[-1]])

    def sample(self, u: np.ndarray | int) -> np.ndarray:
        """Points (M×2 px) of the spline at arc-length fractions `u` ∈ [0, 1] (or at `u` evenly spaced ones)."""
        if isinstance(u, (int, np.integer)):
            u = np.linspace(0.0, 1.0, int(u))
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        if self.tck is None:
            return _polyline_at(self.points, u)
        from scipy.interpolate import splev

        x, y = splev(u, self.tck)
        return np.stack([np.asarray(x), np.asarray(y)], axis=1)

    def tangent(self, u: np.ndarray | float) -> np.ndarray:
        """Unit tangent(s) (px direction of increasing u) at arc-length fraction(s) `u`."""
        uu = np.atleast_1d(np.clip(np.asarray(u, float), 0.0, 1.0))
        if self.tck is None:
            eps = 1e-3
            d = _polyline_at(self.points, np.clip(uu + eps, 0, 1)) - _polyline_at(self.points, np.clip(uu - eps, 0, 1))
        else:
            from scipy.interpolate import splev

            dx, dy = splev(uu, self.tck, der=1)
            d = np.stack([np.asarray(dx), np.asarray(dy)], axis=1)
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return d[0] if np.ndim(u) == 0 else d

    def to_json(self, ndigits: int = 2) -> dict:
        """The `cell perceive dlo` JSON form: points [[x, y], …], radius_px, endpoints [[x, y], [x, y]]."""
        return {
            "points": [[round(float(x), ndigits), round(float(y), ndigits)] for x, y in self.points],
            "radius_px": round(float(self.radius_px), ndigits),
            "endpoints": [[round(float(x), ndigits), round(float(y), ndigits)] for x, y in self.endpoints],
            "length_px": round(float(self.length_px), ndigits),
        }


def _polyline_at(points: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points at arc-length fractions u of a polyline."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(points[:1], len(u), axis=0)
    t = u * s[-1]
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


@dataclass
class DloResult:
    """Cable instances of one image. elapsed_ms: {"segment", "instances", "total"} (segment 0 if a mask was given)."""

    ok: bool
    instances: list[CableInstance] = field(default_factory=list)
    reason: str | None = None
    mask: np.ndarray | None = None
    elapsed_ms: dict = field(default_factory=dict)
    crossings: int = 0
    segmenter: str | None = None  # which segmenter made the mask (perceive_dlo), None when a mask was given

    @classmethod
    def failure(cls, reason: str, mask: np.ndarray | None = None, elapsed_ms: dict | None = None) -> "DloResult":
        return cls(ok=False, reason=reason, mask=mask, elapsed_ms=dict(elapsed_ms or {}))


@dataclass
class Triangulation:
    """Least-squares 3D points from rays (seed 001 eq. 3).

    points: M×3 (world frame, metres). residual_m: M RMS distances of each point to its rays.
    """

    ok: bool
    points: np.ndarray | None = None
    residual_m: np.ndarray | None = None
    reason: str | None = None


@dataclass
class Shape3D:
    """A cable's 3D B-spline from several views (seed 001 eqs. 2–4), world frame, metres.

    control_points: n_u×3 (q_v of eq. 4); samples: n_s×3 triangulated points x̃_j; u: their arc fractions;
    degree/knots: the clamped B-spline basis; residual_m: per-sample RMS ray distance.
    """

    ok: bool
    control_points: np.ndarray | None = None
    knots: np.ndarray | None = None
    degree: int = 3
    samples: np.ndarray | None = None
    u: np.ndarray | None = None
    residual_m: np.ndarray | None = None
    reason: str | None = None

    def evaluate(self, u: np.ndarray | int) -> np.ndarray:
        """Points (M×3 m) of the fitted 3D spline at parameters u ∈ [0, 1] (or at u evenly spaced ones)."""
        from scipy.interpolate import BSpline

        if isinstance(u, (int, np.integer)):
            u = np.linspace(0.0, 1.0, int(u))
        return BSpline(self.knots, self.control_points, self.degree)(np.clip(np.asarray(u, float), 0, 1))

    def length_m(self, n: int = 400) -> float:
        p = self.evaluate(n)
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


@dataclass
class TipEstimate:
    """A cable tip in an image: point (x, y) px; direction: unit px vector pointing out of the cable at the tip."""

    ok: bool
    point_px: np.ndarray | None = None
    direction_px: np.ndarray | None = None
    instance_index: int = -1
    reason: str | None = None


@dataclass
class GripperCorrection:
    """Seed 001 §V, gripper camera: the tip's offset in the gripper frame's x/y (metres) and the z-rotation α (rad).

    dx, dy: tip position minus gripper origin along x_g, y_g at the fixed depth; alpha: rotation about z_g that
    turns the observed tip direction onto the wanted one. tip_g: the tip point in the gripper frame (m).
    """

    ok: bool
    dx: float = 0.0
    dy: float = 0.0
    alpha: float = 0.0
    tip_g: np.ndarray | None = None
    reason: str | None = None


@dataclass
class SideCorrection:
    """Seed 001 §V, side camera: the tip's offset dz along z_g (metres) and the rotation β about y_g (rad)."""

    ok: bool
    dz: float = 0.0
    beta: float = 0.0
    metres_per_px: float = 0.0
    reason: str | None = None
