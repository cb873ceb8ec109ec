"""The simulated robot and gripper: asynchronous moves reach their targets, unreachable targets are refused
before anything moves, the gripper holds the cable by friction (and a weak grip slips)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cell import kinematics as kin
from cell.config import load_cell_config
from cell.devices.sim import open_sim_cell
from cell.errors import DeviceError, SafetyError, UnreachableError
from cell.geometry import pose_error, pose_to_T

DOWN = np.array([np.pi, 0.0, 0.0])  # TCP z pointing down, x along base +x


@pytest.fixture
def cell():
    c = open_sim_cell(load_cell_config("sim"), seed=3, resolution=(64, 48),
                      overrides={"sim": {"randomize": {"cable_curvature": [0, 0], "tip_bend_deg": [0, 0]}}})
    yield c
    c.close()


def run_until(cell, pred, timeout=10.0):
    t0 = cell.clock.now()
    while not pred():
        assert cell.clock.now() - t0 < timeout, "timed out in sim time"
        cell.clock.advance(1 / 50)
    return cell.clock.now() - t0


def test_starts_at_home_and_joints_match_fk(cell):
    home = cell.pose("home")
    dp, dr = pose_error(cell.robot.tcp_pose(), home)
    assert dp < 1e-3 and dr < 1e-3
    q = cell.robot.joint_positions()
    T = kin.fk(q) @ pose_to_T(cell.robot.opts.tcp_offset)
    np.testing.assert_allclose(T[:3, 3], home[:3], atol=1e-3)


def test_move_l_is_asynchronous_and_reaches_target_on_a_trapezoid(cell):
    r = cell.robot
    target = np.r_[0.40, -0.05, 0.20, Rotation.from_euler("z", 0.4) .__mul__(Rotation.from_rotvec(DOWN)).as_rotvec()]
    start = r.tcp_pose()
    r.move_l(target, speed=0.2, accel=1.0)
    assert not r.motion_done() and r.progress() == 0.0  # returned at once, nothing moved yet
    progress = []
    t = run_until(cell, lambda: (progress.append(r.progress()) or r.motion_done()))
    assert np.all(np.diff(progress) >= -1e-12) and progress[-1] == 1.0
    dist = np.linalg.norm(target[:3] - start[:3])
    assert dist / 0.2 < t < dist / 0.2 + 0.2 / 1.0 + 0.1  # cruise time + accel/decel overhead
    cell.clock.advance(0.2)
    dp, dr = pose_error(r.tcp_pose(), target)
    assert dp < 5e-4 and dr < 5e-3


def test_move_j_reaches_the_fk_pose(cell):
    r = cell.robot
    goal = np.r_[0.35, -0.20, 0.15, DOWN]
    q_goal = kin.ik_pose(goal, r.joint_positions(), r.opts.tcp_offset)
    r.move_j(q_goal, speed=1.0, accel=2.0)
    run_until(cell, r.motion_done)
    cell.clock.advance(0.2)
    assert pose_error(r.tcp_pose(), goal)[0] < 5e-4
    np.testing.assert_allclose(r.joint_positions(), q_goal, atol=5e-3)


def test_unreachable_and_unsafe_targets_are_refused_before_moving(cell):
    r = cell.robot
    before = r.tcp_pose()
    with pytest.raises(UnreachableError, match="reach"):
        r.move_l([0.78, 0.45, 0.6, *DOWN])  # inside the workspace box, beyond the arm's reach
    with pytest.raises(SafetyError, match="workspace"):
        r.move_l([0.3, -0.1, -0.2, *DOWN])  # below the table
    assert r.motion_done()
    cell.clock.advance(0.5)
    assert pose_error(r.tcp_pose(), before)[0] < 1e-4


def test_speed_l_moves_at_the_commanded_velocity_and_stop_l_stops(cell):
    r = cell.robot
    p0 = r.tcp_pose()[:3]
    r.speed_l([0.05, 0.0, 0.0, 0, 0, 0], accel=1.0)
    cell.clock.advance(1.0)
    p1 = r.tcp_pose()[:3]
    assert 0.045 < p1[0] - p0[0] < 0.052 and abs(p1[1] - p0[1]) < 1e-3
    r.stop_l(2.0)
    run_until(cell, r.motion_done, timeout=1.0)
    p2 = r.tcp_pose()[:3]
    cell.clock.advance(0.5)
    assert np.linalg.norm(r.tcp_pose()[:3] - p2) < 2e-4


def _grasp_and_lift(cell, force):
    r, g = cell.robot, cell.gripper
    p = cell.truth.point_from_tip(0.03)
    r.move_l(np.r_[p + [0, 0, 0.04], DOWN], 0.3, 1.5)
    run_until(cell, r.motion_done)
    r.move_l(np.r_[p, DOWN], 0.1, 1.0)
    run_until(cell, r.motion_done)
    cell.clock.advance(0.1)
    g.move(0.0, speed=0.05, force=force)
    run_until(cell, g.motion_done)
    cell.clock.advance(0.2)
    tip0 = cell.truth.tip_pose().position
    r.move_l(np.r_[p + [0, 0, 0.05], DOWN], 0.05, 0.5)
    run_until(cell, r.motion_done)
    cell.clock.advance(1.0)
    return tip0, cell.truth.tip_pose().position


def test_gripper_closes_on_the_cable_and_lifts_it(cell):
    tip0, tip1 = _grasp_and_lift(cell, force=2.0)
    g = cell.gripper
    assert g.object_detected()
    assert 0.0010 < g.width() < 0.0021  # stopped on the 2 mm wire (fingers sink a little)
    contacts = cell.truth.gripper_contacts()
    assert contacts["left"] and contacts["right"] and contacts["cables"] == ["cable0"]
    assert 1.5 < contacts["normal_force"] < 2.5  # the squeeze is the commanded force
    assert tip1[2] - tip0[2] > 0.045  # the cable came along with the 5 cm lift
    # the held cable pulls on the hand: a wrench shows at the wrist
    assert np.linalg.norm(cell.robot.tcp_force()[:3]) > 0.01


def test_weak_grip_lets_the_cable_slip():
    c = open_sim_cell(load_cell_config("sim"), seed=3, resolution=(64, 48),
                      overrides={"sim": {"randomize": {"cable_curvature": [0, 0], "tip_bend_deg": [0, 0]}}})
    try:
        tip0, tip1 = _grasp_and_lift(c, force=0.02)
        assert tip1[2] - tip0[2] < 0.03  # fell out or slid far down between the fingers
    finally:
        c.close()


def test_gripper_opens_to_width_without_object(cell):
    g = cell.gripper
    g.move(0.02, speed=0.1, force=10.0)
    run_until(cell, g.motion_done)
    assert abs(g.width() - 0.02) < 5e-4
    assert not g.object_detected()
    with pytest.raises(SafetyError):
        g.move(-0.01)


def test_a_finger_pushed_past_its_target_is_not_an_object(cell):
    """Something pressing a finger outward (a bent, secured wire as the fingers open past it) leaves them a
    little past the width asked for: the move is done and nothing is held — no squeeze against the push, which
    flung the fingers about and left `release` waiting (with MuJoCo 4.2)."""
    g, w = cell.gripper, cell.truth.world
    g.move(0.005, speed=0.1, force=10.0)
    run_until(cell, g.motion_done)
    g.move(0.02, speed=0.1, force=10.0)  # opening
    run_until(cell, g.motion_done)
    m, d = w.model, w.data
    finger = m.body("gripper_finger_l").id
    hand_y = d.xmat[m.body("gripper_hand").id].reshape(3, 3)[:, 1]  # the left finger opens along the hand's +y
    d.xfrc_applied[finger, :3] = 0.6 * hand_y  # 0.6 N outward: about 0.6 mm past the target at the actuator's kp
    widths = []
    for _ in range(50):
        cell.clock.advance(1 / 50)
        widths.append(g.width())
    assert min(widths) > 0.0195 and 0.0202 < widths[-1] < 0.0225  # pushed past, never flung shut
    assert g.motion_done() and not g.object_detected()
    d.xfrc_applied[finger] = 0.0


def test_protective_stop_on_excess_force_blocks_motion(cell):
    r = cell.robot
    r.opts = r.opts.model_copy(update={"protective_stop_force": 0.5})
    _grasp_and_lift(cell, force=2.0)
    assert not r.protective_stopped()  # grasping and lifting stay below 0.5 N
    # pulling the clamped wire hard along its length exceeds 0.5 N
    r.move_l(np.r_[cell.truth.tip_pose().position + [0.2, 0, 0.05], DOWN], 0.05, 0.5)
    run_until(cell, lambda: r.protective_stopped() or r.motion_done())
    assert r.protective_stopped()
    with pytest.raises(DeviceError, match="protective stop"):
        r.move_l(cell.pose("home"))
    r.unlock_protective_stop()
    r.move_l(r.tcp_pose() + [0, 0, 0.01, 0, 0, 0])


def test_servo_l_follows_a_streamed_target(cell):
    r = cell.robot
    p0 = r.tcp_pose()
    for i in range(1, 51):  # one target per tick, 1 mm apart along y: 5 cm/s
        target = p0 + [0, 0.001 * i, 0, 0, 0, 0]
        r.servo_l(target, time=1 / 50)
        cell.clock.advance(1 / 50)
        assert np.linalg.norm(r.tcp_pose()[:3] - target[:3]) < 0.003  # tracks within a few mm
    cell.clock.advance(0.3)
    assert pose_error(r.tcp_pose(), p0 + [0, 0.05, 0, 0, 0, 0])[0] < 5e-4
    r.stop_l()
    run_until(cell, r.motion_done, timeout=1.0)


def test_move_j_outside_the_joint_limits_or_workspace_is_refused(cell):
    r = cell.robot
    q = r.joint_positions()
    with pytest.raises(UnreachableError, match="joint limits"):
        r.move_j(q + [7.0, 0, 0, 0, 0, 0])
    with pytest.raises(SafetyError, match="workspace"):
        r.move_j([0.0, -1.57, 0.0, -1.57, 0.0, 0.0])  # arm straight up: TCP above the workspace box
    assert r.motion_done()


def test_blocking_move_advances_the_clock_and_a_stopped_path_can_be_resumed(cell):
    r = cell.robot
    t0 = cell.clock.now()
    r.move_l([0.35, -0.2, 0.25, *DOWN], 0.25, 1.2, asynchronous=False)
    assert r.motion_done() and cell.clock.now() - t0 > 0.3
    r.move_l([0.35, 0.1, 0.25, *DOWN], 0.25, 1.2)
    cell.clock.advance(0.4)
    r.stop_l(5.0)
    run_until(cell, r.motion_done, timeout=1.0)
    y_stop = r.tcp_pose()[1]
    assert -0.2 < y_stop < 0.1  # stopped part way
    r.move_l([0.35, 0.1, 0.25, *DOWN], 0.25, 1.2)  # planned from where it stopped
    run_until(cell, r.motion_done)
    cell.clock.advance(0.2)
    assert pose_error(r.tcp_pose(), [0.35, 0.1, 0.25, *DOWN])[0] < 5e-4


def test_driving_the_fingers_into_the_terminal_block_trips_a_protective_stop(cell):
    r, g = cell.robot, cell.gripper
    hole = cell.frame("hole_terminal_1")
    top = hole[2, 3] + 0.0025 + 0.008  # block top: hole half-size + wall above the hole centre
    g.close()
    above_block = np.r_[hole[:3, 3] + [0.01, 0, 0.08], DOWN]
    r.move_l(above_block, 0.3, 1.5)
    run_until(cell, lambda: r.motion_done() and g.motion_done())
    r.zero_ft_sensor()
    r.move_l(above_block - [0, 0, 0.08, 0, 0, 0], 0.05, 1.0)  # fingertips 1.3 cm into the block
    run_until(cell, lambda: r.protective_stopped() or r.motion_done())
    assert r.protective_stopped()
    assert r.tcp_force()[2] > 50  # the block pushes the tool up
    assert r.tcp_pose()[2] + 0.003 > top - 0.002  # the fingertips stopped on the block's top


def test_disconnected_sim_devices_refuse_commands_until_connected_again(cell):
    r, g, cam = cell.robot, cell.gripper, next(iter(cell.cameras.values()))
    assert r.is_connected and g.is_connected and cam.is_connected  # part of the world: open from the start
    target = r.tcp_pose() + np.r_[0.0, 0.0, 0.02, 0.0, 0.0, 0.0]
    for device in (r, g, cam):
        device.disconnect()
        assert not device.is_connected
    with pytest.raises(DeviceError, match="^robot: not connected; call connect()"):
        r.move_l(target)
    with pytest.raises(DeviceError, match="^gripper: not connected; call connect()"):
        g.move(0.01)
    with pytest.raises(DeviceError, match=f"^camera {cam.name}: not connected; call connect()"):
        cam.grab()
    for device in (r, g, cam):
        device.connect()
    r.move_l(target)
    g.move(0.01)
    assert cam.grab().rgb.shape[2] == 3
    run_until(cell, r.motion_done)
    assert pose_error(r.tcp_pose(), target)[0] < 1e-3
