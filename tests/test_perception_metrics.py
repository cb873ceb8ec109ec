"""perception.metrics: matching and errors on hand-made centrelines with known answers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.curves import point_to_polyline
from perception.metrics import mask_iou, score_instances, visible_parts


def _line(x0, y0, x1, y1, n=50):
    t = np.linspace(0, 1, n)[:, None]
    return np.array([x0, y0]) * (1 - t) + np.array([x1, y1]) * t


def test_point_to_polyline_distance_and_beyond_the_ends():
    line = _line(0, 0, 10, 0)
    d, beyond = point_to_polyline(np.array([[5.0, 2.0], [-3.0, 0.0], [12.0, 1.0]]), line)
    assert d == pytest.approx([2.0, 3.0, np.hypot(2, 1)])
    assert list(beyond) == [False, True, True]


def test_score_instances_counts_and_errors():
    gt = [_line(0, 0, 100, 0), _line(0, 50, 100, 50)]
    pred = [_line(0, 1, 100, 1), _line(0, 48, 100, 48), _line(0, 200, 50, 200)]  # 1 px and 2 px off, 1 extra
    s = score_instances(pred, gt)
    assert (s.tp, s.n_pred, s.n_gt) == (2, 3, 2)
    assert s.f1 == pytest.approx(0.8)
    assert sorted(s.centreline_errors) == pytest.approx([1.0, 2.0], abs=1e-6)


def test_strays_are_the_predictions_on_no_annotated_cable():
    # A half cable is no match but lies on an annotated cable; a line 100 px away, and one that only crosses an
    # annotated cable, lie on none. A too-short prediction keeps its place in the indices.
    gt = [_line(0, 0, 100, 0)]
    pred = [_line(0, 0, 40, 0), np.zeros((1, 2)), _line(0, 100, 100, 100), _line(50, -50, 50, 50)]
    assert score_instances(pred, gt).strays == [2, 3]
    assert score_instances(pred, []).strays == [0, 2, 3]  # nothing annotated: every prediction strays
    assert score_instances([], gt).strays == []


def test_a_half_cable_is_not_a_match_and_an_overshoot_is_not_an_error():
    gt = [_line(0, 0, 100, 0)]
    assert score_instances([_line(0, 0, 40, 0)], gt).tp == 0
    s = score_instances([_line(-10, 0, 100, 0)], gt)  # 10 px past the annotated end (e.g. a ferrule)
    assert s.tp == 1 and s.centreline_errors[0] == pytest.approx(0.0, abs=1e-9)


def test_mask_iou_counts():
    a = np.zeros((10, 10), np.uint8)
    b = np.zeros((10, 10), np.uint8)
    a[:5] = 255
    b[:, :5] = 255
    assert mask_iou(a, b) == (25, 75)


def _drawn(line, width=3, shape=(60, 200)):
    mask = np.zeros(shape, np.uint8)
    cv2.polylines(mask, [np.round(line).astype(np.int32).reshape(-1, 1, 2)], False, 1, width)
    return mask


def test_visible_parts_split_a_cable_at_an_occluder_and_drop_a_hidden_one():
    line = _line(10, 30, 190, 30, n=91)  # 180 px long, a point every 2 px
    mask = _drawn(line)
    mask[:, 95:115] = 0  # an occluder across it, 20 px wide
    parts = visible_parts(line, mask, min_length_px=30)
    assert len(parts) == 2
    assert parts[0][-1, 0] < 95 and parts[1][0, 0] >= 114  # cut where the occluder is, not beside it
    assert visible_parts(line, np.zeros_like(mask), min_length_px=30) == []  # hidden whole: not seen
    # A short stretch left visible is shorter than asked for and is not a part.
    mask[:, 40:] = 0
    assert len(visible_parts(line, mask, min_length_px=40)) == 0


def test_visible_parts_bridge_a_point_of_rounding_and_cut_at_the_frame():
    line = _line(10, 30, 190, 30, n=91)
    mask = _drawn(line, width=1)
    mask[:, 100:103] = 0  # a 3 px nick: one or two hidden points, bridged
    assert len(visible_parts(line, mask, min_length_px=30)) == 1
    # A cable that leaves the frame and comes back is two parts.
    out_and_back = np.concatenate([_line(20, 30, 20, -20, n=26), _line(40, -20, 40, 40, n=31)])
    parts = visible_parts(out_and_back, np.ones((60, 200), np.uint8), min_length_px=20)
    assert len(parts) == 2
    assert all((np.round(p[:, 1]) >= 0).all() for p in parts)  # every point on a pixel of the frame
