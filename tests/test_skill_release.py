"""release on the simulated cell: the fingers open and let the grasped wire go."""

from py_trees.common import Status

from dlo_sim import open_cell, run_skill, scan_and_grasp


def test_release_lets_the_wire_go():
    cell = open_cell()
    try:
        scan_and_grasp(cell)
        assert cell.truth.gripper_contacts()["left"]
        status, rec = run_skill(cell, "release", {"width": 0.02})
        assert status == Status.SUCCESS, rec.message
        assert abs(rec.measurements["width_m"] - 0.02) < 0.001
        assert rec.measurements["object_detected"] is False
        cell.clock.advance(0.5)
        c = cell.truth.gripper_contacts()
        assert not (c["left"] and c["right"])
    finally:
        cell.close()


def test_release_of_a_secured_wire_that_pushes_on_a_finger():
    """A tip inserted at an angle (position-only correction of a 15° bend) leaves the secured wire bent between
    the clamp and the fingers; opening, a finger brushes it and stalls for a moment. The fingers must still
    open to the width (a sim gripper that took the stall for an object flung its fingers about)."""
    cell = open_cell(2710367621)
    try:
        for name, params in (("scan_cable", {"views": 3}), ("grasp", {}), ("correct_tip", {"orientation": False}),
                             ("insert", {}), ("secure", {}), ("pull_test", {})):
            status, rec = run_skill(cell, name, params)
            assert status == Status.SUCCESS, f"{name}: {rec.message}"
        status, rec = run_skill(cell, "release", {"width": 0.02})
        assert status == Status.SUCCESS, rec.message
        assert abs(rec.measurements["width_m"] - 0.02) < 0.001
    finally:
        cell.close()
