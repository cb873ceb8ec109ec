"""perception.tip: tip selection and the seed 001 §V corrections on geometry with known answers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.curves import point_to_polyline
from perception.dlo import extract_instances
from perception.tip import (
    end_pixels,
    fit_end_to_mask,
    grasped_instance,
    grasped_wire,
    gripper_camera_correction,
    gripper_goal_for_tip,
    rot_y,
    rot_z,
    select_tip,
    side_camera_correction,
    tip_frame,
    tip_of,
)
from perception.types import CableInstance, TipEstimate

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])


def _inst(points) -> CableInstance:
    pts = np.asarray(points, float)
    return CableInstance(points=pts, radius_px=3.0, length_px=float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()))


def test_tip_is_the_endpoint_with_the_minimum_row_and_points_out_of_the_cable():
    t = np.linspace(0, 1, 50)
    inst = _inst(np.stack([300 + 40 * t, 400 - 300 * t], axis=1))  # runs upward
    tip = select_tip([inst])
    assert tip.ok
    np.testing.assert_allclose(tip.point_px, [340, 100], atol=1e-6)
    np.testing.assert_allclose(tip.direction_px, np.array([40, -300]) / np.hypot(40, 300), atol=1e-6)
    left = select_tip([inst], toward=(-1, 0))  # side camera: the minimum column
    np.testing.assert_allclose(left.point_px, [300, 400], atol=1e-6)
    assert not select_tip([]).ok
    assert not select_tip([inst], toward=(0, 0)).ok
    assert not select_tip([inst], instance_index=3).ok



def test_a_grasped_wire_that_curves_back_has_its_tip_at_its_free_end():
    # Held at (200, 200), the wire leaves down and to the left and curves round and up past the fingers: its
    # free end, (300, 150), lies less far along the direction it leaves in than the held end does.
    way = np.array([[300.0, 150.0], [300, 300], [220, 320], [180, 260], [200, 200]])  # from the free end
    s = np.linspace(0, 1, 200)
    k = np.linspace(0, 1, len(way))
    inst = _inst(np.stack([np.interp(s, k, way[:, 0]), np.interp(s, k, way[:, 1])], axis=1))
    toward = (-0.5, 1.0)
    held = select_tip([inst], toward=toward)
    np.testing.assert_allclose(held.point_px, [200, 200], atol=1e-6)  # by `toward` alone: the held end
    free = select_tip([inst], toward=toward, grasp_px=np.array([201.0, 199.0]))
    np.testing.assert_allclose(free.point_px, inst.points[0], atol=1e-6)
    assert free.direction_px @ (inst.points[0] - inst.points[5]) > 0  # pointing out of the wire there

def test_gripper_camera_correction_recovers_the_tip_offset_and_angle():
    # Camera 0.12 m behind the gripper origin along z_g, looking along +z_g, image x = x_g, image y = y_g.
    T_grip_cam = np.eye(4)
    T_grip_cam[:3, 3] = [0.0, 0.0, -0.12]
    depth = 0.12  # the cable lies in the plane z_g = 0
    tip_g = np.array([0.004, -0.015, 0.0])
    direction_g = np.array([np.sin(0.1), -np.cos(0.1), 0.0])  # 0.1 rad off −y_g
    p = K @ (tip_g - T_grip_cam[:3, 3])
    q = K @ (tip_g + 0.01 * direction_g - T_grip_cam[:3, 3])
    px, qx = p[:2] / p[2], q[:2] / q[2]
    tip = TipEstimate(ok=True, point_px=px, direction_px=(qx - px) / np.linalg.norm(qx - px))
    corr = gripper_camera_correction(tip, K, T_grip_cam, depth, wanted_dir_g=(0.0, -1.0, 0.0))
    assert corr.ok
    assert corr.dx == pytest.approx(0.004, abs=1e-9)
    assert corr.dy == pytest.approx(-0.015, abs=1e-9)
    # Rotating the observed direction by α about z_g gives the wanted one.
    assert rot_z(corr.alpha) @ direction_g == pytest.approx(np.array([0.0, -1.0, 0.0]), abs=1e-9)
    assert corr.alpha == pytest.approx(-0.1, abs=1e-9)
    bad = gripper_camera_correction(tip, K, T_grip_cam, float("nan"))
    assert not bad.ok and "depth" in bad.reason
    assert not gripper_camera_correction(TipEstimate(ok=False, reason="no cable"), K, T_grip_cam, 0.1).ok


def test_side_camera_correction_scales_by_the_grasped_length():
    # Side view: image right = +x_g, image down = −z_g; 0.5 mm per pixel; the tip 8 mm below the gripper's
    # x axis and 40 mm out along it, pointing 5° downward.
    s = 0.0005
    grasp = np.array([100.0, 200.0])
    tip_px = grasp + np.array([0.040, 0.008]) / s
    d = np.array([np.cos(np.radians(5)), np.sin(np.radians(5))])
    tip = TipEstimate(ok=True, point_px=tip_px, direction_px=d)
    L = float(np.linalg.norm(tip_px - grasp)) * s
    corr = side_camera_correction(tip, grasp, L, wanted_dir_g=(1.0, 0.0, 0.0))
    assert corr.ok
    assert corr.metres_per_px == pytest.approx(s)
    assert corr.dz == pytest.approx(-0.008, abs=1e-9)
    d_g = np.array([d[0], 0.0, -d[1]])
    assert rot_y(corr.beta) @ d_g == pytest.approx(np.array([1.0, 0.0, 0.0]), abs=1e-9)
    assert not side_camera_correction(tip, grasp, -1.0).ok
    assert not side_camera_correction(tip, tip_px, 0.05).ok


def test_tip_frame_and_gripper_goal_put_the_tip_on_the_goal():
    T_grip_tip = tip_frame(0.01, -0.02, 0.005, alpha=0.2, beta=-0.1)
    np.testing.assert_allclose(T_grip_tip[:3, :3], rot_z(0.2) @ rot_y(-0.1))
    T_base_goal = np.eye(4)
    T_base_goal[:3, :3] = rot_z(0.7)
    T_base_goal[:3, 3] = [0.4, 0.1, 0.05]
    T_base_grip = gripper_goal_for_tip(T_base_goal, 0.01, -0.02, 0.005)
    tip_in_base = T_base_grip[:3, :3] @ np.array([0.01, -0.02, 0.005]) + T_base_grip[:3, 3]
    np.testing.assert_allclose(tip_in_base, T_base_goal[:3, 3], atol=1e-12)


def test_grasped_instance_is_the_one_leaving_the_fingers():
    a = _inst([[100, 100], [200, 100]])
    b = _inst([[300, 300], [300, 400]])
    assert grasped_instance([a, b], np.array([305, 402])) == 1
    assert grasped_instance([a, b], np.array([98, 101])) == 0
    assert grasped_instance([a, b], np.array([600, 10])) is None
    # With the direction the wire leaves the fingers in: a piece that ends by them but leads off across the
    # gripper's axis is not the grasped wire, one that leads along it is.
    clutter = _inst([[104, 96], [110, 160]])
    assert grasped_instance([clutter, a], np.array([104, 99])) == 0
    assert grasped_instance([clutter, a], np.array([104, 99]), toward=(1.0, 0.0)) == 1
    assert grasped_instance([clutter], np.array([104, 99]), toward=(1.0, 0.0)) is None


def _stick_out(angle_deg: float = 10.0, length: float = 160.0, start=(150.0, 200.0), radius: float = 4.5,
               colour=(40, 60, 150), surface=(185, 180, 175)):
    """A straight cut wire leaving the fingers at `start`, drawn on a plain surface (lightly blurred): the
    photo, the wire's centreline (1 px steps) and its mask."""
    a = np.radians(angle_deg)
    centre = np.asarray(start) + np.arange(0.0, length + 1.0)[:, None] * np.array([np.cos(a), np.sin(a)])
    mask = _tube_mask(centre, radius)
    rgb = np.full((480, 640, 3), surface, np.uint8)
    rgb[mask > 0] = colour
    return cv2.GaussianBlur(rgb, (0, 0), 0.7), centre, mask


def test_a_wire_the_segmenter_lost_is_read_off_the_photo_from_the_grasp():
    rgb, centre, mask = _stick_out()
    # Nothing segmented: the wire is read off the photo from the grasp to its cut end.
    wire = grasped_wire([], rgb, centre[0], toward=(1.0, 0.0))
    assert wire is not None
    assert np.linalg.norm(wire.points[0] - centre[0]) < 2.0
    assert np.linalg.norm(wire.points[-1] - centre[-1]) < 2.0
    assert abs(wire.radius_px - 4.5) < 1.0
    assert point_to_polyline(wire.points[1:-1], centre)[0].max() < 0.5  # on the wire (its two ends: above)
    # The segmenter lost the first 60 px by the fingers: the photo carries the wire to the instance.
    found = [_inst(centre[60:])]
    assert grasped_instance(found, centre[0], max_dist_px=12.0) is None
    joined = grasped_wire(found, rgb, centre[0], toward=(1.0, 0.0))
    assert joined is not None
    assert np.linalg.norm(joined.points[0] - centre[0]) < 2.0
    assert np.linalg.norm(joined.points[-1] - centre[-1]) < 2.0
    assert abs(joined.length_px - 160.0) < 4.0
    # A stripe of another colour that leaves the wire 20° off its course (a texture, a painted line) is not
    # where the wire goes on: the trace walks past it to the wire's own end.
    a = np.radians(30.0)
    stripe = centre[60] + np.arange(0.0, 121.0)[:, None] * np.array([np.cos(a), np.sin(a)])
    striped = rgb.copy()
    striped[_tube_mask(stripe, 3.0) > 0] = (200, 40, 30)
    striped[mask > 0] = cv2.GaussianBlur(np.where(mask[..., None] > 0, (40, 60, 150), 0).astype(np.uint8),
                                         (0, 0), 0.7)[mask > 0]  # the wire on top
    past = grasped_wire([_inst(stripe[8:])], striped, centre[0], toward=(1.0, 0.0))
    assert past is not None and np.linalg.norm(past.points[-1] - centre[-1]) < 3.0
    # The instance that leaves the grasp is the wire as it is.
    whole = extract_instances(mask, rgb).instances
    assert grasped_wire(whole, rgb, centre[0], toward=(1.0, 0.0)) is whole[0]
    # No wire at the grasp (a plain surface there): none.
    assert grasped_wire([], rgb, np.array([400.0, 400.0]), toward=(1.0, 0.0)) is None
    # Nor one leaving it against `toward`.
    assert grasped_wire([], rgb, centre[0], toward=(-1.0, 0.0)) is None
    # Bad input: a one-line error naming the argument, not a crash deep inside.
    for bad, kwargs in ((rgb[..., 0], {}), (rgb.astype(np.float32), {}), (rgb, {"grasp_px": [np.nan, 1.0]}),
                        (rgb, {"toward": (0.0, 0.0)})):
        args = {"grasp_px": centre[0], "toward": (1.0, 0.0), **kwargs}
        with pytest.raises(ValueError, match="rgb|grasp_px|toward"):
            grasped_wire([], bad, **args)


def test_the_tip_read_off_the_photo_where_the_mask_is_a_blurred_copy_of_the_wire():
    # A network's mask: grown on one side (it leans toward one flank) and fading 12 px before the cut end. The
    # tip fitted to that mask is off; read off the photo it is within a fraction of a px and a degree.
    rgb, centre, _ = _stick_out(angle_deg=-14.0)
    true_dir = (centre[-1] - centre[0]) / np.linalg.norm(centre[-1] - centre[0])
    lean = np.array([-true_dir[1], true_dir[0]])
    skewed = _tube_mask(centre[:-12] + 4.0 * lean * np.linspace(0, 1, len(centre) - 12)[:, None], 5.5)
    inst = extract_instances(skewed).instances[0]
    on_mask = select_tip([inst], toward=(1.0, 0.0), mask=skewed)
    on_photo = select_tip([inst], toward=(1.0, 0.0), mask=skewed, rgb=rgb)

    def deg(d):
        return np.degrees(np.arccos(np.clip(d @ true_dir, -1, 1)))

    assert np.linalg.norm(on_mask.point_px - centre[-1]) > 5.0
    assert np.linalg.norm(on_photo.point_px - centre[-1]) < 1.0
    assert deg(on_photo.direction_px) < 0.5 < deg(on_mask.direction_px)
    own = end_pixels(rgb, inst, on_photo.point_px, on_photo.direction_px)
    assert own is not None and not own[:, :140].any()  # only the wire's end, not the whole photo
    # A wire of the surface's own colour does not stand out: no pixels, and the tip stays the mask's.
    flat = np.full_like(rgb, (185, 180, 175))
    assert end_pixels(flat, inst, on_mask.point_px, on_mask.direction_px) is None
    same = select_tip([inst], toward=(1.0, 0.0), mask=skewed, rgb=flat)
    np.testing.assert_allclose(same.point_px, on_mask.point_px)
    with pytest.raises(ValueError, match="rgb: expected an H×W×3 uint8 photo"):
        select_tip([inst], toward=(1.0, 0.0), mask=skewed, rgb=rgb[..., 0])



def test_specks_of_the_wires_colour_past_its_end_do_not_carry_the_tip_on():
    # A grainy surface with a few px of the wire's colour scattered just past the cut end (and one 2×2 fleck):
    # the wire's pixels are the piece joined to it, so the tip stays at the cut end.
    rgb, centre, mask = _stick_out(angle_deg=5.0)
    rng = np.random.default_rng(3)
    grainy = np.clip(rgb.astype(int) + rng.normal(0, 6, rgb.shape), 0, 255).astype(np.uint8)
    end, d = centre[-1], (centre[-1] - centre[-2]) / np.linalg.norm(centre[-1] - centre[-2])
    for k in (4, 7, 9, 12):
        x, y = np.round(end + k * d + rng.uniform(-2, 2, 2)).astype(int)
        grainy[y, x] = (40, 60, 150)
    x, y = np.round(end + 6 * d).astype(int)
    grainy[y:y + 2, x:x + 2] = (40, 60, 150)
    inst = extract_instances(mask).instances[0]
    on_photo = select_tip([inst], toward=(1.0, 0.0), mask=mask, rgb=grainy)
    assert np.linalg.norm(on_photo.point_px - end) < 1.0
    own = end_pixels(grainy, inst, on_photo.point_px, on_photo.direction_px)
    assert own is not None and not own[:, int(round(end[0])) + 3:].any()  # nothing 3 px or more past the end


def test_the_photos_wire_ends_where_it_ends_not_where_a_walk_or_a_stripe_runs_on():
    # The instance runs 15 px on past the drawn wire's cut end (a walk that went too far), and a thin dark
    # stripe, 3 px wide (a third of the wire) and nearer its colour than the surface's, touches the end and runs on.
    # The wire's own pixels stop at the cut end, and so does the tip.
    rgb, centre, mask = _stick_out(angle_deg=0.0)
    end = centre[-1]
    rgb[int(end[1]) - 1:int(end[1]) + 2, int(end[0]):int(end[0]) + 40] = (60, 70, 130)
    long = _inst(np.vstack([centre, end + np.arange(1.0, 16.0)[:, None] * [1.0, 0.0]]))
    long.radius_px = 4.5
    tip = select_tip([long], toward=(1.0, 0.0), mask=_tube_mask(long.points, 4.5), rgb=rgb)
    assert abs(tip.point_px[0] - end[0]) < 1.5 and abs(tip.point_px[1] - end[1]) < 1.0
    own = end_pixels(rgb, long, long.points[-1], np.array([1.0, 0.0]))
    assert own is not None and not own[:, int(end[0]) + 3:].any()

def test_tip_direction_follows_a_curved_end():
    # A circular arc of radius 200 px ending at angle 0: the tangent there is exactly +y (out of the cable).
    a = np.linspace(-1.0, 0.0, 300)
    inst = _inst(np.stack([200 * np.cos(a), 200 * np.sin(a)], axis=1))
    p, d = tip_of(inst, at_start=False)
    np.testing.assert_allclose(p, [200, 0], atol=1e-6)
    assert np.degrees(np.arccos(d @ np.array([0.0, 1.0]))) < 0.5


def _tube_mask(centre: np.ndarray, radius: float, size=(480, 640)) -> np.ndarray:
    """Binary mask of a flat-ended tube of `radius` px around a polyline (a cut wire), 1/16 px vertices."""
    d = np.gradient(centre, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1, keepdims=True)
    outline = np.concatenate([centre + n * radius, (centre - n * radius)[::-1]])
    m = np.zeros(size, np.uint8)
    cv2.fillPoly(m, [np.round(outline * 16).astype(np.int32).reshape(-1, 1, 2)], 255, cv2.LINE_8, 4)
    return m


@pytest.mark.parametrize("end_deg", [7.0, 33.0, -61.0])
def test_tip_fitted_to_the_mask_recovers_a_curved_ends_direction(end_deg):
    # A circular arc (radius 400 px, 5 px thick wire) ending at a known angle: the exact tangent and tip are known.
    # The instance's spline is made wrong near the end the way an extrapolated end is (bent 6°, 2 px short);
    # the mask fit must recover the direction within 0.5° and the tip within 0.8 px (the spline tangent of the
    # same instance is off by several degrees).
    R, a_end = 400.0, np.radians(end_deg)
    a = np.linspace(a_end - 0.5, a_end, 400)
    c = np.array([320.0, 240.0]) - R * np.array([np.cos(a_end - np.pi / 2), np.sin(a_end - np.pi / 2)])
    centre = c + R * np.stack([np.cos(a - np.pi / 2), np.sin(a - np.pi / 2)], 1)
    true_tip, true_dir = centre[-1], np.array([np.cos(a_end), np.sin(a_end)])
    mask = _tube_mask(centre, 5.0)
    pts = centre.copy()
    s_back = np.linalg.norm(pts - true_tip, axis=1)
    tail = s_back < 25.0  # the last 25 px: rotated by 6° about the point 25 px back, and 2 px short
    pivot = pts[np.argmin(np.abs(s_back - 25.0))]
    ang = np.radians(6.0)
    Rm = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    pts[tail] = pivot + (pts[tail] - pivot) @ Rm.T * 0.92
    inst = _inst(pts)
    inst.radius_px = 5.0
    _, d_spline = tip_of(inst, at_start=False)
    p, d = tip_of(inst, at_start=False, mask=mask)
    err = np.degrees(np.arccos(np.clip(d @ true_dir, -1, 1)))
    assert np.degrees(np.arccos(np.clip(d_spline @ true_dir, -1, 1))) > 3.0  # the spline alone is off
    assert err < 0.5
    assert np.linalg.norm(p - true_tip) < 0.8
    tip = select_tip([inst], toward=true_dir, mask=mask)
    np.testing.assert_allclose(tip.direction_px, d, atol=1e-9)


def test_a_tip_the_segmenter_lost_is_taken_where_the_photo_ends_with_the_masks_direction():
    # A grasped wire's stick-out (as the gripper camera sees it): the mask stops 30 px short of the cut end,
    # the photo shows the wire to its end. The instance stage walks on along the photo; the tip fitted to the
    # mask keeps the walk's length (before, it fell back to where the mask stopped) and the mask's direction.
    a = np.radians(8.0)
    true_dir = np.array([np.cos(a), np.sin(a)])
    centre = np.array([200.0, 220.0]) + np.linspace(0.0, 220.0, 221)[:, None] * true_dir
    true_tip = centre[-1]
    rgb = np.full((480, 640, 3), (185, 180, 175), np.uint8)
    rgb[_tube_mask(centre, 5.0) > 0] = (40, 60, 150)
    rgb = cv2.GaussianBlur(rgb, (0, 0), 0.7)
    mask = _tube_mask(centre[:-30], 5.0)
    res = extract_instances(mask, rgb)
    assert res.ok and len(res.instances) == 1
    tip = select_tip(res.instances, toward=(1.0, 0.0), mask=mask)
    assert tip.ok
    assert np.linalg.norm(tip.point_px - true_tip) < 2.0
    assert np.degrees(np.arccos(np.clip(tip.direction_px @ true_dir, -1, 1))) < 1.0
    # Where the mask itself ends at the tip, the fit is the mask's, as before.
    full = _tube_mask(centre, 5.0)
    at_mask = select_tip(extract_instances(full, rgb).instances, toward=(1.0, 0.0), mask=full)
    assert np.linalg.norm(at_mask.point_px - true_tip) < 1.0


def test_mask_fit_gives_none_without_the_cable_and_select_tip_keeps_the_spline():
    t = np.linspace(0, 1, 50)
    inst = _inst(np.stack([300 + 40 * t, 400 - 300 * t], axis=1))
    empty = np.zeros((480, 640), np.uint8)
    assert fit_end_to_mask(empty, inst.points[-1], np.array([0.0, -1.0]), 3.0) is None
    assert fit_end_to_mask(empty, inst.points[-1], np.array([0.0, -1.0]), float("nan")) is None
    tip = select_tip([inst], mask=empty)  # nothing to fit: the spline's answer, unchanged
    np.testing.assert_allclose(tip.point_px, [340, 100], atol=1e-6)
    np.testing.assert_allclose(tip.direction_px, np.array([40, -300]) / np.hypot(40, 300), atol=1e-6)
