"""correct_tip on the simulated cell: the two cameras put the grasped wire's tip within ~1 mm and ~2° of the
truth and α corrects the plastic tip bend; the switches choose what insert applies; a correction pose where
the side camera cannot see the tip is tip_not_found; nothing grasped is no_grasp."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills import keys
from dlo_sim import open_cell, run_skill, scan_and_grasp


@pytest.fixture
def cell():
    c = open_cell()
    yield c
    c.close()


def test_tip_measured_against_truth(cell):
    scan_and_grasp(cell)
    status, rec = run_skill(cell, "correct_tip")
    assert status == Status.SUCCESS, rec.message
    m = rec.measurements
    truth = cell.truth.tip_pose()
    assert np.linalg.norm(np.asarray(m["tip_base"]) - truth.position) < 0.0015
    cos = np.asarray(m["direction_base"]) @ truth.direction
    assert np.degrees(np.arccos(min(1.0, cos))) < 2.5
    # this world's tip is bent by about 17° in the table plane: α undoes it (R_z(α) turns the tip onto x_g,
    # so α is opposite to the tip's lean towards y_g)
    assert cell.truth.sampled["tip_bend_deg"] < -15
    assert 10 < abs(m["alpha_deg"]) < 25
    assert np.sign(m["alpha_deg"]) == -np.sign(m["direction_g"][1])
    assert abs(m["beta_deg"]) < 5
    corr = py_trees.blackboard.Blackboard.storage[keys.TIP_CORRECTION]
    assert corr["position"] and corr["orientation"]
    np.testing.assert_allclose(corr["tip_g"].position, m["tip_g"])
    assert [k for k, _ in rec.artifacts] == ["overlay"]


def test_switched_off_parts_use_the_nominal_tip(cell):
    scan_and_grasp(cell)
    status, rec = run_skill(cell, "correct_tip", {"position": False, "orientation": False})
    assert status == Status.SUCCESS, rec.message
    corr = py_trees.blackboard.Blackboard.storage[keys.TIP_CORRECTION]
    np.testing.assert_allclose(corr["tip_g"].position, [0.03, 0.0, 0.0])
    np.testing.assert_allclose(corr["tip_g"].direction, [1.0, 0.0, 0.0])
    # what would have been corrected is still measured
    assert abs(rec.measurements["alpha_deg"]) > 10
    assert rec.measurements["applied_position"] is False


def test_side_camera_not_seeing_the_tip_is_tip_not_found(cell):
    scan_and_grasp(cell)
    status, rec = run_skill(cell, "correct_tip", {"pose": "home"})  # 18 cm above the side camera's view
    assert status == Status.FAILURE
    assert rec.cause == "tip_not_found", rec.message
    assert "side" in rec.message


def test_nothing_grasped_is_no_grasp(cell):
    status, rec = run_skill(cell, "correct_tip")
    assert status == Status.FAILURE and rec.cause == "no_grasp"


def test_without_correction_an_unseen_tip_is_only_recorded(cell):
    scan_and_grasp(cell)
    status, rec = run_skill(cell, "correct_tip", {"pose": "home", "position": False, "orientation": False})
    assert status == Status.SUCCESS, rec.message
    assert rec.measurements["tip_found"] is False
    corr = py_trees.blackboard.Blackboard.storage[keys.TIP_CORRECTION]
    np.testing.assert_allclose(corr["tip_g"].position, [0.03, 0.0, 0.0])
