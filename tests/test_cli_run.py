"""`cell run / runs / show / stats` through click's CliRunner: JSON shapes, tables, errors as one line.

Most tests run on the fake cell (cell.runner.open_cell patched); the tests on the real simulated cell
(recipes/smoke.yaml, a slow recipe killed or interrupted) run `cell run` as a subprocess.
"""

import json
import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import cell.runner
from cell.cli import cli
from fake_cell import FakeCellFactory, write_cell_config

ROOT = Path(__file__).resolve().parent.parent

RECIPE = """\
name: fake-smoke
cell: {cell}
trials: 2
params: {{speed: 0.25, expect: null}}
tree:
  sequence:
    name: smoke
    children:
      - skill: move_to
        name: to above
        with: {{pose: above, speed: $speed}}
      - skill: capture
        with: {{camera: side}}
      - skill: gripper
        name: close
        with: {{action: close, expect_object: $expect}}
"""


@pytest.fixture
def fake(monkeypatch, tmp_path):
    factory = FakeCellFactory()
    monkeypatch.setattr(cell.runner, "open_cell", factory)
    recipe = tmp_path / "fake_smoke.yaml"
    recipe.write_text(RECIPE.format(cell=write_cell_config(tmp_path)))
    return recipe


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_run_json_shape_and_db_contents(fake, cell_home):
    res = invoke("run", fake, "--trials", 3, "--seed", 5, "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert set(summary) == {"recipe", "batch", "trials", "successes", "runs"}
    assert summary["recipe"] == "fake-smoke" and summary["trials"] == 3 and summary["successes"] == 3
    assert [set(r) for r in summary["runs"]] == [{"id", "outcome", "failure_cause", "duration_s"}] * 3
    assert "trial 3/3" in res.stderr  # progress on stderr
    con = sqlite3.connect(cell_home / "cell.db")
    assert con.execute("SELECT COUNT(*) FROM runs WHERE outcome = 'success'").fetchone()[0] == 3
    assert con.execute("SELECT COUNT(*) FROM attempts").fetchone()[0] == 9
    assert con.execute("SELECT COUNT(DISTINCT run) FROM events").fetchone()[0] == 3
    assert con.execute("SELECT seed FROM runs").fetchall() == [(5,)] * 3


def test_run_table_summary_with_wilson_and_causes(fake):
    res = invoke("run", fake, "--param", "expect=true")
    assert res.exit_code == 0, res.output
    out = res.stdout
    assert "fake-smoke" in out and out.count("no_object") >= 2
    assert "successes: 0/2 = 0%  (95% Wilson interval 0.0%–65.8%)" in out
    assert "leading failure causes: no_object ×2" in out


def test_runs_show_stats_agree(fake, tmp_path):
    db = tmp_path / "other.db"
    invoke("run", fake, "--db", db, "--json")
    invoke("run", fake, "--db", db, "--json", "--param", "expect=true", "--trials", 1)

    runs = json.loads(invoke("runs", "--db", db, "--json").stdout)
    assert [r["id"] for r in runs] == [3, 2, 1]
    assert set(runs[0]) == {"id", "batch", "trial", "recipe", "outcome", "failure_cause", "duration_s", "started",
                            "seed", "trial_seed"}
    assert runs[0]["outcome"] == "failure" and runs[0]["failure_cause"] == "no_object"
    assert len(json.loads(invoke("runs", "--db", db, "--json", "--limit", 1).stdout)) == 1
    assert json.loads(invoke("runs", "--db", db, "--json", "--recipe", "nope").stdout) == []

    detail = json.loads(invoke("show", 1, "--db", db, "--json").stdout)
    assert set(detail) == {"run", "attempts", "artifacts", "events", "labels"}
    assert [a["skill"] for a in detail["attempts"]] == ["move_to", "capture", "gripper"]
    assert detail["attempts"][1]["artifacts"][0]["kind"] == "rgb"
    assert Path(detail["artifacts"][0]["path"]).is_file() and detail["events"] > 0
    text = invoke("show", 3, "--db", db).stdout
    assert "failure (no_object)" in text and "attempts (3)" in text and "events:" in text
    # Trials count from 1 on the terminal, as `cell run` prints them: run 2 is the batch's second trial.
    assert runs[1]["trial"] == 1 and "trial 2 of batch" in invoke("show", 2, "--db", db).stdout

    [by_recipe] = json.loads(invoke("stats", "--db", db, "--json").stdout)
    assert by_recipe == {"recipe": "fake-smoke", "runs": 3, "successes": 2, "rate": 0.6667, "lo": 0.2077,
                         "hi": 0.9385}
    skills = {r["skill"]: r for r in json.loads(invoke("stats", "--db", db, "--json", "--by", "skill").stdout)}
    assert skills["gripper"]["attempts"] == 3 and skills["gripper"]["successes"] == 2
    assert skills["move_to"]["successes"] == 3
    [cause] = json.loads(invoke("stats", "--db", db, "--json", "--by", "cause").stdout)
    assert (cause["cause"], cause["runs"], cause["of_runs"]) == ("no_object", 1, 3)
    params = json.loads(invoke("stats", "--db", db, "--json", "--by", "param:expect").stdout)
    assert {(p["value"], p["runs"], p["successes"]) for p in params} == {(None, 2, 2), (1, 1, 0)}
    [day] = json.loads(invoke("stats", "--db", db, "--json", "--by", "day").stdout)
    assert day["runs"] == 3
    assert json.loads(invoke("stats", "--db", db, "--json", "--since", "2999-01-01").stdout) == []
    table = invoke("stats", "--db", db, "--by", "skill").stdout
    assert "gripper" in table and "66.7%" in table


def test_tables_print_free_text_as_written(fake, tmp_path):
    """Causes, notes and names are the user's text, not rich markup: brackets print as typed (a '[/x]' in a
    label used to end `cell show` with a MarkupError, and a '[limit]' vanished from the tables)."""
    from cell.store import Store

    db = tmp_path / "marked.db"
    invoke("run", fake, "--db", db, "--json", "--param", "expect=true", "--trials", 1)
    cause, note = "torque [limit] hit [/x]", "see [bold]log[/bold]"
    Store(db).add_label(run=1, cause=cause, note=note)
    table = invoke("runs", "--db", db).stdout  # a narrow table: the cause wraps within its cell
    assert "[limit]" in table and "[/x]" in table
    shown = invoke("show", 1, "--db", db).stdout
    assert f"{cause} {note}" in shown  # the label's line
    assert "[limit]" in invoke("stats", "--db", db, "--by", "cause").stdout
    # A recipe's name is the user's text too: on the progress line, the summary's title and the runs table.
    recipe = tmp_path / "bracketed.yaml"
    recipe.write_text(fake.read_text().replace("name: fake-smoke", "name: smoke [/beta]", 1))
    res = invoke("run", recipe, "--db", db, "--trials", 1)
    assert res.exit_code == 0 and "smoke [/beta] (batch" in res.stdout


@pytest.mark.parametrize("args, message", [
    (["show", "42"], "error: no run 42 in"),
    (["stats", "--by", "colour"], "error: --by 'colour': use one of recipe, skill, cause, day, param:NAME"),
    (["stats", "--since", "yesterday"], "'yesterday' is not a date"),
    (["run", "missing.yaml"], "missing.yaml"),
    (["run", "{recipe}", "--param", "nope=1"], "nope"),
    (["run", "{recipe}", "--cell", "no_such_cell"], "no_such_cell: cell config not found"),
    (["runs", "--db", "{notdb}"], "cannot open the run log"),
])
def test_bad_input_is_one_line_without_traceback(fake, tmp_path, args, message):
    notdb = tmp_path / "junk.db"
    notdb.write_text("not sqlite " * 200)
    args = [a.format(recipe=fake, notdb=notdb) for a in args]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code in (1, 2), res.output
    assert message in res.output
    assert "Traceback" not in res.output and not isinstance(res.exception, Exception)  # SystemExit only
    assert len([ln for ln in res.stderr.splitlines() if ln.strip()]) <= 3


def test_a_dead_run_is_reported_aborted_on_the_next_command(fake, cell_home):
    invoke("run", fake, "--trials", 1, "--json")
    con = sqlite3.connect(cell_home / "cell.db")
    con.execute("UPDATE runs SET outcome = 'running', pid = 999999999")  # a pid no process has
    con.commit()
    con.close()
    res = invoke("runs", "--json")
    assert "marked run(s) 1 aborted" in res.stderr
    assert json.loads(res.stdout)[0]["outcome"] == "aborted"


def test_every_command_has_help():
    for name in ("run", "runs", "show", "stats"):
        res = invoke(name, "--help")
        assert res.exit_code == 0 and len(res.stdout) > 200


def test_smoke_recipe_on_the_sim_cell(cell_home):
    # the README's command, as a subprocess: it also keeps MuJoCo's EGL context out of the pytest process
    # (importing triton — torch.optim does — after an EGL renderer exists segfaults the process)
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "cell"), "run", str(ROOT / "recipes" / "smoke.yaml"),
                           "--trials", "3", "--json"], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "CELL_HOME": str(cell_home)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    assert summary["successes"] == 3, summary
    assert "trial 3/3" in proc.stderr
    con = sqlite3.connect(cell_home / "cell.db")
    for run in summary["runs"]:
        n_attempts = con.execute("SELECT COUNT(*) FROM attempts WHERE run = ? AND outcome = 'success'",
                                 (run["id"],)).fetchone()[0]
        assert n_attempts == 9
        last = {}
        for node, status in con.execute("SELECT node, status FROM events WHERE run = ? ORDER BY id", (run["id"],)):
            last[node] = status
        assert len(last) == 10 and set(last.values()) == {"SUCCESS"}  # the root and its 9 skills
        pngs = [p for (p,) in con.execute("SELECT path FROM artifacts WHERE run = ?", (run["id"],))]
        assert len(pngs) == 3 and all(os.path.getsize(p) > 1000 for p in pngs)
        world = con.execute("SELECT world_json FROM runs WHERE id = ?", (run["id"],)).fetchone()[0]
        assert world and "cable_length" in json.loads(world)
    seeds = [s for (s,) in con.execute("SELECT trial_seed FROM runs ORDER BY id")]
    assert len(set(seeds)) == 3
    [stats] = json.loads(invoke("stats", "--json").stdout)
    assert (stats["recipe"], stats["runs"], stats["successes"], stats["rate"]) == ("smoke", 3, 3, 1.0)


SLOW_SIM_RECIPE = """\
name: slow
cell: sim
tree:
  sequence:
    name: slow
    children:
      - skill: gripper
        with: {action: close}
      - skill: wait
        name: forever
        with: {seconds: 100000}
"""


def _start_cell_run(tmp_path, cell_home):
    recipe = tmp_path / "slow.yaml"
    recipe.write_text(SLOW_SIM_RECIPE)
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "cell"), "run", str(recipe), "--trials", "2",
                             "--max-duration", "1e9", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "CELL_HOME": str(cell_home)})
    db = cell_home / "cell.db"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists():
            try:
                con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
                waiting = con.execute("SELECT COUNT(*) FROM events WHERE node = 'slow/forever'"
                                      " AND status = 'RUNNING'").fetchone()[0]
                con.close()
            except sqlite3.OperationalError:
                waiting = 0
            if waiting:
                return proc
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"the run never reached its wait: {proc.communicate()[1][-2000:]}")


def test_cell_run_sigkilled_is_aborted_on_the_next_command(tmp_path, cell_home):
    proc = _start_cell_run(tmp_path, cell_home)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    res = invoke("runs", "--json")
    assert "marked run(s) 1 aborted" in res.stderr
    [run] = json.loads(res.stdout)
    assert run["outcome"] == "aborted" and run["failure_cause"] == "process_died"
    detail = json.loads(invoke("show", 1, "--json").stdout)
    assert detail["events"] >= 3 and [a["skill"] for a in detail["attempts"]] == ["gripper"]
    assert json.loads(invoke("stats", "--json").stdout) == []  # an aborted run is not a result


def test_cell_run_ctrl_c_stops_cleanly(tmp_path, cell_home):
    proc = _start_cell_run(tmp_path, cell_home)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err[-2000:]
    summary = json.loads(out)
    assert [r["outcome"] for r in summary["runs"]] == ["stopped"] and summary["trials"] == 2
    assert "Traceback" not in err
    detail = json.loads(invoke("show", 1, "--json").stdout)
    assert detail["run"]["outcome"] == "stopped"
    assert detail["attempts"][-1]["skill"] == "wait" and detail["attempts"][-1]["outcome"] == "interrupted"
