"""Insertion scene: an aligned tip enters the 5 mm hole, `secure` clamps it and the pull test feels it; a
tip 4 mm off catches on the rim (force at the wrist, no depth) and securing it holds nothing."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cell.config import load_cell_config
from cell.devices.sim import open_sim_cell
from cell.errors import ConfigError

DOWN = Rotation.from_rotvec([np.pi, 0.0, 0.0])


def run_until(cell, pred, timeout=15.0):
    t0 = cell.clock.now()
    while not pred():
        assert cell.clock.now() - t0 < timeout, "timed out in sim time"
        cell.clock.advance(1 / 50)


def move(cell, pose, speed=0.2):
    cell.robot.move_l(pose, speed, 1.0)
    run_until(cell, cell.robot.motion_done)


def grasp_and_present(cell, lateral_offset=0.0):
    """Grasp 3 cm from the tip, then put the tip 1 cm before the hole entry, offset sideways (hole y)."""
    pts = cell.truth.centreline()
    p = cell.truth.point_from_tip(0.03)
    d = pts[-1] - pts[-3]
    rv = (Rotation.from_euler("z", np.arctan2(d[1], d[0])) * DOWN).as_rotvec()
    move(cell, np.r_[p + [0, 0, 0.04], rv])
    move(cell, np.r_[p, rv], 0.1)
    cell.gripper.move(0.0, 0.05, 10.0)
    run_until(cell, cell.gripper.motion_done)
    move(cell, np.r_[p + [0, 0, 0.06], rv], 0.1)
    above = cell.pose("above_hole")
    move(cell, above)
    cell.clock.advance(0.3)
    # align the tip with the hole axis using the ground truth (the skills do this with cameras)
    hole = cell.truth.hole_T("terminal_1")
    tip = cell.truth.tip_pose().position
    target = hole[:3, 3] - 0.01 * hole[:3, 2] + lateral_offset * hole[:3, 1]
    pose = above.copy()
    pose[:3] += target - tip
    move(cell, pose, 0.05)
    cell.clock.advance(0.3)
    return pose, hole


@pytest.fixture
def cell():
    c = open_sim_cell(load_cell_config("sim"), seed=2, resolution=(64, 48),
                      overrides={"sim": {"randomize": {"cable_curvature": [0, 0], "tip_bend_deg": [0, 0]}}})
    yield c
    c.close()


def pull_force(cell, pose, hole, distance=0.02):
    """Pull back along the hole axis; the largest force along it felt at the wrist (N, sensor zeroed before
    the insertion)."""
    back = pose.copy()
    back[:3] -= distance * hole[:3, 2]
    cell.robot.move_l(back, 0.01, 0.5)
    f_max = 0.0
    while not cell.robot.motion_done() and not cell.robot.protective_stopped():
        cell.clock.advance(1 / 50)
        f_max = max(f_max, float(cell.robot.tcp_force()[:3] @ hole[:3, 2]))
    return f_max


def test_aligned_tip_enters_is_secured_and_holds_the_pull(cell):
    pose, hole = grasp_and_present(cell)
    assert cell.truth.inserted_depth("terminal_1") == 0.0
    cell.robot.zero_ft_sensor()
    ins = pose.copy()
    ins[:3] += 0.018 * hole[:3, 2]  # 1 cm to the entry, 8 mm in
    move(cell, ins, 0.02)
    cell.clock.advance(0.3)
    depth = cell.truth.inserted_depth("hole_terminal_1")
    assert 0.005 < depth < 0.0095
    assert np.linalg.norm(cell.robot.tcp_force()[:3]) < 2.0  # slid in freely
    assert cell.operator.secure("terminal_1") is True
    assert cell.truth.is_secured("terminal_1")
    cell.gripper.move(0.0, 0.05, 40.0)  # squeeze hard for the pull test
    run_until(cell, cell.gripper.motion_done)
    f = pull_force(cell, ins, hole)
    assert f > 3.0  # the clamped wire resists the pull
    assert cell.truth.inserted_depth("terminal_1") > 0.004


def test_tip_off_by_4mm_catches_on_the_rim_and_secure_holds_nothing(cell):
    pose, hole = grasp_and_present(cell, lateral_offset=0.004)
    cell.robot.zero_ft_sensor()
    ins = pose.copy()
    ins[:3] += 0.018 * hole[:3, 2]
    cell.robot.move_l(ins, 0.02, 0.5)
    f_push = 0.0
    while not cell.robot.motion_done():
        cell.clock.advance(1 / 50)
        f_push = max(f_push, float(-cell.robot.tcp_force()[:3] @ hole[:3, 2]))
    assert cell.truth.inserted_depth("terminal_1") == 0.0
    assert f_push > 0.5  # the block pushes back against the insertion direction
    assert cell.operator.secure("terminal_1") is True  # the operator tightens the screw …
    assert not cell.truth.is_secured("terminal_1")  # … on no wire
    assert pull_force(cell, ins, hole) < 1.0


def test_secure_names_an_unknown_hole(cell):
    with pytest.raises(ConfigError, match="terminal_1"):
        cell.operator.secure("terminal_9")
