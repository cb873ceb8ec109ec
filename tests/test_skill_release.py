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
