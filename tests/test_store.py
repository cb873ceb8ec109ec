"""The run log: migrations, WAL, rows, labels and views, stats with Wilson intervals, crash recovery."""

import json
import os
import sqlite3
import subprocess
import sys

import pytest

from cell.store import Store, StoreError, cell_home
from cell.store.migrations import MIGRATIONS
from cell.store.queries import leading_causes, list_runs, run_detail, stats, wilson_interval
from skills.base import AttemptRecord


def _run(store, recipe="r", outcome="success", cause=None, params=None, trial=0):
    rid = store.start_run(batch="b1", trial=trial, recipe=recipe, recipe_hash="abc", params=params or {},
                          cell="sim", cell_hash="def", seed=1, trial_seed=2)
    if outcome != "running":
        store.end_run(rid, outcome, failure_cause=cause, duration_s=1.5, wall_s=0.1, ticks=75)
    return rid


def _attempt(skill="grasp", outcome="success", cause=None, artifacts=()):
    return AttemptRecord(skill=skill, node_path=f"root/{skill}", params={"x": 1}, started=0.5, wall_started=1.7e9,
                         ended=1.25, outcome=outcome, cause=cause, message="", measurements={"dx": 0.001},
                         artifacts=list(artifacts))


def test_default_location_follows_cell_home(cell_home):
    store = Store()
    assert store.path == cell_home / "cell.db" and store.path.is_file()
    assert store.artifacts_dir == cell_home / "artifacts"
    assert str(cell_home) == os.environ["CELL_HOME"]
    store.close()
    other = Store(cell_home / "sweep.db")  # another log in the same folder keeps its files apart
    assert other.artifacts_dir == cell_home / "sweep-artifacts"
    other.close()


def test_migrations_recorded_once_and_wal(tmp_path):
    path = tmp_path / "x.db"
    Store(path).close()
    store = Store(path)  # second open: nothing applied again
    names = [r["name"] for r in store.db.query("SELECT name FROM _migrations ORDER BY rowid")]
    assert names == [fn.__name__ for fn in MIGRATIONS]
    assert store.db.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    tables = set(store.db.table_names())
    assert {"runs", "attempts", "events", "artifacts", "labels", "_migrations"} <= tables
    assert {"success_by_recipe", "success_by_skill", "run_outcomes", "attempt_outcomes",
            "failure_causes"} <= set(store.db.view_names())
    store.close()


def test_run_attempt_artifact_event_rows(tmp_path):
    store = Store(tmp_path / "x.db")
    rid = _run(store, outcome="running", params={"grasp_distance": 0.03})
    row = store.run(rid)
    assert row["outcome"] == "running" and row["pid"] == os.getpid() and row["host"]
    assert row["code_version"].startswith("harnesscell ")
    aid = store.add_attempt(rid, 1, _attempt(artifacts=[("rgb", "/x/a.png")]))
    store.add_events([(rid, 1, 0.02, "root", "RUNNING", None), (rid, 2, 0.04, "root", "SUCCESS", "done")])
    store.set_world(rid, {"cable_length_m": 0.3})
    store.end_run(rid, "success", duration_s=2.0, ticks=100)
    d = run_detail(store, rid)
    assert d["run"]["outcome"] == "success" and d["run"]["ended"] and d["run"]["params"] == {"grasp_distance": 0.03}
    assert d["run"]["world"] == {"cable_length_m": 0.3}
    assert d["events"] == 2
    [a] = d["attempts"]
    assert a["id"] == aid and a["measurements"] == {"dx": 0.001} and a["params"] == {"x": 1}
    assert a["duration_s"] == pytest.approx(0.75) and a["artifacts"] == [{"kind": "rgb", "path": "/x/a.png"}]
    assert d["artifacts"][0]["attempt"] == aid
    with pytest.raises(StoreError, match="no run 999"):
        store.run(999)
    store.close()


def test_outcome_column_refuses_unknown_values(tmp_path):
    store = Store(tmp_path / "x.db")
    rid = _run(store, outcome="running")
    with pytest.raises(sqlite3.IntegrityError):
        store.end_run(rid, "exploded")
    store.close()


def test_wilson_interval_known_values():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(5, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.2366, 0.7634)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and round(hi, 4) == 0.2775
    lo, hi = wilson_interval(10, 10)
    assert round(lo, 4) == 0.7225 and hi == 1.0
    lo, hi = wilson_interval(81, 263)  # Wilson's classic example: 0.2553..0.3662 at 95 %
    assert (round(lo, 3), round(hi, 3)) == (0.255, 0.366)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_stats_by_recipe_skill_cause_param_day_and_views(tmp_path):
    store = Store(tmp_path / "x.db")
    for i, (outcome, cause, gd) in enumerate([("success", None, 0.02), ("success", None, 0.03),
                                              ("failure", "grasp_missed", 0.03), ("failure", "grasp_missed", 0.02),
                                              ("failure", "timeout", 0.02)]):
        rid = _run(store, recipe="insert", outcome=outcome, cause=cause, params={"grasp_distance": gd}, trial=i)
        store.add_attempt(rid, 1, _attempt("grasp", "success" if cause != "grasp_missed" else "failure", cause))
        store.add_attempt(rid, 2, _attempt("insert", "interrupted", "interrupted"))  # not a result
    _run(store, recipe="insert", outcome="stopped")  # not counted
    _run(store, recipe="smoke", outcome="success")

    by_recipe = {r["recipe"]: r for r in stats(store)}
    assert by_recipe["insert"]["runs"] == 5 and by_recipe["insert"]["successes"] == 2
    assert by_recipe["insert"]["rate"] == 0.4
    assert (by_recipe["insert"]["lo"], by_recipe["insert"]["hi"]) == tuple(round(x, 4) for x in wilson_interval(2, 5))
    assert by_recipe["smoke"]["rate"] == 1.0
    view = {r["recipe"]: r for r in store.db.query("SELECT * FROM success_by_recipe")}
    assert view["insert"]["runs"] == 5 and view["insert"]["successes"] == 2

    skills = {r["skill"]: r for r in stats(store, by="skill", recipe="insert")}
    assert list(skills) == ["grasp"]  # the interrupted insert attempts are not results
    assert skills["grasp"]["attempts"] == 5 and skills["grasp"]["successes"] == 3

    causes = stats(store, by="cause", recipe="insert")
    assert [(c["cause"], c["runs"], c["of_runs"]) for c in causes] == [("grasp_missed", 2, 5), ("timeout", 1, 5)]
    assert causes[0]["rate"] == 0.4

    params = {r["value"]: r for r in stats(store, by="param:grasp_distance", recipe="insert")}
    assert params[0.02]["runs"] == 3 and params[0.02]["successes"] == 1
    assert params[0.03]["runs"] == 2 and params[0.03]["successes"] == 1

    days = stats(store, by="day")
    assert {d["day"] for d in days} == {store.run(1)["started"][:10]}
    assert stats(store, since="2999-01-01") == []
    with pytest.raises(StoreError, match="--by 'colour'"):
        stats(store, by="colour")

    ids = [r["id"] for r in list_runs(store, recipe="insert", limit=100)]
    assert leading_causes(store, ids) == [("grasp_missed", 2), ("timeout", 1)]
    store.close()


def test_operator_labels_override_outcome_in_views_and_stats(tmp_path):
    store = Store(tmp_path / "x.db")
    ok = _run(store, outcome="success")
    bad = _run(store, outcome="failure", cause="timeout")
    aid = store.add_attempt(bad, 1, _attempt("grasp", "success"))
    store.add_label(run=ok, outcome="failure", cause="false_success", note="wire not seated", author="ana")
    store.add_label(attempt=aid, outcome="failure", cause="slipped")
    [row] = stats(store)
    assert row["runs"] == 2 and row["successes"] == 0
    [sk] = stats(store, by="skill")
    assert sk["successes"] == 0
    listed = {r["id"]: r for r in list_runs(store)}
    assert listed[ok]["outcome"] == "failure" and listed[ok]["failure_cause"] == "false_success"
    d = run_detail(store, bad)
    assert [lab["cause"] for lab in d["labels"]] == ["slipped"]
    with pytest.raises(StoreError, match="outcome must be"):
        store.add_label(run=ok, outcome="maybe")
    with pytest.raises(StoreError, match="no run 77"):
        store.add_label(run=77, note="x")
    store.close()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_open_marks_runs_of_dead_processes_aborted_only(tmp_path):
    path = tmp_path / "x.db"
    store = Store(path)
    mine = _run(store, outcome="running")  # this process: alive
    dead = _run(store, outcome="running")
    reused = _run(store, outcome="running")
    remote = _run(store, outcome="running")
    store.add_events([(dead, 3, 0.06, "root", "RUNNING", None)])
    conn = store.db.conn
    conn.execute("UPDATE runs SET pid = ? WHERE id = ?", (_dead_pid(), dead))
    conn.execute("UPDATE runs SET pid_start = pid_start + 1 WHERE id = ?", (reused,))  # our pid, other process
    conn.execute("UPDATE runs SET host = 'elsewhere', pid = ? WHERE id = ?", (_dead_pid(), remote))
    store.close()

    again = Store(path)
    assert sorted(again.recovered) == sorted([dead, reused])
    outcomes = {r["id"]: r for r in again.db.query("SELECT id, outcome, failure_cause, duration_s FROM runs")}
    assert outcomes[mine]["outcome"] == "running"
    assert outcomes[remote]["outcome"] == "running"
    assert outcomes[dead]["outcome"] == "aborted" and outcomes[dead]["failure_cause"] == "process_died"
    assert outcomes[dead]["duration_s"] == pytest.approx(0.06)  # up to its last logged event
    assert Store(path).recovered == []  # only once
    again.close()


def test_not_a_database_is_one_clear_line(tmp_path):
    bad = tmp_path / "notes.db"
    bad.write_text("this is not sqlite " * 100)
    with pytest.raises(StoreError) as e:
        Store(bad)
    assert str(bad) in str(e.value) and "\n" not in str(e.value)
    # and the JSON of a stored run is plain JSON
    store = Store(tmp_path / "ok.db")
    rid = _run(store, params={"a": [1, 2]})
    assert json.loads(store.run(rid)["params_json"]) == {"a": [1, 2]}
    store.close()


def test_cell_home_env(monkeypatch, tmp_path):
    monkeypatch.setenv("CELL_HOME", str(tmp_path / "h"))
    assert cell_home() == tmp_path / "h"
    monkeypatch.delenv("CELL_HOME")
    assert "harnesscell" in str(cell_home())


def test_events_in_multi_row_chunks_keep_every_row_in_order(tmp_path):
    store = Store(tmp_path / "x.db")
    rid = _run(store, outcome="running")
    rows = [(rid, i // 3, i * 0.02, f"root/n{i % 7}", ("RUNNING", "SUCCESS")[i % 2], None if i % 5 else "msg")
            for i in range(1234)]  # more than two chunks, and a remainder
    store.add_events(rows)
    got = store.db.conn.execute("SELECT run, tick, t, node, status, message FROM events ORDER BY id").fetchall()
    assert got == rows
    store.add_events([])  # nothing to write is fine
    store.close()


def test_a_failed_write_leaves_none_of_its_rows_and_the_store_usable(tmp_path):
    store = Store(tmp_path / "x.db")
    rid = _run(store, outcome="running")
    good = [(rid, i, i * 0.02, "root", "RUNNING", None) for i in range(1200)]  # the bad row is in the 3rd chunk
    with pytest.raises(sqlite3.IntegrityError):
        store.add_events([*good, (rid, 1200, 24.0, "root", None, None)])  # status is NOT NULL
    assert store.db.conn.execute("SELECT COUNT(*) FROM events").fetchone()[0] == 0
    with pytest.raises(sqlite3.IntegrityError):  # the attempt's second artifact has no kind
        store.add_attempt(rid, 1, _attempt(artifacts=[("rgb", "/x/a.png"), (None, "/x/b.png")]))
    assert store.db.conn.execute("SELECT COUNT(*) FROM attempts").fetchone()[0] == 0
    assert store.db.conn.execute("SELECT COUNT(*) FROM artifacts").fetchone()[0] == 0
    store.add_events(good[:3])  # no transaction was left open
    assert store.db.conn.execute("SELECT COUNT(*) FROM events").fetchone()[0] == 3
    store.close()
