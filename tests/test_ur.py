"""The real ur_rtde client, through cell/devices/ur.py, against the fake UR controller in its own process."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import py_trees
import pytest
from pydantic import BaseModel
from py_trees.common import Status

from cell.config import CellConfig, DeviceSpec
from cell.devices import ur
from cell.devices.base import Cell
from cell.devices.realtime import RealClock
from cell.errors import ConfigError, DeviceError, DeviceTimeout, EmergencyStop, SafetyError, UnreachableError
from cell.geometry import pose_error
from cell.kinematics import fk_pose
from cell.sim.fake_ur.arm import HOME_Q
from fixtures.fake_ur import eventually, fake_ur, make_robot, robot, ur_robot  # noqa: F401 (fixtures)
from fixtures.silent_listener import silent_listener as listen_silently
from skills.base import Skill

pytestmark = pytest.mark.timeout(60)


def wait_done(r, timeout=5.0):
    eventually(r.motion_done, timeout, "motion did not finish")


def test_connects_and_reads_pose_joints_and_status(robot, fake_ur):
    truth = fake_ur.state()
    assert np.allclose(robot.joint_positions(), HOME_Q, atol=1e-9)
    dp, dr = pose_error(robot.tcp_pose(), truth["tcp_pose"])
    assert dp < 1e-9 and dr < 1e-9
    assert np.allclose(robot.tcp_pose()[:3], fk_pose(HOME_Q)[:3])
    line = robot.status()
    assert "PolyScope 5.11.6" in line and "serial 20205500001" in line and "script running" in line
    assert not robot.protective_stopped() and not robot.emergency_stopped()
    assert robot.robot_mode() == "RUNNING" and robot.safety_mode() == "NORMAL"


def test_async_move_l_reports_progress_and_arrives(robot, fake_ur):
    start = robot.tcp_pose()
    target = start.copy()
    target[2] -= 0.08
    t0 = time.monotonic()
    robot.move_l(target, speed=0.2, accel=1.0)
    assert time.monotonic() - t0 < 0.5, "an asynchronous move returns at once"
    assert not robot.motion_done()
    progress = []
    while not robot.motion_done():
        progress.append(robot.progress())
        time.sleep(0.01)
    elapsed = time.monotonic() - t0
    # trapezoid: 0.08 m at 0.2 m/s with 1 m/s² takes 0.08/0.2 + 0.2/1 = 0.6 s
    assert 0.5 < elapsed < 1.2
    assert progress[0] < 0.3 and max(progress) > 0.7
    assert all(b >= a - 1e-6 for a, b in zip(progress, progress[1:])), "progress never goes back"
    assert robot.progress() == 1.0
    dp, _ = pose_error(fake_ur.state()["tcp_pose"], target)
    assert dp < 1e-6


def test_sync_move_j_blocks_until_there(robot, fake_ur):
    q = np.array(HOME_Q)
    q[0] += 0.3
    t0 = time.monotonic()
    robot.move_j(q, speed=1.0, accel=3.0, asynchronous=False)
    assert time.monotonic() - t0 > 0.3  # 0.3 rad at 1 rad/s with 3 rad/s² takes 0.63 s
    assert np.allclose(fake_ur.state()["q"], q, atol=1e-9)
    assert robot.motion_done()


def test_unreachable_and_outside_workspace_refused_before_anything_moves(robot, fake_ur):
    before = fake_ur.state()["q"]
    with pytest.raises(UnreachableError):
        robot.move_l([0.0, 0.0, 0.5, 0.0, np.pi, 0.0])  # wrist centre on the base axis: no IK solution
    with pytest.raises(SafetyError, match="outside the workspace"):
        robot.move_l([0.3, -0.4, 1.5, 0.0, np.pi, 0.0])
    assert fake_ur.state()["q"] == before and not fake_ur.state()["moving"]


def test_speed_l_then_stop_decelerates(robot, fake_ur):
    p0 = robot.tcp_pose()
    x0 = p0[0]
    t0 = time.monotonic()
    robot.speed_l([0.05, 0.0, 0.0, 0.0, 0.0, 0.0], accel=0.5)
    time.sleep(0.3)
    assert not robot.motion_done()
    robot.stop_l(decel=0.5)
    cruise = time.monotonic() - t0
    wait_done(robot, 2.0)
    travelled = fake_ur.state()["tcp_pose"][0] - x0
    # 0.1 s ramp to 0.05 m/s (2.5 mm), cruise, then braking 0.05²/(2·0.5) = 2.5 mm
    assert 0.05 * (cruise - 0.1) < travelled < 0.05 * cruise + 0.003
    assert fake_ur.state()["tcp_pose"][1:3] == pytest.approx(p0[1:3], abs=1e-6)  # along x only
    assert not fake_ur.state()["moving"]


def test_servo_l_tracks_a_stream_of_targets(robot, fake_ur):
    pose = robot.tcp_pose()
    for _ in range(40):
        pose = pose.copy()
        pose[1] += 0.0005
        robot.servo_l(pose, time=0.008, lookahead_time=0.05)
        time.sleep(0.008)
    time.sleep(0.2)
    robot.stop_l()
    wait_done(robot, 2.0)
    dp, _ = pose_error(fake_ur.state()["tcp_pose"], pose)
    assert dp < 0.002  # 2 cm commanded in 40 steps, followed within 2 mm


def test_force_reading_zeroing_and_contact(robot, fake_ur):
    fake_ur.request("wrench", wrench=[1.0, 0.0, -12.0, 0.0, 0.0, 0.1])
    eventually(lambda: np.allclose(robot.tcp_force(), [1.0, 0.0, -12.0, 0.0, 0.0, 0.1], atol=1e-9))
    robot.zero_ft_sensor()
    eventually(lambda: np.allclose(robot.tcp_force(), 0.0, atol=1e-9))
    fake_ur.request("wrench", wrench=[0.0] * 6)
    z0 = robot.tcp_pose()[2]
    fake_ur.request("contact", z=z0 - 0.01, stiffness=2000.0)  # a surface 1 cm below the TCP
    target = robot.tcp_pose()
    target[2] = z0 - 0.012
    robot.move_l(target, speed=0.05, accel=0.5, asynchronous=False)
    # 2 mm into a 2000 N/m surface pushes 4 N up (the sensor was zeroed at +12 N down: reads 16 N)
    eventually(lambda: abs(robot.tcp_force()[2] - 16.0) < 0.1)


def test_digital_io(robot, fake_ur):
    robot.set_digital_out(3, True)
    eventually(lambda: fake_ur.state()["digital_out"] == 1 << 3)
    robot.set_digital_out(3, False)
    eventually(lambda: fake_ur.state()["digital_out"] == 0)
    fake_ur.request("digital_in", bits=0b100)
    eventually(lambda: robot.digital_in(2))
    assert not robot.digital_in(1)


def _long_move(robot):
    target = robot.tcp_pose()
    target[0] -= 0.2
    robot.move_l(target, speed=0.1, accel=0.5)
    time.sleep(0.1)
    assert not robot.motion_done()


def test_protective_stop_during_a_move_fails_cleanly_and_recovers(robot, fake_ur):
    _long_move(robot)
    fake_ur.fault("protective_stop")
    t0 = time.monotonic()
    with pytest.raises(DeviceError, match="protective stop") as err:
        while True:
            robot.motion_done()
            time.sleep(0.005)
    assert time.monotonic() - t0 < 1.0
    assert "\n" not in str(err.value) and str(err.value).startswith("robot: ")
    assert robot.protective_stopped()
    assert robot.safety_mode() == "PROTECTIVE_STOP" and robot.robot_mode() == "IDLE"
    assert not fake_ur.state()["moving"]
    with pytest.raises(DeviceError, match="protective stop"):
        robot.move_l(robot.tcp_pose())
    robot.recover()  # unlock + upload the script again
    target = robot.tcp_pose()
    target[2] += 0.01
    robot.move_l(target, asynchronous=False)
    assert pose_error(fake_ur.state()["tcp_pose"], target)[0] < 1e-6


def test_a_move_that_ends_short_of_its_target_is_never_done(robot, fake_ur):
    _long_move(robot)
    fake_ur.fault("halt")  # progress says finished, no safety bit says why
    with pytest.raises(DeviceError, match=r"stopped \d+\.\d mm short of its target"):
        for _ in range(400):
            robot.motion_done()
            time.sleep(0.005)


def test_emergency_stop_raises_emergency_stop(robot, fake_ur):
    _long_move(robot)
    fake_ur.fault("estop")
    with pytest.raises(EmergencyStop, match="emergency stop"):
        for _ in range(200):
            robot.motion_done()
            time.sleep(0.005)
    assert robot.emergency_stopped()
    assert robot.safety_mode() == "ROBOT_EMERGENCY_STOP" and robot.robot_mode() == "POWER_OFF"
    robot.stop_l()  # stopping an e-stopped arm is a no-op, not another error


def test_stopped_script_fails_commands_until_reconnected(robot, fake_ur):
    fake_ur.fault("stop_script")
    eventually(lambda: robot._state(fresh=True)["runtime"] != 2)
    with pytest.raises(DeviceError, match="script is not running"):
        robot.move_l(robot.tcp_pose())
    robot.reconnect()
    target = robot.tcp_pose()
    target[1] += 0.01
    robot.move_l(target, asynchronous=False)
    assert pose_error(fake_ur.state()["tcp_pose"], target)[0] < 1e-6


def test_dropped_connection_is_a_device_error_within_the_deadline(robot, fake_ur):
    fake_ur.fault("drop")
    t0 = time.monotonic()
    with pytest.raises(DeviceError) as err:
        for _ in range(2000):
            robot.tcp_pose()
            robot.motion_done()
            time.sleep(0.005)
    assert time.monotonic() - t0 < 4.0
    assert "127.0.0." in str(err.value)
    assert not robot.is_connected or isinstance(err.value, DeviceTimeout)


def test_silent_controller_times_out_instead_of_hanging(robot, fake_ur):
    fake_ur.fault("silent")
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="no new state|no answer"):
        for _ in range(2000):
            robot.tcp_pose()
            time.sleep(0.01)
    assert time.monotonic() - t0 < 2.5  # stale_after_s 0.5 (command_timeout_s 2)
    t0 = time.monotonic()
    with pytest.raises(DeviceError):
        robot.move_l(robot.tcp_pose())
    assert time.monotonic() - t0 < 3.0


def test_slow_controller_times_out(robot, fake_ur):
    fake_ur.fault("slow", seconds=1.5)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout):
        for _ in range(2000):
            robot.tcp_pose()
            time.sleep(0.01)
    assert time.monotonic() - t0 < 3.0


@pytest.fixture
def silent_listener():
    """A listener on 127.0.0.N:30004 that accepts and never says a word (ur_rtde's constructor hangs on it)."""
    with listen_silently(30004, range(200, 254)) as host:
        yield host


def test_connect_to_a_silent_listener_fails_within_its_deadline(silent_listener):
    r = make_robot(silent_listener, connect_timeout_s=1.5)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="does not speak the protocol") as err:
        r.connect()
    assert time.monotonic() - t0 < 2.5
    assert silent_listener in str(err.value) and "\n" not in str(err.value)
    assert not r.is_connected


def test_connect_with_nothing_listening_fails_fast():
    r = make_robot("127.0.0.254", connect_timeout_s=5.0)
    t0 = time.monotonic()
    with pytest.raises(DeviceError, match="cannot connect to the UR controller at 127.0.0.254"):
        r.connect()
    assert time.monotonic() - t0 < 4.0  # refused at once; the rest is starting the driver process


def test_config_errors_name_the_file_and_key(tmp_path):
    def cfg(**robot):
        c = CellConfig(name="t", robot=DeviceSpec(type="ur", **robot), gripper=DeviceSpec(type="robotiq"))
        c._path = tmp_path / "cell.yaml"
        return c

    with pytest.raises(ConfigError, match=r"cell.yaml: robot.host: <robot controller IP> is a placeholder"):
        ur.build(cfg(host="<robot controller IP>").robot, cfg(host="<robot controller IP>"))
    c = cfg(host="10.0.0.7", speed=3)
    with pytest.raises(ConfigError, match=r"cell.yaml: robot.speed: unknown key"):
        ur.build(c.robot, c)
    c = cfg(host="not a host!")
    with pytest.raises(ConfigError, match=r"robot.host: 'not a host!' is not an IP address"):
        ur.build(c.robot, c)


class _MoveDown(Skill):
    """A test skill: move the TCP down and wait (what skills/move_to does, without the registry)."""

    skill_name = "test_move_down"

    class Params(BaseModel):
        dz: float = 0.15

    def run(self):
        target = self.cell.robot.tcp_pose()
        target[2] -= self.params.dz
        yield from self.move_and_wait(target, speed=0.1, accel=0.5, timeout=10.0)


def test_a_protective_stop_fails_the_skill_with_device_fault(robot, fake_ur):
    cell = Cell(config=CellConfig(name="fake", robot=DeviceSpec(type="ur"), gripper=DeviceSpec(type="robotiq")),
                robot=robot, gripper=None, cameras={}, operator=None, clock=RealClock())
    skill = _MoveDown()
    skill.setup(cell=cell)
    tree = py_trees.trees.BehaviourTree(skill)
    tree.tick()
    assert skill.status == Status.RUNNING
    time.sleep(0.2)
    fake_ur.fault("protective_stop")
    for _ in range(200):
        tree.tick()
        if skill.status != Status.RUNNING:
            break
        time.sleep(0.01)
    assert skill.status == Status.FAILURE
    assert skill.record.cause == "device_fault" and "protective stop" in skill.record.message


def test_a_killed_parent_does_not_leave_a_move_running(tmp_path, fake_ur):
    """The driver process stops the arm when its parent dies mid-move (SIGKILL: no cleanup ran)."""
    script = tmp_path / "parent.py"
    script.write_text(
        "import os, sys, time\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from fixtures.fake_ur import make_robot\n"
        "r = make_robot(sys.argv[1]); r.connect()\n"
        "t = r.tcp_pose(); t[0] -= 0.2\n"
        "r.move_l(t, 0.05, 0.5)\n"
        "time.sleep(0.3)\n"
        "os.kill(os.getpid(), 9)\n")
    fake_ur.clear()
    res = subprocess.run([sys.executable, str(script), fake_ur.host], capture_output=True, timeout=30)
    assert res.returncode == -9
    # a 0.2 m move at 0.05 m/s would take 4 s; the driver saw its pipe close and sent stopL
    eventually(lambda: not fake_ur.state()["moving"], timeout=2.0)
