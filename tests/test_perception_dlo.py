"""perception.dlo on drawn masks with known centrelines: recovery, crossings, bad and noisy masks."""

from __future__ import annotations

import time
from dataclasses import replace

import cv2
import numpy as np
import pytest

from perception.curves import point_to_polyline
from perception.dlo import DloParams, extract_instances
from photos import table_curves, table_scene, thick_scene, thin_wire_scene


def _curve(kind: str, n: int = 400) -> np.ndarray:
    t = np.linspace(0, 1, n)
    if kind == "arc":
        a = np.pi * (0.15 + 0.7 * t)
        return np.stack([320 + 200 * np.cos(a), 420 - 200 * np.sin(a)], axis=1)
    if kind == "s":
        return np.stack([80 + 480 * t, 240 + 90 * np.sin(2 * np.pi * t)], axis=1)
    if kind == "diag1":
        return np.stack([100 + 440 * t, 60 + 360 * t], axis=1)
    if kind == "diag2":
        return np.stack([100 + 440 * t, 420 - 360 * t], axis=1)
    raise ValueError(kind)


def _draw(curves, width=9, shape=(480, 640)) -> np.ndarray:
    """Flat-ended bands of `width` px along the curves (a cut wire's silhouette)."""
    m = np.zeros(shape, np.uint8)
    for c in curves:
        d = np.gradient(c, axis=0)
        n = np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1, keepdims=True)
        outline = np.concatenate([c + n * width / 2, (c - n * width / 2)[::-1]])
        cv2.fillPoly(m, [np.round(outline * 16).astype(np.int32).reshape(-1, 1, 2)], 255, cv2.LINE_8, 4)
    return m


def _photo(curves, colour, width=9, surface=(200, 190, 170), shape=(480, 640)) -> np.ndarray:
    """A photo of square-cut cables of `width` px (the silhouettes `_draw` gives, edges blurred a little) on a
    plain surface."""
    rgb = np.full((*shape, 3), surface, np.uint8)
    rgb[_draw(curves, width, shape) > 0] = colour
    return cv2.GaussianBlur(rgb, (0, 0), 0.7)


def _dist_to_curve(pts: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Distance of each point to a densely sampled polyline."""
    d = np.linalg.norm(pts[:, None, :] - curve[None], axis=2)
    return d.min(axis=1)


@pytest.mark.parametrize("kind", ["arc", "s"])
def test_a_drawn_spline_is_recovered(kind):
    curve = _curve(kind)
    res = extract_instances(_draw([curve]))
    assert res.ok, res.reason
    assert len(res.instances) == 1
    inst = res.instances[0]
    err = _dist_to_curve(inst.points, curve)
    assert err.mean() < 1.0 and err.max() < 2.0
    # Endpoints: at the drawn (square-cut) ends.
    ends = inst.endpoints
    d_direct = np.linalg.norm(ends - curve[[0, -1]], axis=1).max()
    d_swapped = np.linalg.norm(ends - curve[[-1, 0]], axis=1).max()
    assert min(d_direct, d_swapped) < 3.0
    assert inst.radius_px == pytest.approx(4.5, abs=1.0)
    length = np.linalg.norm(np.diff(curve, axis=0), axis=1).sum()
    assert inst.length_px == pytest.approx(length, rel=0.05)
    # Points are ordered along the cable and evenly spaced.
    steps = np.linalg.norm(np.diff(inst.points, axis=0), axis=1)
    assert steps.max() < 6.0 and steps.min() > 2.0


def test_two_crossing_cables_stay_two_instances():
    c1, c2 = _curve("diag1"), _curve("diag2")
    res = extract_instances(_draw([c1, c2]))
    assert res.ok, res.reason
    assert len(res.instances) == 2
    assert res.crossings == 1
    # Each instance follows one of the two lines along its whole length (no switching at the crossing).
    for inst in res.instances:
        e1 = _dist_to_curve(inst.points[2:-2], c1).max()
        e2 = _dist_to_curve(inst.points[2:-2], c2).max()
        assert min(e1, e2) < 4.0, (e1, e2)
    assert {np.argmin([_dist_to_curve(i.points, c).max() for c in (c1, c2)]) for i in res.instances} == {0, 1}


@pytest.mark.parametrize("radius", [15.0, 30.0])
def test_a_cable_that_crosses_itself_in_a_loop_stays_one_cable(radius):
    """A loop (a trochoid: the cable runs on, turns back over itself and on again): the crossing is the cable's
    own, and it is chained straight through it both times."""
    t = np.linspace(-1.2 * np.pi, 1.2 * np.pi, 1500)
    curve = np.stack([320 + radius * 1.5 * (t - 2 * np.sin(t)), 240 - radius * (1 - 2 * np.cos(t))], axis=1)
    res = extract_instances(_draw([curve], width=7))
    assert res.ok, res.reason
    assert len(res.instances) == 1
    inst = res.instances[0]
    length = np.linalg.norm(np.diff(curve, axis=0), axis=1).sum()
    assert inst.length_px == pytest.approx(length, rel=0.05)
    assert np.median(_dist_to_curve(inst.points, curve)) < 1.0
    assert res.crossings >= 1


def test_shallow_crossing_of_curved_cables():
    t = np.linspace(0, 1, 400)
    c1 = np.stack([60 + 520 * t, 240 + 120 * np.sin(np.pi * t) - 60], axis=1)
    c2 = np.stack([60 + 520 * t, 300 - 120 * np.sin(np.pi * t) + 30], axis=1)
    res = extract_instances(_draw([c1, c2], width=8))
    assert res.ok and len(res.instances) == 2
    for inst in res.instances:
        assert min(_dist_to_curve(inst.points[2:-2], c).max() for c in (c1, c2)) < 4.0


@pytest.mark.parametrize("angle_deg", [15, 20, 25])
def test_a_crossing_at_a_small_angle_is_one_crossing_not_two_ys(angle_deg):
    # Two 11 px bands crossing at 15–25° overlap for 40–80 px: the skeleton forks into two Y's joined by a
    # bridge several radii long. Pairing each Y on its own sends one cable into the other; merging the two
    # Y's pairs the four arms straight through.
    t = np.linspace(0, 1, 400)
    a = np.deg2rad(angle_deg / 2)
    c1 = np.stack([320 + (t - 0.5) * 500 * np.cos(a), 240 + (t - 0.5) * 500 * np.sin(a)], axis=1)
    c2 = np.stack([320 + (t - 0.5) * 500 * np.cos(a), 240 - (t - 0.5) * 500 * np.sin(a)], axis=1)
    mask = _draw([c1, c2], width=11)

    def straight_through(res) -> bool:  # two instances, one on each line (within the overlap the mask cannot
        if not res.ok or len(res.instances) != 2:  # tell the two apart: a few px off there)
            return False
        d = [[_dist_to_curve(i.points[2:-2], c) for c in (c1, c2)] for i in res.instances]
        return any(all(d[i][k].mean() < 1.0 and d[i][k].max() < 6.0 for i, k in zip((0, 1), ks))
                   for ks in ((0, 1), (1, 0)))

    res = extract_instances(mask)
    assert straight_through(res) and res.crossings == 1
    assert all(i.length_px == pytest.approx(500, rel=0.03) for i in res.instances)
    # The merge rule of short bridges alone (bridge_factor 0) sends one cable into the other or cuts it in two.
    assert not straight_through(extract_instances(mask, params=DloParams(bridge_factor=0.0)))


def test_colour_helps_at_a_crossing_but_is_optional():
    c1, c2 = _curve("diag1"), _curve("diag2")
    rgb = np.full((480, 640, 3), 230, np.uint8)
    for c, col in ((c1, (200, 30, 30)), (c2, (30, 30, 200))):
        cv2.polylines(rgb, [np.round(c).astype(np.int32).reshape(-1, 1, 2)], False, col, 9)
    res = extract_instances(_draw([c1, c2]), rgb)
    assert res.ok and len(res.instances) == 2


@pytest.mark.parametrize("shape", [(480, 640), (480, 640, 4), (480, 640, 1)])
def test_an_image_that_is_not_8_bit_rgb_is_left_out(shape):
    # A grey or RGBA image of the mask's size cannot be read as colour: the instances are those of the mask alone
    # (a grey one used to crash the crossing colours, an RGBA one to drop every cable).
    c1, c2 = _curve("diag1"), _curve("diag2")
    mask = _draw([c1, c2])
    alone = extract_instances(mask)
    res = extract_instances(mask, np.full(shape, 128, np.uint8))
    assert res.ok and len(res.instances) == len(alone.instances) == 2
    for a, b in zip(res.instances, alone.instances):
        np.testing.assert_allclose(a.points, b.points)


def test_a_gap_in_the_mask_is_bridged():
    curve = _curve("s")
    m = _draw([curve])
    m[:, 318:324] = 0  # a 6 px occlusion across the cable
    res = extract_instances(m)
    assert res.ok and len(res.instances) == 1


def test_a_long_gap_is_bridged_where_the_image_shows_the_cable_and_only_there():
    # A segmenter that lost 70 px of a curved cable (pale insulation, a stripe): the mask has two pieces whose
    # ends are far beyond the reach of a plain gap. The photo still shows the cable across the gap.
    curve = _curve("arc")
    rgb = _photo([curve], (60, 140, 60))
    mask = _draw([curve])
    gap = (curve[:, 0] > 285) & (curve[:, 0] < 355)
    for x, y in curve[gap]:
        cv2.circle(mask, (int(round(x)), int(round(y))), 7, 0, -1)
    two = extract_instances(mask)  # no image: no evidence
    assert two.ok and len(two.instances) == 2
    res = extract_instances(mask, rgb)
    assert res.ok and len(res.instances) == 1
    inst = res.instances[0]
    d = _dist_to_curve(inst.points, curve)
    assert d.mean() < 1.0 and d.max() < 3.0  # across the gap too: the join follows the cable's curve
    assert inst.length_px == pytest.approx(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum(), rel=0.03)
    # Where the photo shows only the surface between the two ends, they stay two cables.
    bare = rgb.copy()
    for x, y in curve[gap]:
        cv2.circle(bare, (int(round(x)), int(round(y))), 7, (200, 190, 170), -1)
    assert len(extract_instances(mask, bare).instances) == 2
    # … and so do two ends that face each other but differ in colour.
    other = rgb.copy()
    right = curve[:, 0] >= 320
    cv2.polylines(other, [np.round(curve[right] * 16).astype(np.int32).reshape(-1, 1, 2)], False, (170, 40, 40), 9,
                  cv2.LINE_AA, 4)
    assert len(extract_instances(mask, other).instances) == 2


def test_a_gap_of_140_px_is_bridged_on_the_photos_evidence_alone():
    """With the walk off, the evidence bridge alone joins two pieces of a wire 140 px apart (a pale wire lost
    along most of a stretch, 00038 of the dev photos), and only within its reach."""
    curve = _curve("diag1")
    rgb = np.full((480, 640, 3), (200, 190, 170), np.uint8)
    cv2.polylines(rgb, [np.round(curve * 16).astype(np.int32).reshape(-1, 1, 2)], False, (60, 140, 60), 9,
                  cv2.LINE_AA, 4)
    mask = _draw([curve])
    for x, y in curve[(curve[:, 0] > 260) & (curve[:, 0] < 350)]:
        cv2.circle(mask, (int(round(x)), int(round(y))), 7, 0, -1)
    no_walk = DloParams(walk_max_px=0.0)
    res = extract_instances(mask, rgb, no_walk)
    assert res.ok and len(res.instances) == 1
    d = _dist_to_curve(res.instances[0].points, curve)
    assert d.mean() < 1.5 and d.max() < 6.0  # the join is the cubic through the two ends (their directions
    # read off round-cut ends), not the cable's own centre
    assert len(extract_instances(mask, rgb, replace(no_walk, evidence_gap_px=100.0)).instances) == 2


def test_a_gap_across_a_bend_is_bridged_where_the_ends_meet_the_chord_at_35_degrees():
    """A wire bent round a 90 px radius, about 70° of its arc lost by the mask between the skeleton's ends (each
    end's tangent some 35° off the line between them: a ring crossing under another cable, 00026 of the dev
    photos), walk off."""
    a = np.radians(np.linspace(160, 380, 800))
    curve = np.stack([320 + 90 * np.cos(a), 300 + 90 * np.sin(a)], axis=1)
    rgb = np.full((480, 640, 3), (200, 190, 170), np.uint8)
    cv2.polylines(rgb, [np.round(curve * 16).astype(np.int32).reshape(-1, 1, 2)], False, (60, 140, 60), 9,
                  cv2.LINE_AA, 4)
    mask = _draw([curve])
    deg = np.degrees(a)
    for x, y in curve[(deg > 250) & (deg < 290)]:  # the skeleton's ends lie another 20° or so down the arc
        cv2.circle(mask, (int(round(x)), int(round(y))), 5, 0, -1)
    no_walk = DloParams(walk_max_px=0.0)
    res = extract_instances(mask, rgb, no_walk)
    assert res.ok and len(res.instances) == 1
    assert np.median(_dist_to_curve(res.instances[0].points, curve)) < 1.5
    assert len(extract_instances(mask, rgb, replace(no_walk, evidence_max_angle_deg=30.0)).instances) == 2


def test_an_end_the_segmenter_lost_is_followed_on_the_photo_as_far_as_the_cable_goes():
    # The mask stops 80 px short of the cable's real end (its last stretch pale in the segmenter's eyes);
    # the photo shows the cable, cut square, to its end, and beyond it only the surface.
    curve = _curve("arc")
    rgb = _photo([curve], (60, 140, 60))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    seen = curve[arc <= arc[-1] - 80]
    mask = _draw([seen])
    short = extract_instances(mask)
    assert np.linalg.norm(short.instances[0].endpoints - curve[-1], axis=1).min() > 70
    res = extract_instances(mask, rgb)
    assert res.ok and len(res.instances) == 1
    inst = res.instances[0]
    # The real end, not the mask's: a walked end keeps its length (it has no skeleton corner to trim).
    tangent = (curve[-1] - curve[-5]) / np.linalg.norm(curve[-1] - curve[-5])
    walked_end = inst.endpoints[np.argmin(np.linalg.norm(inst.endpoints - curve[-1], axis=1))]
    assert abs((walked_end - curve[-1]) @ tangent) < 2.5
    assert np.linalg.norm(walked_end - curve[-1]) < 4.0
    assert np.linalg.norm(inst.endpoints - curve[0], axis=1).min() < 6.0  # the other end did not walk on
    assert _dist_to_curve(inst.points, curve).max() < 3.0
    assert inst.length_px == pytest.approx(arc[-1], rel=0.03)
    # Where the mask stops at the cable's real end and a line of another colour goes on (a ridge of a textured
    # surface, a seam), the walk does not follow it.
    done = _draw([curve])
    ridge = curve[-1] + np.arange(0, 90.0)[:, None] * tangent  # straight on from the tip
    textured = rgb.copy()
    cv2.polylines(textured, [np.round(ridge[3:] * 16).astype(np.int32).reshape(-1, 1, 2)], False, (110, 70, 40), 5,
                  cv2.LINE_AA, 4)
    end = extract_instances(done, textured).instances[0]
    assert np.linalg.norm(end.endpoints - curve[-1], axis=1).min() < 4.0
    # A short piece (under min_length_px) does not walk: a stub is not made a cable by what lies beyond it.
    stub = _draw([curve[arc <= 50]])
    assert not extract_instances(stub, rgb).ok
    # A piece in the middle that walks on at both ends, so that most of the cable is the photo's: it keeps the
    # radius of the part on the mask (by the median along all of it the radius was 0, and the piece was
    # dropped as a line with nothing beside it).
    middle = _draw([curve[np.abs(arc - arc[-1] / 2) <= 70]])
    res = extract_instances(middle, rgb)
    assert res.ok and len(res.instances) == 1
    inst = res.instances[0]
    assert inst.radius_px == pytest.approx(extract_instances(middle).instances[0].radius_px, abs=0.1)
    assert inst.length_px > 300 and _dist_to_curve(inst.points, curve).max() < 3.0


def test_the_last_px_the_mask_lost_are_read_off_the_photo():
    # A network's mask fades a few px before a wire's cut end: too few for a walk (4 moves of 3 px) to take
    # back; the end is located on the photo in 0.5 px steps.
    curve = _curve("diag1")
    tangent = (curve[-1] - curve[-5]) / np.linalg.norm(curve[-1] - curve[-5])
    rgb = _photo([curve], (40, 60, 150))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])

    def along(res):  # signed px of the instance's end past the wire's real end
        e = res.instances[0].endpoints
        return float((e[np.argmin(np.linalg.norm(e - curve[-1], axis=1))] - curve[-1]) @ tangent)

    short = _draw([curve[arc <= arc[-1] - 7]])
    assert along(extract_instances(short, rgb, DloParams(end_locate_px=0))) < -5.0
    assert abs(along(extract_instances(short, rgb))) < 1.0
    # Where the mask ends where the wire does, the end stays; on a wire that goes on in another colour (a
    # ferrule) too.
    assert abs(along(extract_instances(_draw([curve]), rgb))) < 1.0
    ferrule = rgb.copy()
    ferrule[_draw([curve[-1] + np.arange(0, 20.0)[:, None] * tangent], width=7) > 0] = (210, 170, 40)  # brass
    assert abs(along(extract_instances(_draw([curve]), ferrule))) < 1.0


def test_separate_cables_and_specks():
    m = _draw([_curve("arc")[:150], _curve("diag2")[250:]])
    m[10:13, 10:13] = 255  # a speck, not a cable
    res = extract_instances(m)
    assert res.ok and len(res.instances) == 2


@pytest.mark.parametrize(
    "mask, words",
    [
        (None, "no mask"),
        (np.zeros((480, 640), np.uint8), "no cable"),
        (np.full((480, 640), 255, np.uint8), "not a cable mask"),
        (np.zeros((480, 640), np.float32), "dtype"),
        (np.zeros((0, 0), np.uint8), "empty"),
        (np.zeros((4, 480, 640), np.uint8), "shape"),
        ([[0, 1], [1, 0]], "numpy array"),
    ],
)
def test_bad_masks_give_failures_with_reasons(mask, words):
    res = extract_instances(mask)
    assert not res.ok
    assert words in res.reason


def _assert_sane(res, shape):
    """A result is a failure with a reason, or cables that lie in the image: finite points inside the frame
    (a pixel's half beyond it at most, and the spline's overshoot at a cut end), a positive radius and length."""
    assert res.ok or res.reason
    h, w = shape[:2]
    for inst in res.instances:
        for pts in (inst.points, inst.sample(50)):
            assert len(pts) >= 2 and np.isfinite(pts).all()
            assert (pts >= -3).all() and (pts <= [w + 2, h + 2]).all(), (pts.min(axis=0), pts.max(axis=0), shape)
        assert np.isfinite(inst.radius_px) and inst.radius_px > 0
        assert 0 < inst.length_px < 4 * (h + w) * 4


def test_noisy_masks_never_crash_and_stay_fast():
    rng = np.random.default_rng(3)
    for i in range(12):
        m = _draw([_curve("s"), _curve("diag1")])
        noise = rng.random(m.shape) < rng.uniform(0.001, 0.08)
        m[noise] = 255 - m[noise]  # salt and pepper, holes inside the cable too
        if i % 3 == 0:
            blobs = cv2.GaussianBlur(rng.random(m.shape).astype(np.float32), (0, 0), 4)
            m[blobs > np.quantile(blobs, 0.9)] = 255
        # Every other mask comes with a photo of noise, where the image checks (bridges, walks) find evidence
        # everywhere.
        rgb = rng.integers(0, 256, (*m.shape, 3), dtype=np.uint8) if i % 2 else None
        t0 = time.perf_counter()
        res = extract_instances(m, rgb)
        assert time.perf_counter() - t0 < 5.0  # generous: the machine is shared; the budget is 0.5 s
        _assert_sane(res, m.shape)


def test_random_masks_of_specks_lines_and_discs_never_crash():
    # Degenerate graphs: isolated pixels (no edges), skeletons that are all junctions, tiny loops, frames.
    rng = np.random.default_rng(0)
    for i in range(300):
        m = np.zeros((int(rng.integers(64, 264)), int(rng.integers(64, 264))), np.uint8)
        for _ in range(int(rng.integers(1, 6))):
            kind = rng.integers(0, 3)
            a, b = (tuple(int(v) for v in rng.integers(0, 200, 2)) for _ in range(2))
            if kind == 0:
                cv2.circle(m, a, int(rng.integers(1, 12)), 255, -1)
            elif kind == 1:
                cv2.line(m, a, b, 255, int(rng.integers(1, 9)))
            else:
                m[rng.random(m.shape) > 0.97] = 255
        rgb = None
        if i % 2:  # a photo too: noise, or the mask itself drawn on a plain surface
            rgb = (rng.integers(0, 256, (*m.shape, 3), dtype=np.uint8) if i % 4 == 1
                   else np.where(m[..., None] > 0, 40, 210).astype(np.uint8).repeat(3, axis=2))
        res = extract_instances(m, rgb)
        _assert_sane(res, m.shape)


def test_photos_cut_and_resized_to_any_size_give_cables_inside_their_frame():
    # Crops of 16 px to the whole view, resized ×0.2–×3, through each segmenter: the stage's lengths scale with
    # the side, and at 100-odd px its splines once left the frame (12 of 150 such cuts of the dev photos).
    from models.synth import sample_for_index
    from perception.dlo import perceive_dlo

    rng = np.random.default_rng(1)
    sources = [table_scene(0), table_scene(150)] + [
        cv2.resize(sample_for_index(9_000_001, k, 240, 320).rgb, (640, 480)) for k in range(4)]
    for i in range(60):
        src = sources[i % len(sources)]
        ch, cw = int(rng.integers(16, 481)), int(rng.integers(16, 641))
        y0, x0 = int(rng.integers(0, 481 - ch)), int(rng.integers(0, 641 - cw))
        f = float(np.exp(rng.uniform(np.log(0.2), np.log(3.0))))
        size = (max(16, int(cw * f)), max(16, int(ch * f)))
        img = cv2.resize(src[y0:y0 + ch, x0:x0 + cw], size, interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR)
        res = perceive_dlo(np.ascontiguousarray(img), method=("classical", "auto")[i % 2])
        _assert_sane(res, img.shape)
        assert res.mask is None or res.mask.shape == img.shape[:2]


def test_time_budget_turns_into_a_failure():
    m = _draw([_curve("s"), _curve("diag1"), _curve("diag2"), _curve("arc")])
    res = extract_instances(m, params=DloParams(time_budget_ms=0.0))
    assert not res.ok and "budget" in res.reason


def test_spline_sampling_and_tangent():
    res = extract_instances(_draw([_curve("diag1")]))
    inst = res.instances[0]
    mid = inst.sample(np.array([0.5]))[0]
    assert np.linalg.norm(mid - np.array([320, 240])) < 3.0
    t = inst.tangent(0.5)
    assert abs(abs(t @ (np.array([440, 360]) / np.hypot(440, 360))) - 1) < 1e-3


def test_a_path_along_the_image_border_is_an_artefact():
    edge = np.stack([np.linspace(20, 620, 300), np.full(300, 1.5)], axis=1)  # a dark frame line at the top
    m = _draw([edge, _curve("arc")], width=4)
    res = extract_instances(m)
    assert res.ok and len(res.instances) == 1
    assert _dist_to_curve(res.instances[0].points, _curve("arc")).max() < 3.0


def test_two_cables_that_meet_at_the_frame_are_two_not_one_that_turns_back():
    """Two wires that leave the view at the same point of its right edge (a V with its apex on the frame): the
    mask shows one bent band, which only the frame turns back; no cable bends that sharply."""
    t = np.linspace(0, 1, 300)[:, None]
    apex = np.array([639.0, 240.0])
    upper = (1 - t) * np.array([380.0, 130.0]) + t * apex
    lower = (1 - t) * np.array([380.0, 350.0]) + t * apex
    m = _draw([upper, lower], width=8)
    res = extract_instances(m)
    assert res.ok, res.reason
    assert len(res.instances) == 2
    for inst, line in zip(sorted(res.instances, key=lambda i: i.points[:, 1].mean()), (upper, lower)):
        assert np.median(_dist_to_curve(inst.points, line)) < 1.5
    # The cut is what keeps them apart: without it the V is one path.
    assert len(extract_instances(m, params=DloParams(frame_turn_deg=0.0)).instances) == 1


def _bent(corner_xy, legs) -> np.ndarray:
    """A polyline from `corner_xy` along each leg ((dx, dy) px) in turn, every 1 px."""
    pts, at = [], np.asarray(corner_xy, float)
    for leg in legs:
        leg = np.asarray(leg, float)
        n = int(np.linalg.norm(leg))
        pts.append(at + np.linspace(0, 1, n, endpoint=False)[:, None] * leg)
        at = at + leg
    return np.concatenate(pts + [at[None]])


@pytest.mark.parametrize("shape", ["U along the edge", "corner onto the edge"])
def test_a_cable_that_bends_beside_the_frame_stays_one(shape):
    """A U-turn of a 75 px radius whose outside runs along the right edge, within a radius of it; a cable that
    comes to the left edge and turns to run along it (it does not turn back into the view)."""
    if shape == "U along the edge":
        a = np.linspace(-np.pi / 2, np.pi / 2, 300)
        bend = np.stack([560 + 75 * np.cos(a), 240 + 75 * np.sin(a)], axis=1)
        tail = np.linspace(300, 559, 100)
        curve = np.concatenate([np.stack([tail, np.full(100, 165.0)], 1), bend,
                                np.stack([tail[::-1], np.full(100, 315.0)], 1)])
    else:
        curve = _bent((320.0, 250.0), [(-316.0, -100.0), (0.0, 110.0)])  # a turn of 108°, at x = 4
    res = extract_instances(_draw([curve], width=8))
    assert res.ok, res.reason
    assert len(res.instances) == 1
    assert np.median(_dist_to_curve(res.instances[0].points, curve)) < 1.0


def test_a_short_glimpse_of_a_cable_across_a_corner_is_dropped_a_stub_with_its_tip_in_view_is_not():
    """84 px of a cable crossing the bottom-right corner (both ends cut by the frame) is shorter than 1.5 × the
    60 px minimum; a 71 px stub that ends inside the view, and a 140 px piece across the corner, are kept, and so
    is a 76 px one across a 200×150 view (the limit is at most 15 % of the view's longer side)."""
    def line(a, b):
        t = np.linspace(0, 1, 200)[:, None]
        return (1 - t) * np.asarray(a, float) + t * np.asarray(b, float)

    glimpse, stub, long_piece = line((640, 420), (580, 480)), line((640, 420), (585, 465)), line((640, 380), (540, 480))
    res = extract_instances(_draw([glimpse, _curve("arc")], width=8))
    assert res.ok and len(res.instances) == 1
    assert _dist_to_curve(res.instances[0].points, _curve("arc")).max() < 3.0
    assert len(extract_instances(_draw([glimpse], width=8), params=DloParams(min_glimpse_factor=1.0)).instances) == 1
    for kept in (stub, long_piece):
        res = extract_instances(_draw([kept], width=8))
        assert res.ok and len(res.instances) == 1
        assert np.median(_dist_to_curve(res.instances[0].points, kept)) < 1.5
    # In a small view read as it is (a close-up's crop), the same length across it is most of the view: kept.
    across = line((0, 30), (70, 0))
    res = extract_instances(_draw([across], width=8, shape=(150, 200)), params=DloParams(reference_side_px=0))
    assert res.ok and len(res.instances) == 1


def test_an_edge_between_two_surfaces_is_not_a_cable():
    """The mask holds a cable and a thin band on a step edge (a sheet of paper ending): with the image, the
    instance stage keeps only what differs from the surface on both sides."""
    rgb = np.full((480, 640, 3), 200, np.uint8)
    rgb[300:] = 90  # a darker surface below row 300
    cable = _curve("arc")
    rgb[_draw([cable]) > 0] = (30, 60, 200)  # square-cut, as the mask's ends
    rgb[298:304, 40:260] = 140  # the edge's blurred transition, where a segmenter fires
    band = np.stack([np.linspace(40, 260, 200), np.full(200, 300.5)], axis=1)
    m = _draw([cable, band], width=6)
    without_image = extract_instances(m)
    with_image = extract_instances(m, rgb)
    assert len(without_image.instances) == 2
    assert with_image.ok and len(with_image.instances) == 1
    assert _dist_to_curve(with_image.instances[0].points, cable).max() < 3.0



def test_a_dark_seam_between_two_surfaces_is_not_a_cable_a_straight_cable_on_one_surface_is():
    """A board's edge on the plate under it: a dark straight line that differs from both sides (so the
    contrast check passes it), with a different surface on each side. The same dark line on one surface is a
    taut cable and stays."""
    rgb = np.full((480, 640, 3), 210, np.uint8)
    rgb[330:] = (120, 90, 60)  # a copper-coloured plate below row 330
    cv2.line(rgb, (60, 330), (580, 330), (40, 40, 40), 4, cv2.LINE_AA)  # the board's dark edge
    cv2.line(rgb, (60, 150), (580, 150), (40, 40, 40), 4, cv2.LINE_AA)  # a taut cable on the board
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (60, 330), (580, 330), 255, 6)
    cv2.line(m, (60, 150), (580, 150), 255, 6)
    r = extract_instances(m, rgb)
    assert r.ok and len(r.instances) == 1
    assert abs(float(np.median(r.instances[0].points[:, 1])) - 150) < 2
    assert len(extract_instances(m, rgb, DloParams(seam_max_alike=0.0)).instances) == 2  # the check off
    assert len(extract_instances(m, rgb, DloParams(min_contrast_support=0.0)).instances) == 1  # on by itself

def test_perceive_dlo_reports_the_mask_of_the_accepted_cables():
    from perception.dlo import perceive_dlo

    rgb = np.full((480, 640, 3), 220, np.uint8)
    cable = _curve("s")
    cv2.polylines(rgb, [np.round(cable).astype(np.int32).reshape(-1, 1, 2)], False, (200, 40, 30), 9, cv2.LINE_AA)
    rgb[2:6, 30:600] = 60  # a dark strip hugging the frame: segmented, rejected as a border artefact
    res = perceive_dlo(rgb, method="classical")
    assert res.ok and len(res.instances) == 1
    assert res.mask[:10].sum() == 0 and (res.mask > 0).sum() > 0.8 * 9 * 560


def test_perceive_dlo_reports_the_fine_mask_and_centres_on_it():
    # The classical segmenter's fine mask (borders at the photo's resolution) is the mask reported, and the
    # centreline is centred between its edges; the cable itself is found on the coarser mask.
    from perception.dlo import perceive_dlo, support_mask
    from perception.segment import segment_classical

    rgb, truth, line = thin_wire_scene(3.0)
    seg = segment_classical(rgb)
    res = perceive_dlo(rgb, method="classical")
    assert res.ok and len(res.instances) == 1
    assert np.array_equal(res.mask, seg.fine_mask & support_mask(res.instances, truth.shape))
    errors = []
    for fine in (None, seg.fine_mask):
        r = extract_instances(seg.mask, rgb, fine_mask=fine)
        d, beyond = point_to_polyline(r.instances[0].points, line)
        errors.append(float(d[~beyond].mean()))
    assert errors[1] < 0.08 and errors[1] < errors[0]  # measured: 0.05 against 0.12 px
    assert np.allclose(res.instances[0].points, r.instances[0].points)


@pytest.mark.parametrize("angle", [0.0, 30.0, 45.0])
@pytest.mark.parametrize("width", [3, 4, 7])
def test_the_radius_is_half_the_width_between_the_masks_edges(width, angle):
    # A straight band `width` px wide (drawn 8× finer, so its edges fall between px): the radius is read between
    # its two edges, not off the distance transform, which reads (width + 1) / 2 at the middle of an odd band.
    fine = np.zeros((480 * 8, 640 * 8), np.uint8)
    d = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    a, b = ([320.0, 240.3] + s * 200 * d for s in (-1, 1))
    cv2.line(fine, tuple(np.round((a * 8 + 3.5) * 16).astype(int)), tuple(np.round((b * 8 + 3.5) * 16).astype(int)),
             255, width * 8, cv2.LINE_8, 4)
    m = cv2.resize(fine, (640, 480), interpolation=cv2.INTER_AREA) > 127
    res = extract_instances(m)
    assert res.ok and len(res.instances) == 1
    assert res.instances[0].radius_px == pytest.approx(width / 2, abs=0.15)  # measured: within 0.14 px


def test_perceive_dlo_reads_a_thin_wires_radius_on_the_fine_mask():
    # The sim cell's 3 px wire: its radius between the fine mask's edges (the coarse mask's distance transform
    # gave 2.0 for the true 1.5).
    from perception.dlo import perceive_dlo

    rgb, _, _ = thin_wire_scene(3.0)
    res = perceive_dlo(rgb, method="classical")
    assert res.ok and len(res.instances) == 1
    assert res.instances[0].radius_px == pytest.approx(1.5, abs=0.35)  # measured: 1.80


def _tapered_cable_scene(k: int) -> np.ndarray:
    """A blue cable 4 → 14 px wide along an S on a pale board, 640k × 480k px (its px sizes ×k)."""
    img = np.full((480 * k, 640 * k, 3), (225, 222, 215), np.uint8)
    t = np.linspace(0, 1, 400)
    c = np.stack([60 + 520 * t, 240 + 120 * np.sin(2 * np.pi * t)], 1) * k
    d = np.gradient(c, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1, keepdims=True)
    w = (4 + 10 * t)[:, None] * k
    poly = np.concatenate([c + n * w / 2, (c - n * w / 2)[::-1]])
    cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32).reshape(-1, 1, 2)], (40, 60, 170), cv2.LINE_AA, 4)
    return img


def test_auto_judges_a_big_photo_as_its_640_view():
    # Auto keeps the classical result where its cables explain its foreground, read in a band a radius + 3 px
    # of the reference view wide. A cable whose width varies (its radius is the median) is explained as well in
    # a 1920×1440 photo as in the 640×480 one; with a margin of 3 px of the big photo's own px its wide end
    # stuck out of the band (0.955 explained against 1.0, with the distance transform's radius), and the
    # network ran.
    from perception.dlo import perceive_dlo
    from perception.types import SegmentationResult

    calls = []

    def network(rgb):
        calls.append(rgb.shape)
        return SegmentationResult(ok=True, mask=np.zeros(rgb.shape[:2], np.uint8), method="learned")

    for k in (1, 3):
        res = perceive_dlo(_tapered_cable_scene(k), segmenter=network, method="auto", auto_min_explained=0.99)
        assert res.ok and res.segmenter == "classical" and len(res.instances) == 1
    assert calls == []


def test_a_fine_mask_of_another_size_is_a_failure_with_a_reason():
    m = _draw([_curve("s")], width=8)
    res = extract_instances(m, fine_mask=m[::2, ::2])
    assert not res.ok and "fine mask" in res.reason and "320×240" in res.reason


def test_centreline_is_centred_between_the_mask_edges_to_a_fraction_of_a_pixel():
    """A band whose centre lies between pixel rows/columns: the skeleton sits on the grid, the re-centred spline
    on the band's true centre (what multi-view 3D and the tip corrections need)."""
    arc = _curve("arc", n=4000) + [0.37, 0.29]  # dense: distances to its vertices are distances to the curve
    m = _draw([arc], width=8)
    errs = {}
    for sub in (False, True):
        res = extract_instances(m, params=DloParams(subpixel=sub))
        assert res.ok and len(res.instances) == 1
        pts = res.instances[0].points[3:-3]  # the ends are re-grown along the tangent, not centred
        errs[sub] = float(np.mean(_dist_to_curve(pts, arc)))
    assert errs[True] < 0.15 and errs[True] < 0.5 * errs[False]  # measured: 0.07 vs 0.32 px (0.18 with FITPACK's
    # smoothing spline, which the least-squares fit with knots every 12 px replaced)


def test_centre_on_mask_moves_points_onto_a_straight_bands_axis():
    from perception.dlo import centre_on_mask

    m = np.zeros((100, 200), np.uint8)
    cv2.fillPoly(m, [np.round(np.array([[10, 46.3], [190, 46.3], [190, 54.3], [10, 54.3]]) * 16).astype(np.int32)],
                 1, cv2.LINE_8, 4)
    pts = np.stack([np.linspace(30, 170, 15), np.full(15, 49.0)], axis=1)
    out = centre_on_mask(pts, np.tile([1.0, 0.0], (15, 1)), m > 0, radius=4.0)
    rows = np.nonzero(m[:, 100])[0]
    axis = (rows[0] + rows[-1]) / 2.0  # the rasterised band's axis (a binary mask of a level band is whole rows)
    assert abs(axis - 49.0) >= 1.0
    assert np.allclose(out[1:-1, 1], axis, atol=0.05) and np.allclose(out[:, 0], pts[:, 0])
    assert out[0, 1] == 49.0 and out[-1, 1] == 49.0  # the ends keep their place
    off = pts + [0, 40]  # off the band: nothing to centre on
    assert np.array_equal(centre_on_mask(off, np.tile([1.0, 0.0], (15, 1)), m > 0, radius=4.0), off)


def test_centre_on_mask_centres_several_cables_of_different_widths_in_one_call():
    from perception.dlo import centre_on_mask

    m = np.zeros((120, 200), np.uint8)
    cv2.fillPoly(m, [np.round(np.array([[10, 20.3], [190, 20.3], [190, 26.3], [10, 26.3]]) * 16).astype(np.int32)],
                 255, cv2.LINE_8, 4)  # 6 px wide
    cv2.fillPoly(m, [np.round(np.array([[10, 70.6], [190, 70.6], [190, 82.6], [10, 82.6]]) * 16).astype(np.int32)],
                 255, cv2.LINE_8, 4)  # 12 px wide
    axes = [(lambda r: (r[0] + r[-1]) / 2.0)(np.nonzero(m[lo:hi, 100])[0] + lo) for lo, hi in ((0, 50), (50, 120))]
    xs = np.linspace(30, 170, 10)
    pts = np.concatenate([np.stack([xs, np.full(10, 22.0)], 1), np.stack([xs, np.full(10, 78.5)], 1)])
    radius = np.r_[np.full(10, 3.0), np.full(10, 6.0)]
    keep = np.zeros(20, bool)
    keep[[0, 9, 10, 19]] = True
    out = centre_on_mask(pts, np.tile([1.0, 0.0], (20, 1)), m, radius, keep=keep)
    inner = ~keep
    assert np.allclose(out[:10][inner[:10], 1], axes[0], atol=0.05)
    assert np.allclose(out[10:][inner[10:], 1], axes[1], atol=0.05)
    assert np.array_equal(out[keep], pts[keep])
    # With the thin cable's radius for all points, the wide band's far edge is out of reach: left in place.
    out_thin = centre_on_mask(pts, np.tile([1.0, 0.0], (20, 1)), m, 3.0, keep=keep)
    assert np.array_equal(out_thin[10:], pts[10:])


@pytest.mark.parametrize("knot_px", [12.0, 1.0])  # 1 px: knots closer than the points, some blocks singular
def test_batched_spline_fit_equals_the_fit_of_each_path(knot_px):
    from scipy.interpolate import splev

    from perception.curves import fit_spline, fit_splines

    rng = np.random.default_rng(3)
    lines = []
    for _ in range(40):
        n = int(rng.integers(2, 200))
        heading = np.cumsum(rng.normal(0, 0.1, n))
        steps = rng.uniform(0.3, 6, n)[:, None]
        lines.append(np.cumsum(np.stack([np.cos(heading), np.sin(heading)], 1) * steps, 0) + rng.normal(0, 0.3, (n, 2)))
    lines += [np.zeros((3, 2)), np.ones((1, 2)), np.array([[0.0, 0], [5, 0], [5, 0], [5, 0], [5, 0]])]
    batched = fit_splines(lines, 4.0, knot_px)
    assert len(batched) == len(lines)
    with_nan = lines[0].copy()
    with_nan[len(with_nan) // 2] = np.nan
    out, _, length = fit_splines([with_nan], 4.0, knot_px)[0]
    assert np.isfinite(out).all() and length > 0
    u = np.linspace(0, 1, 9)
    for line, (out, tck, length) in zip(lines, batched):
        ref_out, ref_tck, ref_length = fit_spline(line, 4.0, knot_px)
        assert out.shape == ref_out.shape
        np.testing.assert_allclose(out, ref_out, atol=1e-8)
        assert length == pytest.approx(ref_length, abs=1e-8)
        assert (tck is None) == (ref_tck is None)
        if tck is not None:
            np.testing.assert_allclose(np.array(splev(u, tck)), np.array(splev(u, ref_tck)), atol=1e-8)


@pytest.mark.parametrize("knot_px", [12.0, 3.0, 1.0])
def test_the_spline_stays_on_its_points_whatever_the_knot_spacing(knot_px):
    # Points 2.5–3 px apart (a walked end, or a path of a small image, whose knots are scaled down to 3 px):
    # with a knot for every point the least-squares system is near singular, and it once put points 10⁵ px away.
    from perception.curves import fit_spline, fit_splines

    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(2.5, 3.1, 51))
    arc = np.stack([60 + 50 * np.cos(t / 50), 60 + 50 * np.sin(t / 50)], axis=1) + rng.normal(0, 0.3, (51, 2))
    for out, tck, length in (fit_spline(arc, 4.0, knot_px), fit_splines([arc], 4.0, knot_px)[0]):
        assert np.isfinite(out).all()
        assert point_to_polyline(out, arc)[0].max() < 1.0
        assert length == pytest.approx(t[-1] - t[0], rel=0.05)


def test_a_3d_curve_is_resampled_along_its_arc_length():
    # The polyline resampling works in any dimension: a 3D helix (m) every 1 mm, its ends kept.
    from perception.curves import resample_polyline

    t = np.linspace(0, 4 * np.pi, 37)  # coarse vertices, 7 mm apart
    helix = np.stack([0.02 * np.cos(t), 0.02 * np.sin(t), 0.005 * t], axis=1)
    out = resample_polyline(helix, 0.001)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert out.shape[1] == 3 and np.allclose(out[[0, -1]], helix[[0, -1]])
    assert steps.max() <= 0.001 + 1e-12 and steps.min() > 0.0009
    assert point_to_polyline(out[:, :2], helix[:, :2])[0].max() < 1e-9  # on the polyline (seen from above)


@pytest.mark.parametrize("n_strokes", [0, 150])
def test_a_small_photo_gives_its_cables_inside_its_frame(n_strokes):
    # 160×120: the stage's lengths scale down to a quarter, the knots to 3 px; its splines once left the frame.
    from perception.dlo import perceive_dlo

    whole = sorted(i.length_px for i in perceive_dlo(table_scene(0), method="classical").instances)
    small = perceive_dlo(cv2.resize(table_scene(n_strokes), (160, 120), interpolation=cv2.INTER_AREA),
                         method="classical")
    assert small.ok and len(small.instances) == 2
    for inst in small.instances:
        assert (inst.points >= -1).all() and (inst.points <= [160, 120]).all()
    assert sorted(i.length_px for i in small.instances) == pytest.approx([w / 4 for w in whole], rel=0.05)


def test_a_cable_cut_in_two_by_one_lying_across_it_stays_one_cable():
    # What a segmenter that sees the top cable gives: the cable beneath (7 px wide) stops 16 px short of it on
    # both sides. Its ends are ~50 px apart, beyond the reach of an open gap for this width (5 radii + 6 px),
    # but only the 32 px beside the top cable are empty.
    mask = np.zeros((480, 640), np.uint8)
    cv2.line(mask, (50, 240), (287, 240), 255, 7)
    cv2.line(mask, (333, 240), (600, 240), 255, 7)
    open_gap = mask.copy()
    cv2.line(mask, (310, 40), (310, 440), 255, 13)
    r = extract_instances(mask)
    assert r.ok and len(r.instances) == 2
    horizontal = max(r.instances, key=lambda i: np.ptp(i.points[:, 0]))
    assert np.ptp(horizontal.points[:, 0]) > 520
    # The same gap with nothing across it is too wide to bridge: two pieces.
    r2 = extract_instances(open_gap)
    assert r2.ok and len(r2.instances) == 2
    assert max(np.ptp(i.points[:, 0]) for i in r2.instances) < 300


@pytest.mark.parametrize("thickness", [5, 6, 10])  # bands 7, 7 and 11 px wide: skeletonised at half resolution
def test_a_band_an_odd_number_of_pixels_wide_is_centred(thickness):
    # At half resolution such a band is an even number of pixels wide and its skeleton takes one of the two
    # middle rows: 1.5 px off at full resolution, with the distance transform 1.5 px short there.
    for horizontal in (True, False):
        m = np.zeros((480, 640), np.uint8)
        if horizontal:
            cv2.line(m, (60, 150), (580, 150), 255, thickness)
        else:
            cv2.line(m, (150, 40), (150, 440), 255, thickness)
        inst = extract_instances(m).instances[0]
        along, across = (0, 1) if horizontal else (1, 0)
        mid = inst.points[(inst.points[:, along] > 200) & (inst.points[:, along] < 400)]
        assert np.abs(mid[:, across] - 150).max() < 0.2
        width = np.count_nonzero(m[:, 300] if horizontal else m[240])
        assert inst.radius_px >= width / 2


def test_a_gap_in_an_odd_width_band_is_measured_against_its_true_radius():
    # A band 7 px wide (skeletonised at half resolution) with a 20 px gap: bridged within 5 radii + 6 px of its
    # true radius. The distance transform at the off-centre skeleton reads 1.5 px short, and against that
    # reading not even a 14 px gap was bridged in such a band.
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (60, 240), (300, 240), 255, 6)
    cv2.line(m, (320, 240), (580, 240), 255, 6)
    assert np.count_nonzero(m[:, 200]) == 7
    r = extract_instances(m)
    assert r.ok and len(r.instances) == 1 and r.instances[0].length_px > 500


def test_the_length_thresholds_scale_with_the_image():
    # The same view at twice the resolution: a 100 px stub there is the 50 px stub of a 640×480 image, too
    # short to be a cable in both (the minimum, 60 px at 640, is 120 px at 1280).
    m = np.zeros((960, 1280), np.uint8)
    cv2.line(m, (100, 300), (1100, 300), 255, 10)  # a cable
    cv2.line(m, (300, 700), (400, 700), 255, 10)  # a stub
    assert len(extract_instances(m).instances) == 1
    assert len(extract_instances(cv2.resize(m, (640, 480), interpolation=cv2.INTER_AREA)).instances) == 1
    assert len(extract_instances(m, params=DloParams(reference_side_px=0)).instances) == 2  # lengths as given


def test_a_mask_larger_than_the_reference_view_is_read_at_that_size_and_mapped_back():
    # Two crossing cables drawn on a 1920×1440 mask (a 640×480 view at 3×, 27 px wide) with pin holes 6 px
    # across (2 px in the reference view, where they are filled). The stage works at 640×480 and reports
    # points, radius, length and spline in the big mask's px, centred on the true curves to the reference view's
    # precision (1 px there, 3 px here).
    s = 3.0
    curves = [(_curve(k) + 0.5) * s - 0.5 for k in ("diag1", "s")]
    m = _draw(curves, width=9 * s, shape=(1440, 1920))
    rng = np.random.default_rng(1)
    for c in curves:
        for x, y in np.round(c[::25] + rng.normal(0, 5, (len(c[::25]), 2))).astype(int):
            m[y - 3:y + 3, x - 3:x + 3] = 0
    res = extract_instances(m)
    assert res.ok and len(res.instances) == 2
    for inst in res.instances:
        err = min(_dist_to_curve(inst.points, c).mean() for c in curves)
        assert err < 1.0 * s
        assert inst.radius_px == pytest.approx(4.5 * s, abs=1.0 * s)
        assert inst.length_px == pytest.approx(np.linalg.norm(np.diff(inst.points, axis=0), axis=1).sum(), rel=0.02)
        assert np.abs(inst.sample(np.linspace(0, 1, len(inst.points))) - inst.points).max() < 0.5 * s
    ends = np.concatenate([i.endpoints for i in res.instances])
    true_ends = np.concatenate([c[[0, -1]] for c in curves])
    assert _dist_to_curve(true_ends, ends).max() < 3.0 * s
    # The reference view itself gives the same cables, a third the size.
    small = extract_instances(_draw([_curve(k) for k in ("diag1", "s")]))
    assert sorted(i.length_px for i in small.instances) == pytest.approx(
        sorted(i.length_px / s for i in res.instances), rel=0.01)
    for rgb in ("photo.png", np.zeros((48, 64, 3), np.uint8), np.zeros((1440, 1920, 3), np.float32)):
        assert len(extract_instances(m, rgb).instances) == 2  # an image that cannot be used is left out
    # Read at full size, each hole is a loop in the skeleton; with the merge rule of short bridges alone
    # (bridge_factor 0) the cables come apart there.
    full_size = DloParams(reference_side_px=0, min_length_px=60 * s, seam_min_length_px=160 * s, knot_spacing_px=12 * s,
                          bridge_factor=0.0)
    assert len(extract_instances(m, params=full_size).instances) > 2


def test_auto_keeps_the_classical_result_on_a_plain_surface_and_hands_a_grained_one_to_the_network():
    from perception.dlo import perceive_dlo
    from perception.types import SegmentationResult

    plain = table_scene(0)
    auto, classical = perceive_dlo(plain, method="auto"), perceive_dlo(plain, method="classical")
    assert auto.segmenter == classical.segmenter == "classical" and len(auto.instances) == 2
    assert all(np.array_equal(a.points, c.points) for a, c in zip(auto.instances, classical.instances))

    # With grain the classical mask is mostly strokes the instance stage rejects: the network's result instead.
    grained = table_scene(150)
    auto, learned = perceive_dlo(grained, method="auto"), perceive_dlo(grained, method="learned")
    assert auto.segmenter == learned.segmenter == "learned"
    assert [len(i.points) for i in auto.instances] == [len(i.points) for i in learned.instances]

    # A network that finds nothing leaves the classical result standing; a bad image is classical's failure.
    def finds_nothing(rgb):
        return SegmentationResult(ok=True, mask=np.zeros(rgb.shape[:2], np.uint8), method="learned")

    kept = perceive_dlo(grained, segmenter=finds_nothing, method="auto")
    assert kept.ok and kept.segmenter == "classical" and len(kept.instances) > 0
    blank = perceive_dlo(np.full((480, 640, 3), 255, np.uint8), method="auto")
    assert not blank.ok and "blank" in blank.reason and blank.segmenter == "classical"


def test_cables_wider_than_the_segmenters_are_made_for_are_read_at_their_width():
    from perception.dlo import perceive_dlo

    rgb, curves = thick_scene(36)
    # As it is, the classical segmenter cuts 36 px bands away as blobs (wider than any cable it expects).
    plain = perceive_dlo(rgb, method="classical")
    assert not any(inst.length_px > 400 for inst in plain.instances)
    for method in ("classical", "learned", "auto"):
        res = perceive_dlo(rgb, method=method, cable_width_px=36)
        assert res.ok and len(res.instances) == 2, method
        assert res.mask.shape == rgb.shape[:2]
        for inst in res.instances:  # in the photo's own px
            assert inst.radius_px == pytest.approx(18, abs=3.5)
            assert min(_dist_to_curve(inst.points, c).mean() for c in curves) < 3.0
            assert inst.length_px > 500
            assert np.abs(inst.sample(len(inst.points)) - inst.points).max() < 1.0
    # Cables no wider than the reference view's: the image as it is; a width that is no width: a failure.
    grained = table_scene(150)
    same, as_is = perceive_dlo(grained, method="classical", cable_width_px=9), perceive_dlo(grained, method="classical")
    assert [i.length_px for i in same.instances] == [i.length_px for i in as_is.instances]
    for bad in (0.0, -3.0, float("nan")):
        res = perceive_dlo(rgb, method="classical", cable_width_px=bad)
        assert not res.ok and "cable width" in res.reason
    assert not perceive_dlo(None, method="classical", cable_width_px=36).ok


def _table_cables_mask(x_end: float = 580.0, t_end: float = 1.0) -> np.ndarray:
    """The mask of `table_scene`'s two cables, from x = 60 to `x_end` (and on past their ends, `table_curves`)."""
    mask = np.zeros((480, 640), np.uint8)
    for pts in table_curves(t_end):
        pts = pts[pts[:, 0] <= x_end]
        cv2.polylines(mask, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], False, 255, 9)
    return mask


def test_loose_ends_count_the_ends_inside_the_view_per_px_of_cable():
    from perception.dlo import loose_ends_per_px

    whole = extract_instances(_draw([_curve("diag1")])).instances
    length = sum(i.length_px for i in whole)
    assert loose_ends_per_px(whole, (480, 640)) == pytest.approx(2 / length)
    cut = _draw([_curve("diag1")])
    cut[:, 300:330] = 0
    pieces = extract_instances(cut).instances
    assert len(pieces) == 2
    assert loose_ends_per_px(pieces, (480, 640)) == pytest.approx(4 / sum(i.length_px for i in pieces))
    across = np.zeros((480, 640), np.uint8)
    across[236:245, :] = 255  # from frame to frame: no loose end
    assert loose_ends_per_px(extract_instances(across).instances, (480, 640)) == 0.0
    assert loose_ends_per_px([], (480, 640)) == float("inf")


def test_auto_keeps_the_result_with_fewer_loose_ends_per_px():
    from perception.dlo import perceive_dlo
    from perception.types import SegmentationResult

    def returns(mask):
        return lambda rgb: SegmentationResult(ok=True, mask=mask, method="learned")

    # Compared on every image (auto_min_explained above 1): on a plain table the classical result has the two
    # whole cables; a network that sees only their left halves loses, one that sees them whole ties and loses.
    plain = table_scene(0)
    for mask in (_table_cables_mask(320.0), _table_cables_mask()):
        kept = perceive_dlo(plain, segmenter=returns(mask), method="auto", auto_min_explained=1.01)
        assert kept.segmenter == "classical" and len(kept.instances) == 2
    # A network that sees the same two cables 2 % longer (its mask runs on 10 px past their ends) has fewer
    # loose ends per px by that much: a tie within auto_tie, which the classical result wins.
    longer = _table_cables_mask(x_end=640.0, t_end=1.02)
    kept = perceive_dlo(plain, segmenter=returns(longer), method="auto", auto_min_explained=1.01)
    assert kept.segmenter == "classical"
    assert perceive_dlo(plain, segmenter=returns(longer), method="auto", auto_min_explained=1.01,
                        auto_tie=0.0).segmenter == "learned"
    # On grain the classical result adds pieces of it (ends all over the view): the whole cables win.
    grained = table_scene(150)
    classical = perceive_dlo(grained, method="classical")
    assert len(classical.instances) > 2
    kept = perceive_dlo(grained, segmenter=returns(_table_cables_mask()), method="auto")
    assert kept.segmenter == "learned" and len(kept.instances) == 2
    # … and so do their left halves, which still leave fewer loose ends per px than the grain does.
    kept = perceive_dlo(grained, segmenter=returns(_table_cables_mask(320.0)), method="auto")
    assert kept.segmenter == "learned" and len(kept.instances) == 2


def test_a_path_end_reads_its_radius_where_the_path_lies_on_the_mask():
    # A path 40 px along a 9 px band, then 100 px across bare background (a bridge or a walk): its ends carry
    # the band's radius, as its instance does, not the 0 of the larger part off the mask.
    from perception._path_joins import path_ends

    m = np.zeros((200, 300), np.uint8)
    cv2.line(m, (20, 100), (60, 100), 255, 9)
    dt = cv2.distanceTransform(m, cv2.DIST_L2, 3)
    path = np.stack([np.arange(20, 161, dtype=float), np.full(141, 100.0)], 1)
    _, _, radii = path_ends([path], dt)
    assert 4.0 <= radii[0] <= 6.0  # (the distance transform at the centre of a 9 px band: 5.7)


def test_loading_the_shipped_network_is_not_counted_in_an_images_time(monkeypatch):
    # The first photo that needs the network pays for loading it (once per process); its elapsed_ms is its own
    # processing. A load that takes 0.5 s (slowed here on purpose) does not show in the timings.
    import perception.segment as segment_module
    from perception.dlo import perceive_dlo

    real = segment_module.default_segmenter()

    def slow_load():
        time.sleep(0.5)
        return real

    monkeypatch.setattr(segment_module, "default_segmenter", slow_load)
    res = perceive_dlo(table_scene(0), method="learned")
    assert res.ok and res.elapsed_ms["total"] < 400
    res = perceive_dlo(thick_scene(36)[0], method="learned", cable_width_px=36)  # read at another size
    assert res.ok and res.elapsed_ms["total"] < 400


def test_loading_the_compiled_loops_is_not_counted_in_an_images_time(monkeypatch):
    # The first image of a process loads the instance stage's compiled loops (perception._kernels, ≈ 0.3 s);
    # a load slowed to 0.5 s here does not show in its timings, through extract_instances or perceive_dlo.
    import perception.dlo as dlo_module
    from perception.dlo import perceive_dlo

    real = dlo_module.warm_up
    loaded = []

    def slow_warm_up():  # once per process, as the real one
        if not loaded:
            time.sleep(0.5)
            loaded.append(real())

    monkeypatch.setattr(dlo_module, "warm_up", slow_warm_up)
    res = perceive_dlo(table_scene(0), method="classical")
    assert loaded and res.ok and res.elapsed_ms["instances"] < 300 and res.elapsed_ms["total"] < 400
    loaded.clear()
    assert extract_instances(_draw([_curve("arc")])).elapsed_ms["instances"] < 300 and loaded


def test_glossy_cables_on_a_white_table_are_kept():
    # Two 12 px cables whose specular highlight, a white streak 3 px wide along their middle, is the colour of
    # the white table they lie on: the contrast check reads the colour beside the highlight, not only on it
    # (it dropped both cables before).
    from perception.dlo import perceive_dlo

    t = np.linspace(0, 1, 300)
    img = np.full((480, 640, 3), (235, 235, 230), np.uint8)
    for c, colour in ((np.stack([40 + 560 * t, 240 + 150 * np.sin(4 * t)], 1), (150, 20, 20)),
                      (np.stack([320 + 200 * np.sin(3 * t), 20 + 440 * t], 1), (20, 40, 140))):
        cv2.polylines(img, [np.round(c * 16).astype(np.int32).reshape(-1, 1, 2)], False, colour, 12, cv2.LINE_AA, 4)
        streak = np.round((c + [0, -1.8]) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [streak], False, (250, 250, 250), 3, cv2.LINE_AA, 4)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    for method in ("classical", "learned"):
        res = perceive_dlo(img, method=method)
        assert res.ok and len(res.instances) == 2, (method, res.reason)


def _photo_of(curve: np.ndarray, width: float, seed: int = 0, shadow: bool = False, mottle: float = 60.0) -> np.ndarray:
    """An RGB photo of a thin cable along `curve`: anti-aliased, on a surface mottled by ±`mottle` (1 σ),
    blurred, noisy."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    surface = cv2.GaussianBlur(rng.normal(0, 1, (h, w, 3)).astype(np.float32), (0, 0), 6)
    img = np.float32([150, 140, 120]) + mottle * surface / surface.std()
    d = np.gradient(curve, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1, keepdims=True)

    def band(a, b):
        alpha = np.zeros((h, w), np.float32)
        outline = np.concatenate([curve + n * a, (curve + n * b)[::-1]])
        cv2.fillPoly(alpha, [np.round(outline * 16).astype(np.int32).reshape(-1, 1, 2)], 1.0, cv2.LINE_AA, 4)
        return alpha[..., None]

    if shadow:  # a soft shadow along one side (light from the other)
        img *= 1 - 0.5 * band(width / 2, width / 2 + 4)
    a = band(-width / 2, width / 2)
    img = img * (1 - a) + np.float32([40, 60, 200]) * a
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 4, (h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def test_centre_on_image_puts_a_wandering_centreline_on_the_cables_axis():
    """A centreline off the cable by a smooth ±0.6 px (as a segmenter's mask leaves it) is moved onto the
    cable's axis in the photo; what 3D shape from several views needs (0.5 px is 2–3 mm of depth)."""
    from perception.curves import fit_spline
    from perception.dlo import centre_on_image
    from perception.types import CableInstance

    truth = _curve("s", n=4000)
    photo = _photo_of(truth, width=4.5)
    coarse = truth[::20]
    t = np.gradient(coarse, axis=0)
    nrm = np.stack([-t[:, 1], t[:, 0]], 1) / np.linalg.norm(t, axis=1, keepdims=True)
    wander = 0.6 * np.sin(np.linspace(0, 5 * np.pi, len(coarse)))
    pts, tck, length = fit_spline(coarse + wander[:, None] * nrm, 4.0, 12.0)
    inst = CableInstance(points=pts, radius_px=2.25, tck=tck, length_px=length)
    before = float(np.sqrt(np.mean(_dist_to_curve(inst.points, truth) ** 2)))
    out = centre_on_image(inst, photo)
    after = float(np.sqrt(np.mean(_dist_to_curve(out.points, truth) ** 2)))
    assert before > 0.4
    assert after < 0.25 and after < 0.5 * before  # measured: 0.43 → 0.19 px
    assert out.tck is not None and abs(out.length_px - inst.length_px) < 3.0
    assert np.linalg.norm(out.points[0] - inst.points[0]) < 2.0  # the ends stay where they were along it
    # A mono camera's photo (on a calmer surface: in grey the cable stands out by 70 levels, not by its hue).
    grey = centre_on_image(inst, cv2.cvtColor(_photo_of(truth, width=4.5, mottle=15.0), cv2.COLOR_RGB2GRAY))
    assert float(np.sqrt(np.mean(_dist_to_curve(grey.points, truth) ** 2))) < 0.25  # measured 0.12 px


def test_trim_at_frame_cuts_only_the_ends_that_lie_at_the_frame():
    from perception.curves import fit_spline
    from perception.dlo import trim_at_frame
    from perception.types import CableInstance

    t = np.linspace(0, 1, 300)
    line = np.stack([100 + 400 * t, 479.0 - 300 * t], axis=1)  # from the bottom edge into the view
    pts, tck, length = fit_spline(line, 4.0, 12.0)
    inst = CableInstance(points=pts, radius_px=2.0, tck=tck, length_px=length)
    out = trim_at_frame(inst, (480, 640), 8.0)
    assert abs(out.length_px - (length - 8.0)) < 1.5
    assert np.linalg.norm(out.points[0] - inst.points[0]) == pytest.approx(8.0, abs=1.5)  # the frame end
    assert np.linalg.norm(out.points[-1] - inst.points[-1]) < 0.1  # the end inside the view stays
    inside = CableInstance(points=pts - [0, 60], radius_px=2.0, tck=None, length_px=length)
    assert trim_at_frame(inside, (480, 640), 8.0) is inside  # no end at the frame: as it is
    assert trim_at_frame(inst, (480, 640), 0.0) is inst


def test_centre_on_image_moves_a_point_by_at_most_its_reach():
    """Where the surround is lopsided (a shadow along one side) or there is no cable at all, the centreline
    moves by no more than `reach_px`."""
    from perception.dlo import centre_on_image, extract_instances

    truth = _curve("arc", n=4000)
    photo = _photo_of(truth, width=4.5, shadow=True)
    inst = extract_instances(_draw([truth], width=5)).instances[0]
    out = centre_on_image(inst, photo, reach_px=1.0)
    moved = _dist_to_curve(out.points[2:-2], inst.sample(2000))
    assert moved.max() < 1.0 + 0.25 + 0.1  # the reach, a quarter-pixel sample's sub-step, the refit
    assert np.sqrt(np.mean(_dist_to_curve(out.points[2:-2], truth) ** 2)) < 0.6  # the shadow's pull, bounded
    blank = np.full_like(photo, 128)  # nothing to centre on: an even surface
    flat = centre_on_image(inst, blank)
    assert _dist_to_curve(flat.points, inst.sample(2000)).max() < 0.2
