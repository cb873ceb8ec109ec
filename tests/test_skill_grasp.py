"""grasp on the simulated cell: both fingers hold the scanned wire after the lift; a grasp where the wire no
longer is (it moved after the scan) is grasp_missed; a grip too weak to carry it is grasp_slipped; no scan is
no_cable_model."""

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


def test_grasp_holds_the_wire_after_the_lift(cell):
    scan(cell)
    status, rec = run_skill(cell, "grasp", {"distance_from_tip": 0.03})
    assert status == Status.SUCCESS, rec.message
    contacts = cell.truth.gripper_contacts()
    assert contacts["left"] and contacts["right"] and contacts["cables"] == ["cable0"]
    tip = cell.truth.tip_pose().position
    assert tip[2] > 0.04  # lifted with the wire
    m = rec.measurements
    assert m["relook_found"] is True
    assert 0.001 < m["width_lifted_m"] < 0.0025  # a 2 mm wire between the pads
    grasp = py_trees.blackboard.Blackboard.storage[keys.GRASP]
    # the grasp point is 3 cm of wire from the true tip
    pts = cell.truth.centreline()
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    tcp = grasp["T_base_grasp"][:3, 3]
    k = np.argmin(np.linalg.norm(pts - cell.robot.tcp_pose()[:3], axis=1))
    assert abs((s[-1] - s[k]) - 0.03) < 0.012
    assert tcp[2] < 0.01


def test_the_re_look_expects_the_scanned_wires_width(cell):
    # The scan reads the wire's diameter; the re-look after the lift expects a wire at least half that wide at
    # the fingers. Held is the 2 mm wire: had the scan read 10 mm, what the re-look sees is too thin for it.
    scan(cell)
    model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
    assert model.diameter_m == pytest.approx(0.002, rel=0.15)
    model.diameter_m = 0.010
    status, rec = run_skill(cell, "grasp", {"distance_from_tip": 0.03})
    assert status == Status.FAILURE and rec.cause == "grasp_slipped", rec.message
    assert "re-look" in rec.message and rec.measurements["relook_found"] is False
    assert cell.truth.gripper_contacts()["cables"] == ["cable0"]  # it is held all the same


def test_a_wire_that_moved_after_the_scan_is_grasp_missed(cell):
    scan(cell)
    model = py_trees.blackboard.Blackboard.storage[keys.CABLE]
    model.points = model.points + np.array([0.0, 0.02, 0.0])  # the wire is 2 cm away from where it was seen
    status, rec = run_skill(cell, "grasp")
    assert status == Status.FAILURE
    assert rec.cause == "grasp_missed", rec.message
    assert rec.measurements["width_closed_m"] < 0.0008
    assert not cell.truth.gripper_contacts()["left"]


def test_a_grip_too_weak_for_the_wire_is_grasp_slipped(cell):
    scan(cell)
    status, rec = run_skill(cell, "grasp", {"force": 0.01})
    assert status == Status.FAILURE
    assert rec.cause == "grasp_slipped", rec.message
    assert cell.truth.tip_pose().position[2] < 0.01  # the wire stayed on the table


def test_grasp_without_a_scan_is_no_cable_model(cell):
    status, rec = run_skill(cell, "grasp")
    assert status == Status.FAILURE and rec.cause == "no_cable_model"
