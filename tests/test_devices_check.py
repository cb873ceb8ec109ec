"""`cell devices check`: one status line per device, a deadline per device, exit 1 with the reason, never hangs."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from cell.cli import cli
from cell.devices.console import ConsoleOperator, ask_stdin
from fixtures.fake_ur import fake_cell_config, fake_ur, reset_fake  # noqa: F401 (fixture)
from fixtures.silent_listener import silent_listener

pytestmark = pytest.mark.timeout(60)
ROOT = Path(__file__).resolve().parent.parent


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def silent_rtde():
    """127.0.0.N with a listener on 30004 that accepts and never speaks, and nothing on the other ports."""
    with silent_listener(30004, range(180, 200)) as host:
        yield host


def write_cell(tmp_path: Path, host: str, **robot) -> Path:
    data = {"name": "check-test", "robot": {"type": "ur", "host": host, **robot},
            "gripper": {"type": "robotiq", "timeout_s": 1.0}, "operator": {"type": "console"}}
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_check_against_a_silent_listener_fails_within_its_deadline(tmp_path, silent_rtde):
    cell = write_cell(tmp_path, silent_rtde, connect_timeout_s=1.5)
    t0 = time.monotonic()
    res = invoke("devices", "check", "--cell", cell, "--deadline", 3)
    elapsed = time.monotonic() - t0
    assert res.exit_code == 1
    assert elapsed < 8.0, f"took {elapsed:.1f} s"
    lines = res.output.splitlines()
    robot = next(line for line in lines if " robot " in line)
    assert robot.startswith("FAIL") and "does not speak the protocol" in robot and silent_rtde in robot
    gripper = next(line for line in lines if " gripper " in line)
    assert gripper.startswith("FAIL") and "Robotiq socket" in gripper
    assert next(line for line in lines if " operator " in line).startswith("ok")
    assert "error: 2 of 3 devices" in res.output and "robot, gripper" in res.output
    assert "Traceback" not in res.output


def test_check_against_the_fake_controller_passes(tmp_path, fake_ur):
    reset_fake(fake_ur)
    res = invoke("devices", "check", "--cell", fake_cell_config(tmp_path, fake_ur.host))
    assert res.exit_code == 0, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 6 and all(line.startswith("ok") for line in lines)
    assert "PolyScope 5.11.6" in lines[0] and "Robotiq 2F-85" in lines[1]
    assert fake_ur.state()["gripper_sta"] == 0  # checked, not activated: nothing moved


def test_placeholders_of_the_real_cell_config_are_named(tmp_path):
    t0 = time.monotonic()
    res = invoke("devices", "check", "--cell", "ur5e_oak")
    assert res.exit_code == 1 and time.monotonic() - t0 < 15
    out = res.output
    for key in ("robot.host", "cameras.gripper.serial", "cameras.gripper.T_tcp_cam", "cameras.side.T_base_cam",
                "cameras.top.serial"):
        assert f"{key}: <" in out and "is a placeholder" in out, key
    gripper = next(line for line in out.splitlines() if " gripper " in line)
    assert "robot.host" in gripper and "placeholder" in gripper  # no lookup of a placeholder address


def test_unknown_cell_is_one_line():
    res = invoke("devices", "check", "--cell", "no_such_cell")
    assert res.exit_code == 1 and res.output.count("\n") == 1 and "cell config not found" in res.output


def test_console_operator_uses_the_hooked_handler_then_the_terminal(tmp_path):
    op = ConsoleOperator()
    asked = []
    ConsoleOperator.set_handler(lambda q: asked.append(q) or True)
    try:
        assert op.secure("terminal_1") is True
        assert asked == ["Secure the wire in terminal_1 with the screwdriver, then confirm"]
        assert "asks on the UI" in op.status()
    finally:
        ConsoleOperator.set_handler(None)

    class Tty:  # a terminal that answers
        closed = False

        def __init__(self, text):
            self.text = text

        def isatty(self):
            return True

        def readline(self):
            return self.text

        def fileno(self):
            raise OSError

    out = (tmp_path / "out.txt").open("w")
    assert ask_stdin("secure?", stream=Tty("y\n"), out=out) is True
    assert ask_stdin("secure?", stream=Tty("n\n"), out=out) is False
    assert op.answers == [("terminal_1", True)]

    class NoTty(Tty):
        def isatty(self):
            return False

    assert ask_stdin("secure?", stream=NoTty("y\n"), out=out) is False  # unattended: no, never a hang
