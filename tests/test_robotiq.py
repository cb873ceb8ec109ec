"""The Robotiq socket client (cell/devices/robotiq.py) against the fake controller's gripper (port 63352)."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from cell.config import CellConfig, DeviceSpec
from cell.devices import robotiq
from cell.devices.robotiq import RobotiqConfig, RobotiqGripper
from cell.errors import ConfigError, DeviceError, DeviceTimeout, SafetyError
from fixtures.fake_ur import eventually, fake_ur  # noqa: F401 (fixture)

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def gripper(fake_ur):
    fake_ur.clear()
    fake_ur.request("object", width=None)
    g = RobotiqGripper(RobotiqConfig(type="robotiq", timeout_s=1.0, activation_timeout_s=2.0), fake_ur.host)
    g.connect()
    yield g
    g.disconnect()


def wait_done(g, timeout=3.0):
    eventually(g.motion_done, timeout, "gripper move did not finish", poll_s=0.01)


def test_activate_open_close_and_width(gripper, fake_ur):
    gripper.activate()
    assert "active" in gripper.status() and "no fault" in gripper.status()
    gripper.open()
    wait_done(gripper)
    assert gripper.width() == pytest.approx(0.085, abs=0.001)
    t0 = time.monotonic()
    gripper.move(0.040, speed=0.15, force=50)
    assert not gripper.motion_done()  # asynchronous: returns while the fingers travel
    wait_done(gripper)
    assert 0.2 < time.monotonic() - t0 < 1.5  # 45 mm at 150 mm/s ≈ 0.3 s
    assert gripper.width() == pytest.approx(0.040, abs=0.0005)
    assert fake_ur.state()["gripper_width"] == pytest.approx(0.040, abs=0.0005)
    assert not gripper.object_detected()


def test_closing_on_an_object_detects_it(gripper, fake_ur):
    gripper.activate()
    gripper.open()
    wait_done(gripper)
    fake_ur.request("object", width=0.012)  # a 12 mm connector between the fingers
    gripper.close(speed=0.1, force=40)
    wait_done(gripper)
    assert gripper.object_detected()
    assert gripper.width() == pytest.approx(0.012, abs=0.0005)
    fake_ur.request("object", width=None)
    gripper.open()
    wait_done(gripper)
    assert not gripper.object_detected()


def test_move_before_activation_reports_the_fault(gripper, fake_ur):
    gripper._set(ACT=0)  # reset: the gripper forgets its activation
    with pytest.raises(DeviceError, match="0x07: the activation bit must be set"):
        gripper.move(0.02)
    gripper.activate()  # activation clears the fault
    gripper.move(0.03)
    wait_done(gripper)


def test_injected_fault_fails_motion_with_its_name(gripper, fake_ur):
    gripper.activate()
    gripper.move(0.02)
    fake_ur.fault("gripper_fault", code=0x0E)
    with pytest.raises(DeviceError, match="0x0E: overcurrent"):
        wait_done(gripper)
    assert "FAULT 0x0E" in gripper.status()


def test_silent_gripper_times_out(gripper, fake_ur):
    gripper.activate()
    fake_ur.fault("gripper_silent")
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="did not answer GET within 1 s"):
        gripper.width()
    assert time.monotonic() - t0 < 2.0
    assert not gripper.is_connected


def test_negative_width_is_refused_by_safety(gripper):
    with pytest.raises(SafetyError):
        gripper.move(-0.01)


def test_nothing_listening_and_silent_port():
    g = RobotiqGripper(RobotiqConfig(type="robotiq", timeout_s=0.5), "127.0.0.253")
    with pytest.raises(DeviceError, match="cannot connect to the Robotiq socket at 127.0.0.253:63352"):
        g.connect()
    # a port that accepts and never answers: connect fails on the first request, within the deadline
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    held = []
    threading.Thread(target=lambda: held.append(s.accept()[0]), daemon=True).start()
    g = RobotiqGripper(RobotiqConfig(type="robotiq", port=s.getsockname()[1], timeout_s=0.5), "127.0.0.1")
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout):
        g.connect()
    assert time.monotonic() - t0 < 1.5
    for c in held:
        c.close()
    s.close()


def test_build_takes_the_robots_host_and_names_bad_keys(tmp_path, fake_ur):
    cfg = CellConfig(name="t", robot=DeviceSpec(type="ur"), gripper=DeviceSpec(type="robotiq", force=3))
    cfg._path = tmp_path / "cell.yaml"
    with pytest.raises(ConfigError, match=r"cell.yaml: gripper.force: unknown key"):
        robotiq.build(cfg.gripper, cfg)
    cfg = CellConfig(name="t", robot=DeviceSpec(type="ur"), gripper=DeviceSpec(type="robotiq"))
    with pytest.raises(ConfigError, match="gripper.host: not set"):
        robotiq.build(cfg.gripper, cfg)

    class _Robot:
        class cfg:
            host = fake_ur.host

    fake_ur.clear()
    g = robotiq.build(cfg.gripper, cfg, robot=_Robot())
    assert g.host == fake_ur.host and g._get("STA") == 3  # connected and activated
    g.disconnect()
