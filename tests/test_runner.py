"""The runner on a fake cell: trials, seeds, events, attempts, failure causes, stop / e-stop / pause / fault,
and the crash-safety of the log (a run SIGKILLed mid-way is marked aborted on the next open)."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import py_trees
import pytest

from cell.errors import LifecycleError
from cell.lifecycle import CellLifecycle
from cell.runner import AttemptFinished, Runner, StateChanged, Tick, TreeRecipe, TrialEnded, TrialStarted, trial_seed
from cell.store import Store
from cell.store.queries import events, run_detail
from skills.capture import Capture
from skills.gripper import GripperSkill
from skills.move_to import MoveTo
from skills.wait import Wait
from fake_cell import FakeCellFactory, write_cell_config

HERE = Path(__file__).resolve().parent


def smoke_tree():
    return py_trees.composites.Sequence("smoke", memory=True, children=[
        MoveTo({"pose": "above"}, name="to above"), GripperSkill({"action": "open"}, name="open"),
        Capture({"camera": "side"}, name="snap side"), Wait({"seconds": 0.5}, name="settle"),
        MoveTo({"pose": "home"}, name="to home")])


@pytest.fixture
def cell_yaml(tmp_path):
    return write_cell_config(tmp_path)


@pytest.fixture
def store(tmp_path):
    s = Store(tmp_path / "cell.db")
    yield s
    s.close()


def test_trials_succeed_and_everything_is_logged(store, cell_yaml):
    factory = FakeCellFactory()
    recipe = TreeRecipe("smoke", smoke_tree, cell=cell_yaml, trials=3, content_hash="h123", params={"a": 1})
    got = []
    summary = Runner(recipe, store=store, seed=7, cell_factory=factory, on_event=got.append).run()
    assert summary["recipe"] == "smoke" and summary["trials"] == 3 and summary["successes"] == 3
    assert [r["outcome"] for r in summary["runs"]] == ["success"] * 3
    # seeds: trial i of seed 7, distinct, and the factory opened each world with them
    assert factory.seeds == [trial_seed(7, i) for i in range(3)] and len(set(factory.seeds)) == 3
    for i, run in enumerate(summary["runs"]):
        d = run_detail(store, run["id"])
        row = d["run"]
        assert row["outcome"] == "success" and row["trial"] == i and row["batch"] == summary["batch"]
        assert row["recipe_hash"] == "h123" and row["cell"] == "fake" and len(row["cell_hash"]) == 64
        assert row["seed"] == 7 and row["trial_seed"] == factory.seeds[i] and row["params"] == {"a": 1}
        assert row["world"]["cable_length_m"] == factory.cells[i].truth.sampled["cable_length_m"]
        # 0.4 m/0.25 m/s... each move and the gripper take cell time; the clock advanced once per tick
        assert row["ticks"] == factory.cells[i].clock.advances + 1
        assert row["duration_s"] == pytest.approx(factory.cells[i].clock.t)
        assert [a["skill"] for a in d["attempts"]] == ["move_to", "gripper", "capture", "wait", "move_to"]
        assert all(a["outcome"] == "success" for a in d["attempts"])
        assert d["attempts"][3]["measurements"]["waited_s"] == pytest.approx(0.5, abs=0.021)
        [art] = d["artifacts"]
        assert Path(art["path"]).parent == store.artifacts_dir / str(run["id"])
        assert cv2.imread(art["path"]).shape == (32, 48, 3)
        evs = events(store, run["id"])
        assert d["events"] == len(evs) > 0
        root_events = [e["status"] for e in evs if e["node"] == "smoke"]
        assert root_events == ["RUNNING", "SUCCESS"]
        settle = [e["status"] for e in evs if e["node"] == "smoke/settle"]
        assert settle == ["RUNNING", "SUCCESS"]
    kinds = [type(e) for e in got]
    assert kinds.count(TrialStarted) == 3 and kinds.count(TrialEnded) == 3
    assert kinds.count(AttemptFinished) == 15 and Tick in kinds
    ticks = [e for e in got if isinstance(e, Tick)]
    assert set(ticks[0].statuses) == {"smoke", "smoke/to above", "smoke/open", "smoke/snap side", "smoke/settle",
                                      "smoke/to home"}
    assert ("smoke", "RUNNING", None) in ticks[0].changed
    # every Tick's statuses are the replay of the changes so far, and they match the logged events
    first_run = summary["runs"][0]["id"]
    state = dict.fromkeys(ticks[0].statuses, "INVALID")
    replayed = []
    for tick in (t for t in ticks if t.run_id == first_run):
        for path, status, message in tick.changed:
            state[path] = status
            replayed.append((tick.tick, path, status))
        assert tick.statuses == state
    assert ticks[-1].statuses["smoke"] == "SUCCESS"
    assert replayed == [(e["tick"], e["node"], e["status"]) for e in events(store, first_run)]
    states = [(e.old, e.new) for e in got if isinstance(e, StateChanged)]
    assert states[:2] == [("offline", "idle"), ("idle", "running")] and states[-1] == ("idle", "offline")


def test_same_seed_same_worlds_and_runs(tmp_path, cell_yaml):
    results = []
    for name in ("a.db", "b.db"):
        store = Store(tmp_path / name)
        factory = FakeCellFactory()
        Runner(TreeRecipe("smoke", smoke_tree, cell=cell_yaml), store=store, seed=3, trials=2,
               cell_factory=factory).run()
        results.append([(e["tick"], e["node"], e["status"]) for rid in (1, 2) for e in events(store, rid)])
        results.append(factory.seeds)
        store.close()
    assert results[0] == results[2] and results[1] == results[3]


def _failing_selector():
    return py_trees.composites.Selector("choose", memory=True, children=[
        MoveTo({"pose": "nowhere"}, name="first"),
        GripperSkill({"action": "close", "expect_object": True}, name="second")])


@pytest.mark.parametrize("make_tree, cause", [
    (lambda: py_trees.composites.Sequence("s", memory=True, children=[
        Wait({"seconds": 0.1}), MoveTo({"pose": "nowhere"}), Wait({"seconds": 1})]), "unknown_pose"),
    (_failing_selector, "no_object"),  # the last failing option of a selector
    (lambda: py_trees.composites.Sequence("s", memory=True, children=[
        py_trees.decorators.Inverter("not", child=Wait({"seconds": 0.0}))]), "not failed"),
    (lambda: py_trees.composites.Sequence("s", memory=True, children=[
        py_trees.decorators.Timeout("limit", child=Wait({"seconds": 5.0}), duration=0.0)]), "timeout"),
])
def test_failure_cause_is_the_deepest_last_failing_attempt(store, cell_yaml, make_tree, cause):
    summary = Runner(TreeRecipe("f", make_tree, cell=cell_yaml), store=store, cell_factory=FakeCellFactory()).run()
    [run] = summary["runs"]
    assert run["outcome"] == "failure" and run["failure_cause"] == cause
    row = store.run(run["id"])
    assert row["outcome"] == "failure" and row["failure_cause"] == cause


def test_max_duration_fails_the_trial_and_halts(store, cell_yaml):
    factory = FakeCellFactory()
    tree = lambda: Wait({"seconds": 100.0}, name="long")  # noqa: E731
    summary = Runner(TreeRecipe("slow", tree, cell=cell_yaml), store=store, cell_factory=factory,
                     max_duration_s=1.0).run()
    assert summary["runs"][0]["failure_cause"] == "max_duration"
    assert summary["runs"][0]["duration_s"] == pytest.approx(1.0, abs=0.021)
    [a] = run_detail(store, summary["runs"][0]["id"])["attempts"]
    assert a["outcome"] == "interrupted"
    assert factory.cells[0].robot.stops >= 1


def _stop_after(runner_box, ticks, action):
    def on_event(e):
        if isinstance(e, Tick) and e.tick == ticks:
            getattr(runner_box[0], action)()
    return on_event


def test_request_stop_interrupts_terminates_and_stops_the_robot(store, cell_yaml):
    factory = FakeCellFactory()
    box = []
    tree = lambda: py_trees.composites.Sequence("s", memory=True, children=[  # noqa: E731
        MoveTo({"pose": "above", "speed": 0.01}, name="slow move"), Wait({"seconds": 1})])
    runner = Runner(TreeRecipe("stop", tree, cell=cell_yaml, trials=3), store=store, cell_factory=factory,
                    on_event=_stop_after(box, 10, "request_stop"))
    box.append(runner)
    summary = runner.run()
    assert [r["outcome"] for r in summary["runs"]] == ["stopped"]  # no further trials
    assert summary["trials"] == 3 and summary["successes"] == 0
    d = run_detail(store, summary["runs"][0]["id"])
    assert d["run"]["outcome"] == "stopped" and d["run"]["ticks"] == 10
    [a] = d["attempts"]
    assert a["skill"] == "move_to" and a["outcome"] == "interrupted" and a["cause"] == "interrupted"
    robot = factory.cells[0].robot
    assert robot.stops >= 1 and robot.motion_done()  # the move was halted
    last = {e["node"]: e["status"] for e in events(store, d["run"]["id"])}
    assert last["s"] == "INVALID" and last["s/slow move"] == "INVALID"
    assert runner.lifecycle.state == "offline"  # a stop is clean: the cell is released normally


def test_estop_ends_the_batch_and_the_cell_must_be_reset(store, cell_yaml):
    factory = FakeCellFactory()
    box = []
    tree = lambda: MoveTo({"pose": "above", "speed": 0.01}, name="slow move")  # noqa: E731
    lifecycle = CellLifecycle()
    runner = Runner(TreeRecipe("e", tree, cell=cell_yaml, trials=2), store=store, cell_factory=factory,
                    on_event=_stop_after(box, 5, "estop"), lifecycle=lifecycle)
    box.append(runner)
    summary = runner.run()
    assert [r["outcome"] for r in summary["runs"]] == ["estopped"]
    assert store.run(summary["runs"][0]["id"])["ticks"] == 5  # no tick after the e-stop
    assert factory.cells[0].robot.stops >= 1 and lifecycle.state == "estopped"
    again = Runner(TreeRecipe("e", tree, cell=cell_yaml), store=store, cell_factory=factory, lifecycle=lifecycle)
    with pytest.raises(LifecycleError, match="cannot start: the cell is estopped; reset it first"):
        again.run()
    again.reset()
    assert again.run()["successes"] == 1


def test_robot_reported_estop_and_skill_raised_estop(store, cell_yaml):
    factory = FakeCellFactory(estop_cameras=("side",))
    summary = Runner(TreeRecipe("cam", lambda: Capture({"camera": "side"}), cell=cell_yaml), store=store,
                     cell_factory=factory).run()
    assert summary["runs"][0]["outcome"] == "estopped"

    factory = FakeCellFactory()

    def tree():
        class PressButton(py_trees.behaviour.Behaviour):
            def update(self):
                factory.cells[-1].robot.estopped = True
                return py_trees.common.Status.RUNNING
        return py_trees.composites.Sequence("s", memory=True, children=[PressButton("button")])

    runner = Runner(TreeRecipe("hw", tree, cell=cell_yaml), store=store, cell_factory=factory)
    summary = runner.run()
    assert summary["runs"][0]["outcome"] == "estopped" and runner.lifecycle.state == "estopped"
    assert "emergency stop" in store.run(summary["runs"][0]["id"])["message"]


def test_device_fault_fails_the_run_and_faults_the_cell(store, cell_yaml):
    factory = FakeCellFactory(failing_cameras=("side",))
    tree = lambda: py_trees.composites.Selector("try", memory=True, children=[  # noqa: E731
        Capture({"camera": "side"}, name="cam"), Wait({"seconds": 5}, name="fallback")])
    runner = Runner(TreeRecipe("fault", tree, cell=cell_yaml, trials=2), store=store, cell_factory=factory)
    summary = runner.run()
    [run] = summary["runs"]
    assert run["outcome"] == "failure" and run["failure_cause"] == "device_fault"
    assert runner.lifecycle.state == "faulted"
    assert "camera side" in store.run(run["id"])["message"]
    skills = [a["skill"] for a in run_detail(store, run["id"])["attempts"]]
    assert skills == ["capture", "wait"]  # the fallback was interrupted, not run to its end
    assert run_detail(store, run["id"])["attempts"][1]["outcome"] == "interrupted"


def test_cell_that_cannot_open_is_a_device_fault(store, cell_yaml):
    runner = Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml, trials=2), store=store,
                    cell_factory=FakeCellFactory(open_fails=True))
    summary = runner.run()
    assert [(r["outcome"], r["failure_cause"]) for r in summary["runs"]] == [("failure", "device_fault")]
    assert runner.lifecycle.state == "faulted"


def test_pause_stops_ticks_and_the_clock_until_resume(store, cell_yaml):
    factory = FakeCellFactory()
    paused = threading.Event()
    box = []

    def on_event(e):
        if isinstance(e, Tick) and e.tick == 20:
            box[0].pause()
        if isinstance(e, StateChanged) and e.new == "paused":
            paused.set()

    runner = Runner(TreeRecipe("p", lambda: Wait({"seconds": 1.0}), cell=cell_yaml), store=store,
                    cell_factory=factory, on_event=on_event)
    box.append(runner)
    result = {}
    th = threading.Thread(target=lambda: result.update(runner.run()))
    th.start()
    assert paused.wait(5)
    clock = factory.cells[0].clock
    t_paused, n_paused = clock.t, clock.advances
    th.join(0.2)  # give a (wrong) runner time to keep ticking
    assert th.is_alive() and runner.lifecycle.state == "paused"
    assert (clock.t, clock.advances) == (t_paused, n_paused)
    with pytest.raises(LifecycleError, match="cannot pause: the cell is paused"):
        runner.pause()
    runner.resume()
    th.join(5)
    assert not th.is_alive() and result["successes"] == 1
    assert clock.t == pytest.approx(1.0, abs=0.021)


def test_control_calls_outside_a_run_are_refused(store, cell_yaml):
    runner = Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml), store=store, cell_factory=FakeCellFactory())
    with pytest.raises(LifecycleError, match="cannot pause: the cell is offline"):
        runner.pause()
    with pytest.raises(LifecycleError, match="cannot resume"):
        runner.resume()



def test_a_runner_stops_listening_to_a_shared_lifecycle_when_its_batch_ends(store, cell_yaml):
    """A UI shares one lifecycle across many runs: a finished Runner must not keep hearing its changes."""
    lifecycle = CellLifecycle()
    events_of_runs: list[list] = []
    for _ in range(3):
        got = []
        Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml), store=store, cell_factory=FakeCellFactory(),
               lifecycle=lifecycle, on_event=got.append).run()
        events_of_runs.append(got)

    def heard():
        return [[(e.old, e.new) for e in got if isinstance(e, StateChanged)] for got in events_of_runs]

    # while each batch ran, its runner heard the cell's changes (connect ... disconnect)
    assert all(h[0] == ("offline", "idle") and h[-1] == ("idle", "offline") for h in heard())
    before = heard()
    lifecycle.connect()
    lifecycle.estop()
    lifecycle.reset()
    assert heard() == before  # no finished runner heard these (each was dropped)

    # a batch refused at the start (e-stopped cell) lets go as well
    lifecycle.estop()
    got = []
    refused = Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml), store=store, cell_factory=FakeCellFactory(),
                     lifecycle=lifecycle, on_event=got.append)
    with pytest.raises(LifecycleError, match="reset it first"):
        refused.run()
    lifecycle.reset()
    assert not [e for e in got if isinstance(e, StateChanged)]


# --- real processes: Ctrl-C and SIGKILL --------------------------------------------------------------
SCRIPT = """
import sys
sys.path[:0] = [{root!r}, {tests!r}]
import py_trees
from cell.runner import Runner, TreeRecipe
from cell.store import Store
from skills.wait import Wait
from skills.move_to import MoveTo
from fake_cell import FakeCellFactory, write_cell_config
from pathlib import Path
import json
cfg = write_cell_config(Path({tmp!r}))
tree = lambda: py_trees.composites.Sequence("slow", memory=True, children=[
    MoveTo({{"pose": "above", "speed": 0.01}}), Wait({{"seconds": 1e6}})])
factory = FakeCellFactory()
summary = Runner(TreeRecipe("slow", tree, cell=cfg, trials=2), store=Store({db!r}), cell_factory=factory,
                 max_duration_s=1e9).run()
print(json.dumps({{"summary": summary, "stops": factory.cells[0].robot.stops}}))
"""


def _start_slow_run(tmp_path):
    db = tmp_path / "crash.db"
    script = tmp_path / "slow_run.py"
    script.write_text(SCRIPT.format(root=str(HERE.parent), tests=str(HERE), tmp=str(tmp_path), db=str(db)))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": str(HERE.parent)})
    deadline = time.monotonic() + 30
    n_events = 0
    while time.monotonic() < deadline and proc.poll() is None:  # wait until the run has logged events
        if db.exists():
            try:
                con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
                n_events = con.execute("SELECT COUNT(*) FROM events").fetchone()[0]
                con.close()
            except sqlite3.OperationalError:
                n_events = 0
            if n_events >= 3:
                break
        time.sleep(0.05)
    assert proc.poll() is None and n_events >= 3, proc.stderr.read() if proc.poll() is not None else "no events"
    return proc, db


def test_sigkill_mid_run_leaves_a_db_that_opens_and_marks_the_run_aborted(tmp_path):
    proc, db = _start_slow_run(tmp_path)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    store = Store(db)
    assert store.db.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert store.recovered == [1]
    row = store.run(1)
    assert row["outcome"] == "aborted" and row["failure_cause"] == "process_died" and row["ended"]
    assert store.db.conn.execute("SELECT COUNT(*) FROM events WHERE run = 1").fetchone()[0] >= 3
    assert store.db.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1
    store.close()


def test_ctrl_c_stops_cleanly_with_robot_stopped(tmp_path):
    proc, db = _start_slow_run(tmp_path)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert [r["outcome"] for r in result["summary"]["runs"]] == ["stopped"]
    assert result["stops"] >= 1
    store = Store(db)
    assert store.recovered == []
    attempts = run_detail(store, 1)["attempts"]
    assert attempts[-1]["outcome"] == "interrupted" and attempts[-1]["cause"] == "interrupted"
    assert store.run(1)["outcome"] == "stopped" and store.run(1)["ended"]
    store.close()


def test_cell_open_errors(store, cell_yaml):
    from cell.errors import ConfigError

    def bad_config(config, seed):
        raise ConfigError("fake_cell.yaml: sim.cable.length: must be > 0")

    with pytest.raises(ConfigError, match="sim.cable.length"):
        Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml, trials=3), store=store, cell_factory=bad_config).run()
    assert [(r["outcome"], r["failure_cause"]) for r in store.db.query("SELECT * FROM runs")] == [
        ("failure", "config_error")]  # one run, closed; no further trials

    def buggy(config, seed):
        raise ZeroDivisionError("division by zero")

    summary = Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml, trials=2), store=store, cell_factory=buggy).run()
    assert [r["failure_cause"] for r in summary["runs"]] == ["internal_error"] * 2
    assert "ZeroDivisionError" in store.run(summary["runs"][0]["id"])["message"]


def test_an_exception_escaping_the_runner_still_closes_the_run(store, cell_yaml):
    def on_event(e):
        if isinstance(e, TrialStarted):
            raise RuntimeError("the UI callback crashed")

    with pytest.raises(RuntimeError):
        Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml), store=store, cell_factory=FakeCellFactory(),
               on_event=on_event).run()
    [row] = store.db.query("SELECT outcome, message FROM runs")
    assert row["outcome"] == "aborted" and "the UI callback crashed" in row["message"]


def test_a_crash_inside_the_tick_loop_fails_the_trial_safely(store, cell_yaml):
    factory = FakeCellFactory()

    def on_event(e):
        if isinstance(e, Tick) and e.tick == 3:
            raise RuntimeError("the UI callback crashed")

    summary = Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml), store=store, cell_factory=factory,
                     on_event=on_event).run()
    assert summary["runs"][0]["failure_cause"] == "internal_error"
    assert "the UI callback crashed" in store.run(summary["runs"][0]["id"])["message"]
    assert factory.cells[0].robot.stops >= 1  # halted: the move in progress was stopped


def test_estop_while_the_cell_opens_ends_the_trial_estopped(store, cell_yaml):
    factory = FakeCellFactory()
    box = []

    def opening(config, seed):
        cell = factory(config, seed)
        box[0].estop()  # the operator hits e-stop while the world is being built
        return cell

    runner = Runner(TreeRecipe("x", smoke_tree, cell=cell_yaml, trials=2), store=store, cell_factory=opening)
    box.append(runner)
    summary = runner.run()
    assert [r["outcome"] for r in summary["runs"]] == ["estopped"]
    assert runner.lifecycle.state == "estopped"
    assert factory.cells[0].robot.commands == [("stop_l",)]  # nothing moved; the cell was closed with a stop
