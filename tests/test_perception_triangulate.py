"""perception.triangulate: eq. (3) on exact and noisy rays, eq. (4) fits, and the multi-view cable shape."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from perception.triangulate import (
    reprojection_check,
    View,
    cable_diameter_m,
    clamped_knots,
    fit_bspline_3d,
    intersect_ray_bundles,
    intersect_rays,
    length_ratio,
    match_views,
    pixel_rays,
    project_points,
    sightline_share,
    triangulate_cable,
)
from perception.curves import point_to_polyline
from perception.types import CableInstance

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _look_down(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """T_base_cam of a camera at (x, y, z) looking straight down (−z_base), rotated by yaw about its axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [x, y, z]
    return T


def test_exact_rays_meet_exactly():
    rng = np.random.default_rng(0)
    x = np.array([0.1, -0.2, 0.05])
    origins = rng.normal(0, 0.3, (4, 3))
    dirs = x - origins
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tri = intersect_rays(origins, dirs)
    assert tri.ok
    np.testing.assert_allclose(tri.points[0], x, atol=1e-12)
    assert tri.residual_m[0] < 1e-12


def test_noisy_rays_within_tolerance():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.05, (50, 3))
    origins = np.array([[0.0, 0, 0.3], [0.04, 0, 0.3], [0.0, 0.04, 0.3], [0.04, 0.04, 0.3]])
    d = x[None] - origins[:, None]
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    d += rng.normal(0, 1e-4, d.shape)  # 0.1 mrad ray noise ≈ 0.03 mm lateral at 0.3 m
    tri = intersect_ray_bundles(origins, d)
    assert tri.ok
    err = np.linalg.norm(tri.points - x, axis=1)
    assert err.max() < 2e-3 and np.sqrt((err**2).mean()) < 5e-4


def test_parallel_rays_fail_with_a_reason():
    tri = intersect_rays(np.array([[0, 0, 0], [0.1, 0, 0]]), np.array([[0, 0, 1.0], [0, 0, 1.0]]))
    assert not tri.ok and "parallel" in tri.reason
    tri = intersect_rays(np.zeros((2, 3)), np.array([[np.nan, 0, 1.0], [0, 0, 1.0]]))
    assert not tri.ok and "NaN" in tri.reason
    assert not intersect_rays(np.zeros((1, 3)), np.array([[0, 0, 1.0]])).ok


def test_pixel_rays_project_back():
    T = _look_down(0.1, 0.2, 0.3, yaw=0.4)
    pts = np.array([[0.12, 0.18, 0.0], [0.05, 0.25, 0.02]])
    px = project_points(pts, K, T)
    o, d = pixel_rays(px, K, T)
    # The ray from the camera centre along d passes through each point.
    for p, di in zip(pts, d):
        v = p - o
        assert np.linalg.norm(v - (v @ di) * di) < 1e-12


def test_bspline_pseudoinverse_reproduces_a_spline_exactly():
    rng = np.random.default_rng(2)
    knots = clamped_knots(8)
    q = rng.normal(0, 0.1, (8, 3))
    u = np.linspace(0, 1, 60)
    x = BSpline(knots, q, 3)(u)
    k2, q2 = fit_bspline_3d(x, u, n_ctrl=8)
    np.testing.assert_allclose(k2, knots)
    np.testing.assert_allclose(q2, q, atol=1e-10)


def _three_cameras() -> list[np.ndarray]:
    """Three gripper-camera poses a few cm apart at 0.28–0.30 m, yawed differently, looking down on `_cable_3d`."""
    return [_look_down(0.36, 0.0, 0.30), _look_down(0.40, 0.0, 0.30, yaw=0.3), _look_down(0.36, 0.04, 0.28, yaw=-0.2)]


def _cable_3d(n: int = 300) -> np.ndarray:
    t = np.linspace(0, 1, n)
    return np.stack([0.30 + 0.12 * t, 0.05 * np.sin(2.5 * t) - 0.02, 0.01 + 0.015 * np.sin(np.pi * t)], axis=1)


def _view(curve: np.ndarray, T: np.ndarray, reverse: bool = False, noise_px: float = 0.0, rng=None) -> View:
    px = project_points(curve, K, T)
    if noise_px:
        px = px + rng.normal(0, noise_px, px.shape)
    if reverse:
        px = px[::-1]
    seg = np.linalg.norm(np.diff(px, axis=0), axis=1)
    inst = CableInstance(points=px, radius_px=3.0, tck=None, length_px=float(seg.sum()))
    return View(inst, K, T)


def test_cable_shape_from_three_views_with_foreshortening_and_reversed_views():
    curve = _cable_3d()
    Ts = _three_cameras()
    views = [_view(curve, Ts[0]), _view(curve, Ts[1], reverse=True), _view(curve, Ts[2])]
    shape = triangulate_cable(views)
    assert shape.ok, shape.reason
    est = shape.evaluate(400)
    d = np.linalg.norm(est[:, None] - curve[None], axis=2).min(axis=1)
    assert np.sqrt((d**2).mean()) < 4e-4  # < 0.4 mm RMS from exact projections
    true_len = np.linalg.norm(np.diff(curve, axis=0), axis=1).sum()
    assert shape.length_m() == pytest.approx(true_len, rel=0.01)


def test_the_diameter_is_read_from_each_views_radius_at_its_depth():
    # A 2 mm cable seen from 0.25–0.30 m: each view's radius is what a 2 mm tube measures at the cable's depth
    # there (0.6 mm off in one view: a mask one px too wide); the median over the views is the diameter.
    curve = _cable_3d()
    Ts = [_look_down(0.36, 0.0, 0.30), _look_down(0.40, 0.0, 0.27, yaw=0.3), _look_down(0.36, 0.04, 0.25)]
    views = []
    for k, T in enumerate(Ts):
        v = _view(curve, T)
        depth = float(np.median((curve - T[:3, 3]) @ T[:3, 2]))
        v.instance.radius_px = 600.0 * 0.001 / depth + (1.0 if k == 2 else 0.0)
        views.append(v)
    assert cable_diameter_m(views, curve) == pytest.approx(0.002, rel=0.02)
    # Points that no view saw (behind the cameras, or off every curve) give no diameter; nor do views without a
    # radius.
    assert cable_diameter_m(views, curve + [0.0, 0.0, 1.0]) is None
    assert cable_diameter_m(views, curve + [0.5, 0.0, 0.0]) is None
    for v in views:
        v.instance.radius_px = float("nan")
    assert cable_diameter_m(views, curve) is None


def test_cable_shape_with_pixel_noise():
    rng = np.random.default_rng(4)
    curve = _cable_3d()
    Ts = [_look_down(0.36, -0.02 + 0.02 * i, 0.30, yaw=0.1 * i) for i in range(4)]
    views = [_view(curve, T, noise_px=0.3, rng=rng) for T in Ts]
    shape = triangulate_cable(views)
    assert shape.ok
    est = shape.evaluate(400)
    d = np.linalg.norm(est[:, None] - curve[None], axis=2).min(axis=1)
    assert np.sqrt((d**2).mean()) < 1e-3


def test_views_of_different_cables_are_refused():
    curve = _cable_3d()
    other = curve + np.array([0.0, 0.08, 0.0])
    Ts = [_look_down(0.36, 0.0, 0.30), _look_down(0.40, 0.0, 0.30)]
    shape = triangulate_cable([_view(curve, Ts[0]), _view(other, Ts[1])], max_residual_m=0.002)
    assert not shape.ok and ("disagree" in shape.reason or "consistently" in shape.reason)
    assert not triangulate_cable([_view(curve, Ts[0])]).ok


def test_the_cable_is_the_instance_every_view_agrees_on_not_each_views_longest():
    # Three views of one cable; in each, longer pieces of clutter that lie elsewhere in that view only (a
    # painted line, a board's edge: nothing a second view sees in the same place). Each view's longest
    # instance is clutter in two of the three views; the cable is the one the views agree on.
    rng = np.random.default_rng(7)
    curve = _cable_3d()
    Ts = [_look_down(0.36, 0.0, 0.30), _look_down(0.38, 0.02, 0.30, yaw=0.15), _look_down(0.35, -0.02, 0.29)]

    def clutter(T, length_px):
        start = rng.uniform([40, 40], [200, 440])
        a = rng.uniform(0, 2 * np.pi)
        px = start + np.linspace(0, length_px, 200)[:, None] * np.array([np.cos(a), np.sin(a)])
        px = px + 15 * np.sin(np.linspace(0, 3, 200))[:, None] * np.array([-np.sin(a), np.cos(a)])
        return View(CableInstance(points=px, radius_px=3.0, length_px=float(length_px)), K, T)

    cable = [_view(curve, T, reverse=(k == 1)) for k, T in enumerate(Ts)]
    options = [[cable[0], clutter(Ts[0], 150)], [clutter(Ts[1], 400), cable[1]],
               [clutter(Ts[2], 420), clutter(Ts[2], 90), cable[2]]]
    longest = [max(o, key=lambda v: v.instance.length_px) for o in options]
    assert not triangulate_cable(longest).ok
    chosen = match_views(options)
    assert [id(v) for v in chosen] == [id(v) for v in cable]
    shape = triangulate_cable(chosen)
    assert shape.ok and _rms_to(shape, curve) < 4e-4
    # Where the cable is in no candidate of the third view, two views agreeing is no evidence (two views fit
    # some curve whatever they show): each view's longest is returned, for triangulate_cable to judge.
    blind = [options[0], options[1], [clutter(Ts[2], 300)]]
    assert [id(v) for v in match_views(blind)] == [id(max(o, key=lambda v: v.instance.length_px)) for o in blind]
    # A view that saw nothing is left out (two views left: one instance each, which no third view can check);
    # one view alone is returned as it is; none, nothing.
    assert len(match_views([options[0], [], options[2]])) == 2
    assert match_views([[], [cable[1]]]) == [cable[1]]
    assert match_views([[], []]) == []



def _photo_of(curves_px: list[np.ndarray], surface=(200, 200, 190), wire=(150, 40, 40), radius: int = 3):
    """A 640×480 photo of wires (px polylines) on a plain surface, lightly blurred."""
    import cv2

    img = np.full((480, 640, 3), surface, np.uint8)
    for px in curves_px:
        cv2.polylines(img, [np.round(px * 4).astype(np.int32)], False, wire, 2 * radius, cv2.LINE_AA, shift=2)
    return cv2.GaussianBlur(img, (3, 3), 0.8)


def test_a_view_whose_segmentation_missed_the_cable_confirms_it_on_its_photo():
    # Views 1 and 2 hold the cable; view 0's segmenter found only a piece of clutter, though its photo shows the
    # wire. Without the photos that pair is no evidence (each view's longest, refused); with them, view 0's
    # photo confirms the pair's curve and gives the view its cable, re-centred on the photo.
    curve = _cable_3d()
    Ts = [_look_down(0.36, 0.0, 0.30), _look_down(0.38, 0.02, 0.30, yaw=0.15), _look_down(0.35, -0.02, 0.29)]
    cable = [_view(curve, T) for T in Ts]
    line = np.stack([np.linspace(60, 200, 100), np.linspace(400, 430, 100)], axis=1)
    junk = View(CableInstance(points=line, radius_px=3.0, length_px=143.0), K, Ts[0])
    options = [[junk], [cable[1]], [cable[2]]]
    photos = [_photo_of([cable[0].instance.points, line]), None, None]
    cameras = [(K, T) for T in Ts]
    assert [id(v) for v in match_views(options)] == [id(junk), id(cable[1]), id(cable[2])]
    chosen = match_views(options, photos=photos, cameras=cameras)
    assert len(chosen) == 3 and chosen[1] is cable[1] and chosen[2] is cable[2]
    assert np.median(point_to_polyline(chosen[0].instance.points, cable[0].instance.points)[0]) < 0.5
    shape = triangulate_cable(chosen)
    assert shape.ok and _rms_to(shape, curve) < 1e-3
    # A view with no candidate at all is checked the same way, given its camera; without one it is left out.
    assert len(match_views([[], options[1], options[2]], photos=photos, cameras=cameras)) == 3
    assert len(match_views([[], options[1], options[2]], photos=photos)) == 2
    assert len(match_views([[], options[1], options[2]], photos=photos, cameras=[None] + cameras[1:])) == 2
    # A photo that shows no wire there confirms nothing: the pair stays unconfirmed, as without photos.
    with pytest.raises(ValueError, match="2 photos for 3 views"):
        match_views(options, photos=photos[:2], cameras=cameras)
    blank = [_photo_of([line]), None, None]
    assert [id(v) for v in match_views(options, photos=blank, cameras=cameras)] == [id(junk), id(cable[1]),
                                                                                   id(cable[2])]

def _rms_to(shape, curve: np.ndarray) -> float:
    est = shape.evaluate(400)
    d = np.linalg.norm(est[:, None] - curve[None], axis=2).min(axis=1)
    return float(np.sqrt((d**2).mean()))


def test_refinement_beats_arc_length_matching_along_the_baseline_with_an_outlier_end():
    # The cable runs along x and so do the baselines (epipolar lines along the cable: matching is ambiguous), and
    # view 2's curve runs on 12 px past the cable's end (a ferrule taken for wire). The n-view reprojection
    # refinement must do clearly better than eqs. 2–4 with matching alone (≈ 1.0 mm mean over these seeds).
    curve = _cable_3d()
    Ts = [_look_down(0.36 + dx, dy, 0.30, yaw=yw) for dx, dy, yw in ((0, 0, 0), (0.03, 0.003, 0.1), (-0.03, -0.004, -0.1))]
    paper, refined = [], []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        views = [_view(curve, T, noise_px=0.2, rng=rng) for T in Ts]
        p = views[2].instance.points
        d = (p[-1] - p[-5]) / np.linalg.norm(p[-1] - p[-5])
        ext = np.vstack([p, p[-1] + np.outer(np.arange(1, 13), d)])
        views[2] = View(CableInstance(points=ext, radius_px=3.0, length_px=float(np.linalg.norm(np.diff(ext, axis=0), axis=1).sum())),
                        K, Ts[2])
        a, b = triangulate_cable(views, refine=False), triangulate_cable(views)
        assert a.ok and b.ok, (a.reason, b.reason)
        paper.append(_rms_to(a, curve))
        refined.append(_rms_to(b, curve))
    assert np.mean(refined) < 0.7e-3
    assert np.mean(refined) < 0.75 * np.mean(paper)


def test_a_spline_that_does_not_explain_every_view_is_refused_with_the_view_and_reason():
    # The third view sees a cable bent 8 mm sideways: the rays still pass within the (loosened) residual gate,
    # but no 3D spline reprojects onto all three curves.
    curve = _cable_3d()
    other = curve.copy()
    other[:, 1] += 0.008 * np.sin(np.pi * np.linspace(0, 1, len(curve)))
    Ts = _three_cameras()
    shape = triangulate_cable([_view(curve, Ts[0]), _view(curve, Ts[1]), _view(other, Ts[2])], max_residual_m=0.05)
    assert not shape.ok
    assert shape.reason.startswith("view ") and "reprojects" in shape.reason


def _exact_shape() -> tuple[np.ndarray, list[np.ndarray], list[View], object]:
    """`_cable_3d` seen exactly by `_three_cameras`, and its triangulated shape: (curve, poses, views, shape)."""
    curve = _cable_3d()
    Ts = _three_cameras()
    views = [_view(curve, T) for T in Ts]
    shape = triangulate_cable(views)
    assert shape.ok
    return curve, Ts, views, shape


def test_reprojection_check_and_the_fit_check():
    curve, Ts, views, shape = _exact_shape()
    for p90, cover in reprojection_check(views, shape.knots, shape.control_points):
        assert p90 < 0.1 and cover == 1.0
    for p90, cover in reprojection_check(views, shape.knots, shape.control_points + [0.005, 0.0, 0.0]):
        assert p90 > 4.0 and cover < 0.5  # 5 mm off ≈ 8 px at 0.3 m
    rng = np.random.default_rng(1)
    noisy = [_view(curve, T, noise_px=0.5, rng=rng) for T in Ts]
    refused = triangulate_cable(noisy, max_fit_m=1e-6)
    assert not refused.ok and "departs from its triangulated samples" in refused.reason


def test_a_stretch_along_the_line_of_sight_is_measured_and_refused():
    # The same views of two splines: the flat cable runs across every line of sight; the other turns up at its
    # end and runs its last 30 % toward the cameras, which see that stretch as a stub.
    Ts = _three_cameras()
    views = [_view(_cable_3d(), T) for T in Ts]
    knots = clamped_knots(12)
    flat = np.stack([np.linspace(0.30, 0.42, 12), np.full(12, 0.01), np.full(12, 0.01)], axis=1)
    share, _ = sightline_share(views, knots, flat)
    assert share == 0.0
    rising = flat.copy()
    rising[8:, 0] = 0.39  # the last control points straight up, toward the camera at x = 0.36–0.40
    rising[8:, 2] = 0.01 + 0.03 * np.arange(1, 5)
    share, k = sightline_share(views, knots, rising)
    assert 0.15 < share < 0.45 and k in (0, 1, 2)
    assert sightline_share(views, knots, rising, max_deg=1.0)[0] < share
    # triangulate_cable applies it last: the flat cable's exact views pass; with the limit at 0 % and the angle
    # at 90°, every stretch is "along a line of sight" and the shape is refused with that reason.
    assert triangulate_cable(views).ok
    refused = triangulate_cable(views, sightline_deg=90.0, max_sightline_share=0.0)
    assert not refused.ok and "line of sight" in refused.reason and "farther apart" in refused.reason


def test_a_spline_longer_than_the_views_curves_imply_is_measured_and_refused():
    # The views of a cable lying across their lines of sight: the true shape's length is what their curves
    # imply at its depth (≈ 1; its ends lifted 1.5 cm make it a little longer), and a spline through the same
    # projections that zigzags up and down the cameras' lines of sight is far longer than that.
    _, Ts, views, shape = _exact_shape()
    ratio = length_ratio(views, shape.knots, shape.control_points)
    assert 0.95 < ratio < 1.1
    # Each control point pushed toward or away from camera 0 by ±3 cm in turn: its projections barely move
    # sideways in view 0, but the spline runs up and down by centimetres.
    c0 = Ts[0][:3, 3]
    q = shape.control_points.copy()
    ray = q - c0
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    zig = q + 0.03 * np.where(np.arange(len(q)) % 2 == 0, 1.0, -1.0)[:, None] * ray
    zig[[0, -1]] = q[[0, -1]]
    assert length_ratio(views, shape.knots, zig) > 1.5
    # triangulate_cable applies it: with the limit under the true shape's ratio, the exact views are refused
    # with that reason.
    refused = triangulate_cable(views, max_length_ratio=0.9)
    assert not refused.ok and "as long as the views' curves imply" in refused.reason and "its side" in refused.reason


def test_a_view_that_saw_only_part_of_the_cable_confirms_the_shape_the_whole_views_give():
    # Three views; the segmenter lost the last 40 % of the cable in the third, whose curve is a piece. Taken as
    # the whole cable (eqs. 2–4 match arc-length fractions) it makes the views disagree; triangulated from the two
    # whole views, the piece lies on the shape's projection and confirms it.
    curve = _cable_3d()
    Ts = _three_cameras()
    views = [_view(curve, Ts[0]), _view(curve, Ts[1]), _view(curve[:180], Ts[2])]
    assert not triangulate_cable(views, partial_share=None).ok
    shape = triangulate_cable(views)
    assert shape.ok
    d = np.linalg.norm(shape.evaluate(300)[:, None] - curve[None], axis=2).min(axis=1)
    assert np.sqrt((d**2).mean()) < 0.5e-3
    # A piece that is not on the cable (a stretch of it moved 25 px aside in that view) confirms nothing.
    off = _view(curve[:180], Ts[2])
    off.instance.points = off.instance.points + [0.0, 25.0]
    refused = triangulate_cable(views[:2] + [off])
    assert not refused.ok
