"""scan_cable on the simulated cell: the triangulated wire lies on the true centreline and its tip is found;
a colour the warehouse does not hold is cable_not_found; views without a baseline cannot triangulate."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from perception.curves import point_to_polyline
from skills import keys
from dlo_sim import open_cell, run_skill, scan


@pytest.fixture
def cell():
    c = open_cell()
    yield c
    c.close()


def _errors(cell):
    """(RMS distance of the model's points to the true wire's polyline m, tip error m, tangent error ° where
    grasp takes the wire, 3 cm from the tip) of the model on the blackboard."""
    model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
    truth = cell.truth.centreline()
    d = point_to_polyline(model.points, truth)[0]
    a, b = cell.truth.point_from_tip(0.035), cell.truth.point_from_tip(0.025)
    t = (b - a) / np.linalg.norm(b - a)
    ang = float(np.degrees(np.arccos(min(1.0, model.tangent_at(0.03) @ t))))
    return float(np.sqrt(np.mean(d**2))), float(np.linalg.norm(model.tip - truth[-1])), ang


def test_scan_finds_the_wire_and_its_tip(cell):
    rec = scan(cell)
    rms, tip, ang = _errors(cell)
    # measured on this cell: 0.38 mm RMS, tip 0.85 mm, tangent 0.72° (12 other worlds: bench --part scan)
    assert rms < 0.001 and tip < 0.004 and ang < 2.0
    assert rec.measurements["views_found"] == 3
    assert 0.15 < rec.measurements["length_m"] < 0.45
    assert any(kind == "overlay" for kind, _ in rec.artifacts)
    # the wire's diameter from its width in the views (2-3 px) and the model's depth in each; measured 2.01 mm
    # (≈ 2.6 estimated with the distance transform's radius, half a px too wide)
    true_mm = cell.truth.sampled["cable_diameter"] * 1000
    assert rec.measurements["diameter_mm"] == pytest.approx(true_mm, rel=0.15)


def test_centring_each_view_on_the_photo_sharpens_the_tangent_where_grasp_takes_the_wire(cell):
    """The same scan with the views' cables centred on the mask only: 0.23 mm RMS, tip 1.13 mm and 1.17° on this
    cell, against 0.38 mm, 0.85 mm and 0.72° centred on the photo. (With the refinement's weaker smoothness
    prior before, 2.1° against 0.9°; before the classical mask's borders were drawn at the photo's resolution,
    the mask alone gave 1.2 mm and 3.9°: then the photo's centring was what brought the shape under a
    millimetre.)"""
    scan(cell)
    rms, tip, ang = _errors(cell)
    other = open_cell()
    try:
        scan(other, centre_on_image=False)
        rms_mask, tip_mask, ang_mask = _errors(other)
    finally:
        other.close()
    assert rms < 0.001 and rms_mask < 0.001
    assert ang < 1.0 and ang < 0.7 * ang_mask and tip < tip_mask


def test_a_colour_not_in_the_warehouse_is_cable_not_found(cell):
    status, rec = run_skill(cell, "scan_cable", {"views": 2, "colour": [0.1, 0.3, 0.9]})
    assert status == Status.FAILURE
    assert rec.cause == "cable_not_found"
    assert keys.CABLE not in py_trees.blackboard.Blackboard.storage


def test_views_without_a_baseline_do_not_triangulate(cell):
    status, rec = run_skill(cell, "scan_cable", {"views": 2, "baseline": 0.0005})
    assert status == Status.FAILURE
    assert rec.cause == "shape_not_found", rec.message


def test_a_shape_below_the_anchor_is_not_believed(cell):
    """The wire lies on the warehouse, 3 cm below the terminal's hole: with the hole as the anchor and 2 cm
    allowed below it, the scan is refused as implausible (as a shape whose depth the views left free, reaching
    under the table, would be); the default 5 cm lets it through."""
    params = {"views": 3, "anchor_frame": "hole_terminal_1"}
    status, rec = run_skill(cell, "scan_cable", {**params, "max_depth_m": 0.02})
    assert status == Status.FAILURE and rec.cause == "shape_not_found", rec.message
    assert "allowed -20 to +50 mm" in rec.message and 0.02 < rec.measurements["max_depth_m"] < 0.035
    other = open_cell()
    try:
        status, rec = run_skill(other, "scan_cable", params)
        assert status == Status.SUCCESS, rec.message
    finally:
        other.close()


def test_the_rule_picks_the_target_among_two_wires():
    c = open_cell(overrides={"sim": {"cable_count": 2}})
    try:
        tips = {name: c.truth.centreline(name)[-1] for name in c.truth.cables}
        assert len(tips) == 2
        # The two tips are 4.8 cm apart; a scan's tip is within a few mm of its wire's (5.6 mm for the blue one
        # here, mostly depth, 2.1 mm for the other; 3.6 mm mean over 12 other worlds: bench_perception --part scan).
        scan(c, colour=[0.10, 0.35, 0.90])  # the second wire is blue
        model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
        assert np.linalg.norm(model.tip - tips["cable1"]) < 0.007
        assert np.linalg.norm(model.tip - tips["cable0"]) > 0.04
        scan(c, rule="nearest", expected_tip=tips["cable0"].tolist())
        model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
        assert np.linalg.norm(model.tip - tips["cable0"]) < 0.007
        assert np.linalg.norm(model.tip - tips["cable1"]) > 0.04
    finally:
        c.close()


def test_without_a_colour_or_a_tip_the_wire_is_the_one_the_views_agree_on():
    # One wire: found as the colour rule finds it. Two: one of them, whole, not a mix of the two (a shape
    # through both would lie far from either wire's centreline).
    c = open_cell()
    try:
        rec = scan(c, rule="agreed")
        rms, tip, _ = _errors(c)
        assert rms < 0.001 and tip < 0.004 and rec.measurements["views_found"] == 3
        assert rec.measurements["views_on_photo"] == 0
    finally:
        c.close()
    c = open_cell(overrides={"sim": {"cable_count": 2}})
    try:
        scan(c, rule="agreed")
        model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
        d = {name: float(np.sqrt(np.mean(point_to_polyline(model.points, c.truth.centreline(name))[0] ** 2)))
             for name in c.truth.cables}
        assert min(d.values()) < 0.002 and max(d.values()) > 0.02, d
    finally:
        c.close()



def test_a_view_whose_segmentation_misses_the_wire_is_read_on_its_photo(monkeypatch):
    # The second of three views' segmentation finds nothing (a segmenter that misses the wire there); the other
    # two views agree on the wire, the second view's photo shows it where they put it, and the scan holds all
    # three views, the shape as good as with three segmented views.
    import skills.scan_cable as scan_cable_module
    from perception.types import DloResult

    real = scan_cable_module.perceive
    calls = []

    def misses_the_second(rgb, segmenter):
        calls.append(1)
        if len(calls) == 2:
            return DloResult.failure("no cable in the image (the mask is empty)")
        return real(rgb, segmenter)

    monkeypatch.setattr(scan_cable_module, "perceive", misses_the_second)
    c = open_cell()
    try:
        rec = scan(c, rule="agreed")
        rms, tip, _ = _errors(c)
        assert rec.outcome == "success", rec.message
        assert rec.measurements["views_found"] == 3 and rec.measurements["views_on_photo"] == 1
        assert rms < 0.001 and tip < 0.004
    finally:
        c.close()
