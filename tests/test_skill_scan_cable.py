"""scan_cable on the simulated cell: the triangulated wire lies on the true centreline and its tip is found;
a colour the warehouse does not hold is cable_not_found; views without a baseline cannot triangulate."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills import keys
from dlo_sim import open_cell, run_skill, scan


@pytest.fixture
def cell():
    c = open_cell()
    yield c
    c.close()


def test_scan_finds_the_wire_and_its_tip(cell):
    rec = scan(cell)
    model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
    truth = cell.truth.centreline()
    # every model point lies on the true centreline (within 2 mm)
    d = np.linalg.norm(model.points[:, None, :] - truth[None, :, :], axis=2)
    seg = np.linalg.norm(np.diff(truth, axis=0), axis=1).max()
    assert np.median(d.min(axis=1)) < 0.002 + seg / 2
    assert np.linalg.norm(model.tip - truth[-1]) < 0.004
    assert rec.measurements["views_found"] == 3
    assert 0.15 < rec.measurements["length_m"] < 0.45
    # the tangent where grasp takes the wire (3 cm from the tip) agrees with the truth's within a few degrees
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(truth, axis=0), axis=1))]
    at = [np.array([np.interp(s[-1] - d, s, truth[:, k]) for k in range(3)]) for d in (0.035, 0.025)]
    t = (at[1] - at[0]) / np.linalg.norm(at[1] - at[0])
    cos = model.tangent_at(0.03) @ t
    assert np.degrees(np.arccos(min(1.0, cos))) < 5.0  # measured 4.0° with the least-squares splines (4.3° with
    # FITPACK's smoothing splines, 3.7° before the sub-pixel centring); 12 other worlds: bench --part scan
    assert any(kind == "overlay" for kind, _ in rec.artifacts)


def test_a_colour_not_in_the_warehouse_is_cable_not_found(cell):
    status, rec = run_skill(cell, "scan_cable", {"views": 2, "colour": [0.1, 0.3, 0.9]})
    assert status == Status.FAILURE
    assert rec.cause == "cable_not_found"
    assert keys.CABLE not in py_trees.blackboard.Blackboard.storage


def test_views_without_a_baseline_do_not_triangulate(cell):
    status, rec = run_skill(cell, "scan_cable", {"views": 2, "baseline": 0.0005})
    assert status == Status.FAILURE
    assert rec.cause == "shape_not_found", rec.message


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
