"""retreat on the simulated cell: straight up, then to a named pose; an unknown pose is named."""

import numpy as np
from py_trees.common import Status

from dlo_sim import open_cell, run_skill


def test_retreat_lifts_then_goes_to_the_pose():
    cell = open_cell()
    try:
        z0 = cell.robot.tcp_pose()[2]
        status, rec = run_skill(cell, "retreat", {"lift": 0.04})
        assert status == Status.SUCCESS, rec.message
        assert abs(cell.robot.tcp_pose()[2] - (z0 + 0.04)) < 0.002
        status, rec = run_skill(cell, "retreat", {"lift": 0.0, "pose": "above_warehouse"})
        assert status == Status.SUCCESS
        assert np.linalg.norm(cell.robot.tcp_pose()[:3] - cell.pose("above_warehouse")[:3]) < 0.002
        status, rec = run_skill(cell, "retreat", {"pose": "nowhere"})
        assert status == Status.FAILURE and rec.cause == "unknown_pose"
        assert "nowhere" in rec.message
    finally:
        cell.close()
