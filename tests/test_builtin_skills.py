"""The built-in skills on the fake cell, ticked by hand: results, measurements, causes, artifacts."""

import cv2
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from fake_cell import open_fake_cell
from skills import keys
from skills.base import _NullSink
from skills.capture import Capture
from skills.gripper import GripperSkill
from skills.move_to import MoveTo
from skills.registry import all_skills
from skills.wait import Wait


def tick_until_done(skill, cell, max_ticks=5000, dt=0.02):
    sink = _NullSink()
    skill.setup(cell=cell, sink=sink)
    statuses = []
    for _ in range(max_ticks):
        skill.tick_once()
        statuses.append(skill.status)
        if skill.status in (Status.SUCCESS, Status.FAILURE):
            break
        cell.clock.advance(dt)
    return statuses, sink.records


def test_builtins_are_registered_with_params_and_docs():
    reg = all_skills()
    for name in ("move_to", "gripper", "wait", "capture"):
        assert name in reg and reg[name].__doc__ and reg[name].Params.model_fields


def test_move_to_reaches_the_named_pose_over_several_ticks(tmp_path):
    cell = open_fake_cell(tmp_path)
    statuses, [rec] = tick_until_done(MoveTo({"pose": "above", "speed": 0.1}), cell)
    # 0.1732 m at 0.1 m/s = 1.73 s = 87 ticks of 20 ms, RUNNING until then
    assert statuses[-1] == Status.SUCCESS and 80 <= len(statuses) <= 95
    assert set(statuses[:-1]) == {Status.RUNNING}
    assert rec.outcome == "success" and rec.measurements["position_error_m"] < 1e-9
    assert np.allclose(rec.measurements["tcp_pose"], cell.pose("above"))
    assert rec.ended - rec.started == pytest.approx(len(statuses) * 0.02 - 0.02, abs=0.001)
    assert cell.robot.commands[0][0] == "move_l" and cell.robot.commands[0][2] == pytest.approx(0.1)


def test_move_to_causes(tmp_path):
    _, [rec] = tick_until_done(MoveTo({"pose": "nowhere"}), open_fake_cell(tmp_path))
    assert rec.cause == "unknown_pose" and "home" in rec.message  # names the poses that exist
    _, [rec] = tick_until_done(MoveTo({"pose": "above", "timeout": 0.5}), open_fake_cell(tmp_path, stuck=True))
    assert rec.cause == "timeout" and rec.ended == pytest.approx(0.52, abs=0.021)
    _, [rec] = tick_until_done(MoveTo({"pose": "above"}), open_fake_cell(tmp_path, stop_short_m=0.02))
    assert rec.cause == "not_reached" and rec.measurements["position_error_m"] == pytest.approx(0.02)


def test_move_to_speed_is_clamped_by_the_cell_limits(tmp_path):
    cell = open_fake_cell(tmp_path)
    tick_until_done(MoveTo({"pose": "above", "speed": 5.0}), cell)
    assert cell.robot.commands[0][2] == pytest.approx(cell.robot.limits.max_linear_speed)


def test_gripper_open_close_measures_width_and_object(tmp_path):
    cell = open_fake_cell(tmp_path, object_width=0.012)
    _, [rec] = tick_until_done(GripperSkill({"action": "open"}), cell)
    assert rec.outcome == "success" and rec.measurements["width_m"] == pytest.approx(0.05)
    assert rec.measurements["object_detected"] is False
    _, [rec] = tick_until_done(GripperSkill({"action": "close", "expect_object": True}), cell)
    assert rec.outcome == "success" and rec.measurements["width_m"] == pytest.approx(0.012)
    assert rec.measurements["object_detected"] is True
    _, [rec] = tick_until_done(GripperSkill({"action": "open", "width": 0.03}), cell)
    assert rec.measurements["width_m"] == pytest.approx(0.03)


def test_gripper_expectations_fail_with_their_causes(tmp_path):
    _, [rec] = tick_until_done(GripperSkill({"action": "close", "expect_object": True}), open_fake_cell(tmp_path))
    assert rec.outcome == "failure" and rec.cause == "no_object"
    cell = open_fake_cell(tmp_path, object_width=0.01)
    tick_until_done(GripperSkill({"action": "open"}), cell)
    _, [rec] = tick_until_done(GripperSkill({"action": "close", "expect_object": False}), cell)
    assert rec.cause == "unexpected_object"


def test_wait_uses_the_cell_clock(tmp_path):
    cell = open_fake_cell(tmp_path)
    statuses, [rec] = tick_until_done(Wait({"seconds": 0.3}), cell)
    assert len(statuses) == 16 and statuses[-1] == Status.SUCCESS  # 15 steps of 20 ms, then done
    assert rec.measurements["waited_s"] == pytest.approx(0.3)
    _, [rec] = tick_until_done(Wait({"seconds": 0}), cell)
    assert rec.outcome == "success"


def test_capture_saves_png_and_shares_the_frame(tmp_path):
    py_trees.blackboard.Blackboard.storage.clear()
    cell = open_fake_cell(tmp_path)
    cell.clock.advance(0.5)
    statuses, [rec] = tick_until_done(Capture({"camera": "side", "depth": True}), cell)
    assert statuses == [Status.SUCCESS]
    assert rec.measurements == {"camera": "side", "width": 48, "height": 32, "stamp": 0.5, "has_depth": True}
    (k1, rgb_path), (k2, depth_path) = rec.artifacts
    assert (k1, k2) == ("rgb", "depth")
    bgr = cv2.imread(rgb_path)
    assert bgr.shape == (32, 48, 3) and bgr[0, -1, 2] == 255  # red ramp along x survives the RGB→BGR write
    depth = cv2.imread(depth_path, cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and np.all(depth == 500)  # 0.5 m in mm
    tick_until_done(Capture({"camera": "gripper"}), cell)
    frames = py_trees.blackboard.Blackboard.get(keys.LAST_FRAME)
    assert set(frames) == {"side", "gripper"} and frames["side"].stamp == 0.5


def test_capture_causes(tmp_path):
    _, [rec] = tick_until_done(Capture({"camera": "top"}), open_fake_cell(tmp_path))
    assert rec.cause == "no_camera" and "gripper, side" in rec.message
    _, [rec] = tick_until_done(Capture({"camera": "side"}), open_fake_cell(tmp_path, failing_cameras=("side",)))
    assert rec.cause == "device_fault"


@pytest.mark.parametrize("cls, params", [
    (MoveTo, {"pose": "home", "speed": 0}), (MoveTo, {"pose": "home", "sped": 1}),
    (GripperSkill, {"action": "squeeze"}), (GripperSkill, {"action": "open", "width": -0.01}),
    (Wait, {"seconds": -1}), (Wait, {}), (Capture, {}),
])
def test_bad_params_are_refused_when_built(cls, params):
    with pytest.raises(Exception) as e:
        cls(params)
    assert "validation error" in str(e.value)


def test_a_skill_without_a_runner_makes_its_artifact_folder_only_when_it_writes_one(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    (tmp_path / "cell").mkdir()
    cell = open_fake_cell(tmp_path / "cell")
    tick_until_done(Wait({"seconds": 0.1}), cell)  # a skill built, set up and run: no artifact, no folder
    assert list((tmp_path / "tmp").iterdir()) == []
    _, [rec] = tick_until_done(Capture({"camera": "gripper"}), cell)
    assert rec.outcome == "success"
    [folder] = (tmp_path / "tmp").iterdir()
    assert folder.name.startswith("harnesscell-") and {p for _, p in rec.artifacts} == {
        str(p) for p in folder.iterdir()}


def test_a_skill_without_a_runner_leaves_no_artifact_folder_when_the_process_exits(tmp_path):
    import subprocess
    import sys

    code = ("import tempfile; tempfile.tempdir = %r\n"
            "from skills.base import _NullSink\n"
            "sink = _NullSink(); (sink.dir / 'x.png').write_bytes(b'1'); print(sink.dir)") % str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out.startswith(str(tmp_path)) and "harnesscell-" in out
    assert list(tmp_path.iterdir()) == []  # made and written while the process ran, gone after
