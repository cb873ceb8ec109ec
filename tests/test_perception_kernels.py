"""The compiled pixel loops of the skeleton graph, on drawn cases with known answers and against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception._kernels import fill_small_holes, skeleton_segments


def _holes_by_opencv(m: np.ndarray, max_area: int) -> np.ndarray:
    """The same rule by OpenCV's labelling: 4-connected background of ≤ max_area px, off the border."""
    n, labels = cv2.connectedComponents((~m).astype(np.uint8), connectivity=4)
    small = np.bincount(labels.ravel(), minlength=n) <= max_area
    small[0] = False
    for edge in (labels[0], labels[-1], labels[:, 0], labels[:, -1]):
        small[edge] = False
    return m | small[labels]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("max_area", [1, 4, 12])
def test_small_holes_are_filled_as_opencvs_labelling_says(seed, max_area):
    rng = np.random.default_rng(seed)
    m = rng.random((60, 80)) < 0.55 + 0.07 * (seed % 4)  # every size of hole, some at the border
    out = fill_small_holes(m, max_area)
    np.testing.assert_array_equal(out, _holes_by_opencv(m, max_area))
    assert (out & ~m).any() and (~out).any()  # something was filled, something left open
    assert not np.shares_memory(out, m)


def test_a_hole_one_px_too_big_or_at_the_border_stays_open():
    m = np.zeros((20, 30), bool)
    cv2.rectangle(m.view(np.uint8), (2, 2), (9, 9), 1, 1)  # a ring around a 6×6 hole (36 px)
    m[0:4, 20:24] = True
    m[0, 21:23] = False  # a notch open to the border
    out = fill_small_holes(m, 36)
    assert out[3:9, 3:9].all() and not out[0, 21:23].any()
    assert not fill_small_holes(m, 35)[3:9, 3:9].any()


def _line_skeleton(pts: list[tuple[int, int]], shape=(40, 40)) -> np.ndarray:
    s = np.zeros(shape, np.uint8)
    cv2.polylines(s, [np.array(pts, np.int32).reshape(-1, 1, 2)], False, 1, 1, cv2.LINE_8)
    return s.astype(bool)


def test_a_line_is_one_segment_from_its_end_of_smaller_id_with_free_ends():
    skel = _line_skeleton([(30, 5), (5, 30)])  # (x, y): from top right to bottom left
    ys, xs, order, bounds, cluster, end_a, end_b, n_clusters = skeleton_segments(skel)
    assert list(bounds) == [0, len(ys)] and n_clusters == 0 and (cluster < 0).all()
    assert (ys[order[0]], xs[order[0]]) == (5, 30) and (ys[order[-1]], xs[order[-1]]) == (30, 5)
    steps = np.abs(np.diff(np.stack([ys[order], xs[order]], 1), axis=0)).max(axis=1)
    assert (steps == 1).all()  # each pixel next to the one before
    assert list(end_a) == [-1] and list(end_b) == [-1]


def test_a_cross_is_four_arms_meeting_at_one_junction_cluster():
    skel = _line_skeleton([(5, 20), (35, 20)]) | _line_skeleton([(20, 5), (20, 35)])
    ys, xs, order, bounds, cluster, end_a, end_b, n_clusters = skeleton_segments(skel)
    assert n_clusters == 1 and len(bounds) == 5
    junction = np.flatnonzero(cluster >= 0)
    assert (ys[junction], xs[junction]) == ((20,), (20,))
    assert sorted(np.diff(bounds)) == [15, 15, 15, 15]
    # Each arm touches the cluster at exactly one of its ends, the other end is free.
    touching = sorted(zip(end_a.tolist(), end_b.tolist()))
    assert touching == [(-1, 0), (-1, 0), (0, -1), (0, -1)]
    # Segments are numbered by their smallest pixel id (raster order): the upper arm first.
    firsts = [order[bounds[s]:bounds[s + 1]].min() for s in range(4)]
    assert firsts == sorted(firsts)


def test_a_ring_is_one_closed_segment_walked_from_its_smallest_pixel():
    skel = np.zeros((30, 30), np.uint8)
    cv2.circle(skel, (15, 15), 9, 1, 1, cv2.LINE_8)
    skel = skel.astype(bool)
    ys, xs, order, bounds, cluster, end_a, end_b, n_clusters = skeleton_segments(skel)
    assert list(bounds) == [0, len(ys)] and n_clusters == 0
    assert order[0] == 0 and order[1] < order[-1]  # toward the smaller of its two neighbours
    assert sorted(order.tolist()) == list(range(len(ys)))  # every pixel once
    assert list(end_a) == [-1] and list(end_b) == [-1]


def test_one_pixel_between_two_junction_clusters_touches_both():
    skel = np.zeros((20, 20), bool)
    skel[10, 2:18] = True  # a horizontal line …
    skel[4:10, 7] = True  # … with two arms up, 2 px apart: junctions at (10, 7) and (10, 9)
    skel[4:10, 9] = True
    ys, xs, order, bounds, cluster, end_a, end_b, n_clusters = skeleton_segments(skel)
    assert n_clusters == 2
    single = [s for s in range(len(bounds) - 1) if bounds[s + 1] - bounds[s] == 1]
    assert len(single) == 1
    s = single[0]
    assert (ys[order[bounds[s]]], xs[order[bounds[s]]]) == (10, 8)
    assert (end_a[s], end_b[s]) == (0, 1)


def test_an_empty_skeleton_has_no_pixels_and_no_segments():
    ys, xs, order, bounds, cluster, end_a, end_b, n_clusters = skeleton_segments(np.zeros((10, 10), bool))
    assert len(ys) == 0 and list(bounds) == [0] and n_clusters == 0


# --- the photo sampling and the curves' end directions, against the numpy code they replace -----------------

def _side_contrast_by_numpy(rgb, centre, normal, off, min_contrast, shift=None):
    from perception.segment import LAB_WEIGHTS

    h, w = rgb.shape[:2]
    n = len(centre)
    own = centre if shift is None else centre + normal * shift[:, None]
    pts = np.concatenate([own, centre + normal * off[:, None], centre - normal * off[:, None]])
    with np.errstate(invalid="ignore"):  # (the point not finite: cast to int64's minimum, then clipped)
        xy = np.clip(np.round(pts).astype(int), 1, [w - 2, h - 2])
    acc = np.zeros((len(pts), 3), np.uint16)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            acc += rgb[xy[:, 1] + dy, xy[:, 0] + dx]
    px = (acc / np.float32(9.0)).astype(np.uint8)[None]
    lab = cv2.cvtColor(px, cv2.COLOR_RGB2LAB)[0].astype(np.float32) * LAB_WEIGHTS
    c, left, right = lab[:n], lab[n:2 * n], lab[2 * n:]
    lr = right - left
    u = np.clip(((c - left) * lr).sum(axis=1) / np.maximum((lr * lr).sum(axis=1), 1e-6), 0.0, 1.0)
    return np.linalg.norm(c - (left + u[:, None] * lr), axis=1), np.linalg.norm(lr, axis=1) <= min_contrast, c


@pytest.mark.parametrize("with_shift", [False, True])
def test_side_contrast_is_the_numpy_computation_bit_for_bit(with_shift):
    from perception._photo_sampling import side_contrast

    rng = np.random.default_rng(3)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (60, 80, 3), dtype=np.uint8), (0, 0), 1.5)
    centre = rng.uniform(-5, 85, (500, 2))  # some off the frame: clipped to a px inside it
    centre[:3] = [[np.nan, 10.0], [1e30, 5.0], [40.5, 20.5]]  # not finite, beyond int64, a half px
    a = rng.uniform(0, 2 * np.pi, 500)
    normal = np.stack([np.cos(a), np.sin(a)], 1)
    off = rng.uniform(0, 9, 500)
    shift = rng.uniform(-3, 3, 500) if with_shift else None
    for min_contrast in (12.0, 7.3):  # 7.3 is no float32: compared as numpy compares float32 with it
        got = side_contrast(rgb, centre, normal, off, min_contrast, shift=shift)
        want = _side_contrast_by_numpy(rgb, centre, normal, off, min_contrast, shift=shift)
        for g, wnt in zip(got, want):
            np.testing.assert_array_equal(g, wnt)
        assert got[1].any() and not got[1].all()


def _end_directions_by_numpy(lines, at_start, skip, window):
    E = len(lines)
    skip = np.broadcast_to(np.asarray(skip, float), (E,))
    window = np.broadcast_to(np.asarray(window, float), (E,))
    n = np.array([len(pl) for pl in lines])
    k = np.minimum(np.ceil(skip + window).astype(int) + 2, n)
    K = max(2, int(k.max()))
    offsets = np.cumsum(n) - n
    j = np.minimum(np.arange(K)[None, :], k[:, None] - 1)
    idx = offsets[:, None] + np.where(np.asarray(at_start, bool)[:, None], j, n[:, None] - 1 - j)
    p = np.concatenate(lines)[idx]
    dd = np.diff(p, axis=1)
    seg = np.hypot(dd[..., 0], dd[..., 1])
    s = np.cumsum(seg, axis=1)
    total = s[:, -1]
    a = np.minimum(skip, total * 0.3)
    b = np.minimum(a + window, total)

    def at(arc):
        i = np.minimum((s < arc[:, None]).sum(axis=1), K - 2)
        rows = np.arange(E)
        frac = (arc - (s[rows, i] - seg[rows, i])) / np.maximum(seg[rows, i], 1e-12)
        return p[rows, i] + np.clip(frac, 0.0, 1.0)[:, None] * dd[rows, i]

    d = at(a) - at(b)
    nd = np.hypot(d[:, 0], d[:, 1])
    flat = nd < 1e-9
    if flat.any():
        d[flat] = p[flat, 0] - p[flat, -1]
        nd[flat] = np.hypot(d[flat, 0], d[flat, 1]) + 1e-12
    d = d / nd[:, None]
    d[total <= 1e-9] = (1.0, 0.0)
    return d


def test_end_directions_are_the_numpy_computation_bit_for_bit():
    from perception.curves import end_directions

    rng = np.random.default_rng(4)
    lines = [np.cumsum(rng.normal(0, 1.5, (int(m), 2)), axis=0) + 100 for m in rng.integers(2, 60, 40)]
    lines += [np.full((5, 2), 7.0), np.array([[1.0, 1.0], [1.0, 1.0], [4.0, 5.0]])]  # no length; a repeat
    at_start = rng.random(len(lines)) < 0.5
    for skip, window in ((0.0, 8.0), (rng.uniform(0, 6, len(lines)), rng.uniform(1, 30, len(lines)))):
        got = end_directions(lines, at_start, skip, window)
        np.testing.assert_array_equal(got, _end_directions_by_numpy(lines, at_start, skip, window))
    assert got[-2].tolist() == [1.0, 0.0]
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0)


def test_median_along_takes_the_positive_values_of_each_line_or_all_where_none_is():
    from perception._photo_sampling import median_along

    value = np.zeros((20, 30), np.float32)
    value[5, :] = np.arange(30, dtype=np.float32) - 10  # −10 … 19 along row 5
    row = np.stack([np.arange(30, dtype=float), np.full(30, 5.2)], 1)  # rounds onto row 5
    lines = [row[:8], row[8:16], row[12:24], np.array([[3.0, 15.0], [4.0, 15.0]])]
    got = median_along(value, lines)
    # −10…−3: none positive, all of them; −2…5: 1…5; 2…13: all positive; a line on zeros only
    assert got.dtype == np.float32 and got.tolist() == [-6.5, 3.0, 7.5, 0.0]
