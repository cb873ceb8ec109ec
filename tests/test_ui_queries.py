"""The run-log queries the UI added: `find_runs` (history filters) and `stats(labelled=False)` (original outcomes)."""

from __future__ import annotations

import datetime as dt

from cell.store import Store
from cell.store.queries import find_runs, recipe_names, stats
from skills.base import AttemptRecord


def _run(store, recipe, outcome, cause=None, started=None):
    rid = store.start_run(batch="b", trial=0, recipe=recipe, seed=0, trial_seed=1)
    store.end_run(rid, outcome, failure_cause=cause, duration_s=1.0)
    if started:
        store.db.conn.execute("UPDATE runs SET started = ? WHERE id = ?", (started, rid))
    return rid


def _attempt(store, rid, outcome, cause=None):
    return store.add_attempt(rid, 1, AttemptRecord(skill="grasp", node_path="root/grasp", params={}, started=0.0,
                                                   wall_started=1.7e9, ended=1.0, outcome=outcome, cause=cause))


def test_find_runs_filters_by_recipe_outcome_and_dates_and_shows_labels(tmp_path):
    store = Store(tmp_path / "x.db")
    a = _run(store, "insert", "success", started="2026-01-01T10:00:00.000+00:00")
    b = _run(store, "insert", "failure", "grasp_missed", started="2026-01-02T23:59:00.000+00:00")
    c = _run(store, "smoke", "stopped", started="2026-01-03T00:00:01.000+00:00")
    assert [r["id"] for r in find_runs(store)] == [c, b, a]  # newest first
    assert [r["id"] for r in find_runs(store, recipe="insert")] == [b, a]
    assert [r["id"] for r in find_runs(store, outcome="stopped")] == [c]
    assert [r["id"] for r in find_runs(store, since="2026-01-02")] == [c, b]
    assert [r["id"] for r in find_runs(store, until="2026-01-02")] == [b, a]  # the whole of the until day
    assert [r["id"] for r in find_runs(store, since="2026-01-02", until="2026-01-02")] == [b]

    store.add_label(run=a, outcome="failure", cause="false_success")
    [row] = find_runs(store, recipe="insert", outcome="failure", since="2026-01-01", until="2026-01-01")
    assert row["id"] == a and row["labelled"] == 1
    assert (row["outcome"], row["failure_cause"]) == ("failure", "false_success")
    assert (row["recorded_outcome"], row["recorded_cause"]) == ("success", None)
    assert find_runs(store, outcome="success") == []
    store.close()


def test_stats_count_labelled_or_recorded_outcomes(tmp_path):
    store = Store(tmp_path / "x.db")
    ok = _run(store, "insert", "success")
    _run(store, "insert", "success")
    _run(store, "insert", "failure", "timeout")
    att = _attempt(store, ok, "success")
    store.add_label(run=ok, outcome="failure", cause="wire_not_secured")
    store.add_label(attempt=att, outcome="failure", cause="grasp_slipped")

    labelled = stats(store)[0]
    recorded = stats(store, labelled=False)[0]
    assert (labelled["successes"], labelled["runs"]) == (1, 3)
    assert (recorded["successes"], recorded["runs"]) == (2, 3)
    assert recorded["lo"] > labelled["lo"]
    causes = {r["cause"]: r["runs"] for r in stats(store, by="cause")}
    assert causes == {"timeout": 1, "wire_not_secured": 1}
    assert {r["cause"]: r["runs"] for r in stats(store, by="cause", labelled=False)} == {"timeout": 1}
    assert stats(store, by="skill")[0]["successes"] == 0
    assert stats(store, by="skill", labelled=False)[0]["successes"] == 1
    today = dt.datetime.now(dt.timezone.utc).date().isoformat()
    assert [(r["day"], r["successes"]) for r in stats(store, by="day", labelled=False)] == [(today, 2)]
    assert [(r["day"], r["successes"]) for r in stats(store, by="day")] == [(today, 1)]
    store.close()


def test_recipe_names_are_those_with_runs_sorted_once_each(tmp_path):
    store = Store(tmp_path / "x.db")
    assert recipe_names(store) == []
    for recipe in ("smoke", "insert", "smoke"):
        _run(store, recipe, "success")
    assert recipe_names(store) == ["insert", "smoke"]
    store.close()
