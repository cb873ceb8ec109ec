"""insert on the simulated cell: with the measured tip the wire enters the 5 mm hole past the screw's clamping
depth with no push-back; a hole frame calibrated 4 mm off makes the tip catch on the rim, which the wrist force
reports as insertion_blocked; no grasp / an unknown hole are named."""

import pytest
from py_trees.common import Status

from dlo_sim import SEED, open_cell, run_skill, through_correction

HOLE_4MM_OFF = [0.36, -0.096, 0.03, 2.221441, 0.0, 2.221441]  # hole_terminal_1 shifted 4 mm along base y


@pytest.fixture
def cell():
    c = open_cell(overrides={"frames": {"hole_miscalibrated": HOLE_4MM_OFF}})
    yield c
    c.close()


def test_corrected_tip_enters_the_hole(cell):
    through_correction(cell)
    status, rec = run_skill(cell, "insert", {"hole": "terminal_1"})
    assert status == Status.SUCCESS, rec.message
    depth = cell.truth.inserted_depth("terminal_1")
    assert 0.005 < depth < 0.012  # past secure_depth, short of the back wall
    assert rec.measurements["max_push_n"] < 1.2
    assert 10 < rec.measurements["rotation_deg"] < 25  # the gripper turned about the tip (eq. 6)


def test_a_hole_4mm_off_is_insertion_blocked(cell):
    through_correction(cell)
    status, rec = run_skill(cell, "insert", {"hole": "miscalibrated"})
    assert status == Status.FAILURE
    assert rec.cause == "insertion_blocked", rec.message
    assert rec.measurements["max_push_n"] > 1.2
    assert cell.truth.inserted_depth("terminal_1") == 0.0


def test_insert_without_a_grasp_and_an_unknown_hole():
    c = open_cell(SEED)
    try:
        status, rec = run_skill(c, "insert")
        assert status == Status.FAILURE and rec.cause == "no_grasp"
        import py_trees

        py_trees.blackboard.Blackboard.storage["/grasp"] = {"distance_from_tip": 0.03}
        status, rec = run_skill(c, "insert", {"hole": "terminal_9"})
        assert status == Status.FAILURE and rec.cause == "unknown_hole"
        assert "hole_terminal_9" in rec.message
    finally:
        c.close()


@pytest.mark.parametrize("direction", [(1.0, 0.2, -0.1), (1.0, -0.35, 0.05), (0.9, 0.0, 0.3)])
def test_eqs_5_and_6_put_the_measured_tip_on_the_hole_axis(direction):
    import numpy as np

    from cell.geometry import pose_to_T
    from skills._dlo import TipInGripper, correction_angles, insertion_gripper_T, rot_y, rot_z

    t = np.asarray(direction) / np.linalg.norm(direction)
    alpha, beta = correction_angles(t)
    np.testing.assert_allclose(rot_z(alpha) @ rot_y(beta) @ t, [1.0, 0.0, 0.0], atol=1e-12)
    T_hole = pose_to_T([0.36, -0.10, 0.03, 2.221441, 0.0, 2.221441])
    tip = TipInGripper(position=np.array([0.031, 0.004, -0.002]), direction=t)
    for s in (-0.015, 0.0, 0.009):
        T = insertion_gripper_T(T_hole, tip, s, rotate=True)
        np.testing.assert_allclose(T[:3, :3] @ tip.position + T[:3, 3], T_hole[:3, 3] + s * T_hole[:3, 2], atol=1e-12)
        np.testing.assert_allclose(T[:3, :3] @ t, T_hole[:3, 2], atol=1e-12)  # the tip points into the hole
        T0 = insertion_gripper_T(T_hole, tip, s, rotate=False)  # position only: tip on the axis, gripper nominal
        np.testing.assert_allclose(T0[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-6)
        np.testing.assert_allclose(T0[:3, :3] @ tip.position + T0[:3, 3], T_hole[:3, 3] + s * T_hole[:3, 2], atol=1e-12)
