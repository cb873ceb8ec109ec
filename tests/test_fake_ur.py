"""The fake UR controller itself (wire format, motion profile, dashboard, gripper socket, CLI), and the judged
end-to-end run: recipes/smoke.yaml on the fake-UR cell (real ur_rtde + Robotiq clients, replayed cameras),
clean, and with faults injected mid-run."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from cell.lifecycle import CellLifecycle
from cell.recipes import load_recipe
from cell.runner import AttemptFinished, Runner
from cell.sim.fake_ur import rtde_wire as w
from cell.sim.fake_ur.arm import Arm, Profile
from cell.sim.fake_ur.control import start_fake
from cell.sim.fake_ur.gripper import RobotiqModel
from cell.store import Store
from fixtures.fake_ur import fake_cell_config, fake_ur, reset_fake  # noqa: F401 (fixture)

pytestmark = pytest.mark.timeout(90)
ROOT = Path(__file__).resolve().parent.parent


# --- wire format and models (no sockets) ------------------------------------------------------

def test_types_follow_the_clients_table():
    assert w.output_type("runtime_state") == "UINT32" and w.output_type("safety_status_bits") == "UINT32"
    assert w.output_type("actual_digital_input_bits") == "UINT64"
    assert w.output_type("joint_mode") == "VECTOR6INT32" and w.output_type("actual_tool_accelerometer") == "VECTOR3D"
    assert w.output_type("actual_TCP_pose") == "VECTOR6D" and w.output_type("output_int_register_47") == "INT32"
    assert w.output_type("output_int_register_48") is None and w.output_type("no_such_thing") is None
    assert w.input_type("input_double_register_5") == "DOUBLE" and w.input_type("output_int_register_0") is None
    assert w.parse_names(b"timestamp,actual_q,") == ["timestamp", "actual_q"]


def test_pack_unpack_round_trip():
    types = ["DOUBLE", "VECTOR6D", "UINT32", "VECTOR6INT32", "BOOL"]
    fmt = w.recipe_format(types)
    values = [1.5, (1, 2, 3, 4, 5, 6), 7, (-1, 0, 1, 2, 3, 4), True]
    payload = w.pack_values(fmt, 3, types, values)
    assert payload[0] == 3 and len(payload) == 1 + 8 + 48 + 4 + 24 + 1
    assert w.unpack_values(fmt, types, payload) == [1.5, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), 7, (-1, 0, 1, 2, 3, 4), True]
    assert w.message(w.START) == b"\x00\x03S"


@pytest.mark.parametrize("length,v,a,duration", [(0.1, 0.25, 1.2, 0.1 / 0.25 + 0.25 / 1.2),  # trapezoid
                                                  (0.01, 0.25, 1.2, 2 * np.sqrt(0.01 / 1.2))])  # triangle
def test_trapezoidal_profile(length, v, a, duration):
    p = Profile.trapezoid(0.0, length, v, a)
    assert p.duration == pytest.approx(duration)
    s_end, v_end = p.at(p.duration + 1.0)
    assert s_end == pytest.approx(length) and v_end == 0.0
    s_mid, v_mid = p.at(p.duration / 2)
    assert s_mid == pytest.approx(length / 2) and v_mid <= v + 1e-9
    b = Profile.brake(0.0, 0.0, 0.2, 1.0)
    assert b.at(10.0)[0] == pytest.approx(0.2 ** 2 / 2)  # stopping distance v²/2a


def test_arm_move_ends_on_target_and_async_register_counts():
    arm = Arm()
    start = arm.tcp_pose()
    target = start.copy()
    target[2] -= 0.05
    arm.move_l(target, 0.5, 2.0, asynchronous=True)
    reg = arm.async_register
    assert reg & 0x8000 and (reg >> 24) == 1  # running, operation 1
    arm.update(arm.t_last + 5.0)
    assert not arm.moving and not arm.async_register & 0x8000
    assert np.allclose(arm.tcp_pose(), target, atol=1e-9)


def test_gripper_model_stops_on_an_object():
    g = RobotiqModel(activation_time=0.0)
    assert g.set([("ACT", 1)]) and g.get("STA") == 3
    g.set_object(0.02)
    g.set([("POS", 255), ("SPE", 255), ("FOR", 100), ("GTO", 1)])
    g.t_last -= 10.0  # let ten seconds pass
    assert g.get("OBJ") == 2 and g.width() == pytest.approx(0.02, abs=1e-3)
    assert not g.set([("STA", 1)])  # read-only


def test_fake_refuses_a_non_loopback_host():
    res = subprocess.run([sys.executable, "-m", "cell.sim.fake_ur", "--host", "10.1.2.3"], capture_output=True,
                         text=True, timeout=30)
    assert res.returncode == 2 and "loopback addresses only" in res.stderr


# --- the running fake, raw sockets --------------------------------------------------------------

def test_dashboard_and_robotiq_speak_their_text_protocols(fake_ur):
    reset_fake(fake_ur)
    with socket.create_connection((fake_ur.host, 29999), timeout=3) as s:
        f = s.makefile("rwb")
        assert b"Dashboard Server" in f.readline()
        for cmd, reply in [("PolyscopeVersion", "URSoftware 5.11.6"), ("is in remote control", "true"),
                           ("safetystatus", "Safetystatus: NORMAL"), ("robotmode", "Robotmode: RUNNING"),
                           ("frobnicate", "could not understand")]:
            f.write(cmd.encode() + b"\n")
            f.flush()
            assert reply in f.readline().decode()
    with socket.create_connection((fake_ur.host, 63352), timeout=3) as s:
        s.sendall(b"SET ACT 1\n")
        assert s.recv(1024) == b"ack"
        s.sendall(b"GET FLT\n")
        assert s.recv(1024) == b"FLT 0\n"
        s.sendall(b"SET STA 3\n")
        assert s.recv(1024) == b"?"


def test_drop_closes_every_port_until_cleared(fake_ur):
    reset_fake(fake_ur)
    fake_ur.fault("drop")
    with pytest.raises(OSError):
        socket.create_connection((fake_ur.host, 30004), timeout=1).close()
    fake_ur.clear()
    socket.create_connection((fake_ur.host, 30004), timeout=1).close()


def test_cli_serves_a_fake_until_interrupted():
    from cell.sim.fake_ur.control import _ports_free

    host = next(f"127.0.0.{n}" for n in range(160, 180) if _ports_free(f"127.0.0.{n}"))
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "cell"), "sim", "fake-ur", "--host", host],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        with socket.create_connection((host, 29999), timeout=3) as s:
            assert b"Dashboard Server" in s.makefile("rb").readline()
    finally:
        proc.send_signal(2)  # Ctrl-C
        code = proc.wait(10)
    assert code == 0, proc.stderr.read()


def test_cli_serves_a_fake_and_refuses_a_taken_address(fake_ur):
    # the address the module's fake holds: a second fake there must fail with one line, exit 2
    res = subprocess.run([str(ROOT / ".venv" / "bin" / "cell"), "sim", "fake-ur", "--host", fake_ur.host],
                         capture_output=True, text=True, timeout=30)
    assert res.returncode == 2 and f"cannot serve on {fake_ur.host}" in res.stderr
    assert "Traceback" not in res.stderr


# --- end to end: the smoke recipe on the fake-UR cell ----------------------------------------------

def run_smoke(tmp_path, host, on_attempt=None, lifecycle=None):
    store = Store(tmp_path / "cell.db")
    recipe = load_recipe(ROOT / "recipes" / "smoke.yaml", overrides={"speed": 0.5, "settle_s": 0.2})

    def on_event(ev):
        if on_attempt and isinstance(ev, AttemptFinished):
            on_attempt(ev.record)

    runner = Runner(recipe, store=store, cell_ref=fake_cell_config(tmp_path, host), trials=1, on_event=on_event,
                    lifecycle=lifecycle, tick_events=False)
    summary = runner.run()
    return summary, store, runner


def test_smoke_recipe_end_to_end_on_the_fake_controller(tmp_path, fake_ur):
    reset_fake(fake_ur)
    summary, store, runner = run_smoke(tmp_path, fake_ur.host)
    assert summary["successes"] == 1, summary
    [run] = summary["runs"]
    rows = list(store.db.query("SELECT skill, outcome FROM attempts WHERE run = ? ORDER BY seq",
                               [run["id"]]))
    assert [r["skill"] for r in rows] == ["move_to", "gripper", "capture", "capture", "capture", "move_to",
                                          "gripper", "wait", "move_to"]
    assert all(r["outcome"] == "success" for r in rows)
    arts = [p for (p,) in store.db.execute("SELECT path FROM artifacts WHERE run = ?", [run["id"]]).fetchall()]
    assert len(arts) == 3 and all(Path(p).stat().st_size > 1000 for p in arts)
    # the fake controller's own account: the arm is back home (TCP 15 cm below the flange)
    truth = fake_ur.state()
    home = yaml.safe_load((ROOT / "recipes" / "cells" / "fake_ur.yaml").read_text())["poses"]["home"]
    from cell.kinematics import fk_pose
    assert np.allclose(fk_pose(truth["q"], [0, 0, 0.15, 0, 0, 0])[:3], home[:3], atol=1e-4)
    assert truth["gripper_pos"] == 255  # closed last (no object)
    store.close()


@pytest.mark.parametrize("fault,expect_message", [("protective_stop", "protective stop"),
                                                  ("stop_script", "script is not running"),
                                                  ("silent", "no new state|no answer"),
                                                  ("slow", "no new state|no answer"),
                                                  ("drop", "lost|no answer|died")])
def test_a_fault_mid_run_fails_the_skill_and_faults_the_cell(tmp_path, fake_ur, fault, expect_message):
    reset_fake(fake_ur)
    injected = threading.Event()

    def on_attempt(record):
        if record.node_path.endswith("capture top") and not injected.is_set():
            injected.set()  # during "go above warehouse", which starts next
            kwargs = {"seconds": 1.5} if fault == "slow" else {}
            threading.Timer(0.15, fake_ur.fault, args=(fault,), kwargs=kwargs).start()

    lifecycle = CellLifecycle()
    t0 = time.monotonic()
    summary, store, runner = run_smoke(tmp_path, fake_ur.host, on_attempt, lifecycle)
    assert time.monotonic() - t0 < 40
    [run] = summary["runs"]
    assert run["outcome"] == "failure" and run["failure_cause"] == "device_fault", run
    assert lifecycle.state == "faulted"
    failed = list(store.db.query("SELECT node_path, cause, message FROM attempts WHERE run = ? AND outcome = 'failure'",
                                 [run["id"]]))
    assert failed and failed[-1]["cause"] == "device_fault"
    import re
    assert re.search(expect_message, failed[-1]["message"]), failed[-1]["message"]
    assert "Traceback" not in failed[-1]["message"]
    store.close()
    fake_ur.clear()


def test_an_estop_mid_run_ends_it_estopped(tmp_path, fake_ur):
    reset_fake(fake_ur)

    def on_attempt(record):
        if record.node_path.endswith("capture top"):
            threading.Timer(0.15, fake_ur.fault, args=("estop",)).start()

    lifecycle = CellLifecycle()
    summary, store, _ = run_smoke(tmp_path, fake_ur.host, on_attempt, lifecycle)
    [run] = summary["runs"]
    assert run["outcome"] == "estopped" and lifecycle.state == "estopped"
    assert not fake_ur.state()["moving"]
    store.close()
    fake_ur.clear()


def test_a_second_fake_on_another_alias_is_independent(fake_ur):
    other = start_fake()
    try:
        assert other.host != fake_ur.host
        other.fault("estop")
        assert other.state()["estop"] and not fake_ur.state()["estop"]
    finally:
        other.stop()
