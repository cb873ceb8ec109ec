"""Read-side of the run log: run lists, one run in detail, success rates with Wilson intervals.

Rates count only runs (attempts) that ended in ``success`` or ``failure``, after operator labels
(views ``run_outcomes`` / ``attempt_outcomes``); stopped, e-stopped, aborted runs and interrupted attempts
are not results of the recipe and are left out of the denominators.
"""

from __future__ import annotations

import json
import math
from typing import Any

from cell.store.store import Store, StoreError


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval (default 95 %) for ``k`` successes in ``n`` trials, as (lo, hi) in [0, 1].

    Unlike the normal approximation it stays inside [0, 1] and is informative at k = 0 or k = n, which is
    where small trial counts of a robot cell usually sit. ``n == 0`` gives (0, 1): nothing is known.
    """
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= k <= n:
        raise ValueError(f"successes must lie in 0..{n}, got {k}")
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact ends where rounding would leave 1e-16
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def _rate_row(row: dict[str, Any], n_key: str) -> dict[str, Any]:
    n, k = int(row[n_key] or 0), int(row["successes"] or 0)
    lo, hi = wilson_interval(k, n)
    row.update({n_key: n, "successes": k, "rate": round(k / n, 4) if n else None,
                "lo": round(lo, 4), "hi": round(hi, 4)})
    return row


STATS_BY = ("recipe", "skill", "cause", "day")  # and "param:NAME"


def _filters(recipe: str | None, since: str | None, started_col: str) -> tuple[str, list[Any]]:
    where, args = [], []
    if recipe:
        where.append("recipe = ?")
        args.append(recipe)
    if since:
        where.append(f"{started_col} >= ?")
        args.append(since)
    return (" AND " + " AND ".join(where)) if where else "", args


#: ``run_outcomes`` / ``attempt_outcomes`` with the recorded outcome and cause in place of the labelled ones
_RECORDED_RUNS = "(SELECT *, outcome AS final_outcome, failure_cause AS final_cause FROM runs)"
_RECORDED_ATTEMPTS = ("(SELECT a.*, r.recipe AS recipe, r.started AS run_started, a.outcome AS final_outcome,"
                      " a.cause AS final_cause FROM attempts a JOIN runs r ON r.id = a.run)")


def stats(store: Store, *, by: str = "recipe", recipe: str | None = None, since: str | None = None,
          labelled: bool = True) -> list[dict[str, Any]]:
    """Success statistics grouped ``by`` recipe | skill | cause | day | param:NAME (rows as in docs/cli.md).

    ``since`` is an ISO date or time (UTC) compared with the run's start. ``labelled`` (default) counts
    outcomes and causes after operator labels; False counts them as the runner recorded them.
    """
    db = store.db
    run_outcomes = "run_outcomes" if labelled else _RECORDED_RUNS
    attempt_outcomes = "attempt_outcomes" if labelled else _RECORDED_ATTEMPTS
    if by == "recipe":
        extra, args = _filters(recipe, since, "started")
        rows = db.query(
            f"SELECT recipe, COUNT(*) AS runs, SUM(final_outcome = 'success') AS successes FROM {run_outcomes}"
            f" WHERE final_outcome IN ('success', 'failure'){extra} GROUP BY recipe ORDER BY recipe", args)
        return [_rate_row(dict(r), "runs") for r in rows]
    if by == "skill":
        extra, args = _filters(recipe, since, "run_started")
        rows = db.query(
            "SELECT recipe, skill, COUNT(*) AS attempts, SUM(final_outcome = 'success') AS successes"
            f" FROM {attempt_outcomes} WHERE final_outcome IN ('success', 'failure'){extra}"
            " GROUP BY recipe, skill ORDER BY recipe, skill", args)
        return [_rate_row(dict(r), "attempts") for r in rows]
    if by == "day":
        extra, args = _filters(recipe, since, "started")
        rows = db.query(
            "SELECT recipe, substr(started, 1, 10) AS day, COUNT(*) AS runs,"
            f" SUM(final_outcome = 'success') AS successes FROM {run_outcomes}"
            f" WHERE final_outcome IN ('success', 'failure'){extra} GROUP BY recipe, day ORDER BY recipe, day",
            args)
        return [_rate_row(dict(r), "runs") for r in rows]
    if by == "cause":
        extra, args = _filters(recipe, since, "started")
        totals = {r["recipe"]: r["n"] for r in db.query(
            f"SELECT recipe, COUNT(*) AS n FROM {run_outcomes}"
            f" WHERE final_outcome IN ('success', 'failure'){extra} GROUP BY recipe", args)}
        rows = db.query(
            f"SELECT recipe, COALESCE(final_cause, 'unknown') AS cause, COUNT(*) AS runs FROM {run_outcomes}"
            f" WHERE final_outcome = 'failure'{extra} GROUP BY recipe, cause ORDER BY recipe, runs DESC, cause",
            args)
        out = []
        for r in rows:
            n = totals[r["recipe"]]
            lo, hi = wilson_interval(r["runs"], n)
            out.append({"recipe": r["recipe"], "cause": r["cause"], "runs": r["runs"], "of_runs": n,
                        "rate": round(r["runs"] / n, 4), "lo": round(lo, 4), "hi": round(hi, 4)})
        return out
    if by.startswith("param:") and len(by) > len("param:"):
        name = by[len("param:"):]
        extra, args = _filters(recipe, since, "started")
        rows = db.query(
            "SELECT recipe, json_extract(params_json, '$.' || ?) AS value, COUNT(*) AS runs,"
            f" SUM(final_outcome = 'success') AS successes FROM {run_outcomes}"
            f" WHERE final_outcome IN ('success', 'failure'){extra}"
            " GROUP BY recipe, value ORDER BY recipe, value", [f'"{name}"', *args])
        return [_rate_row({"recipe": r["recipe"], "param": name, "value": r["value"], "runs": r["runs"],
                           "successes": r["successes"]}, "runs") for r in rows]
    raise StoreError(f"--by {by!r}: use one of recipe, skill, cause, day, param:NAME")


def leading_causes(store: Store, run_ids: list[int], limit: int = 3) -> list[tuple[str, int]]:
    """The most frequent failure causes among ``run_ids``, as (cause, count), most frequent first."""
    if not run_ids:
        return []
    marks = ", ".join("?" for _ in run_ids)
    rows = store.db.conn.execute(
        f"SELECT COALESCE(failure_cause, 'unknown'), COUNT(*) AS n FROM runs WHERE id IN ({marks})"
        " AND outcome = 'failure' GROUP BY 1 ORDER BY n DESC, 1 LIMIT ?", [*run_ids, limit]).fetchall()
    return [(c, n) for c, n in rows]


RUN_LIST_COLUMNS = ("id", "batch", "trial", "recipe", "outcome", "failure_cause", "duration_s", "started",
                    "seed", "trial_seed")


def recipe_names(store: Store) -> list[str]:
    """The names of the recipes that have runs in the log, sorted (what a recipe filter offers)."""
    return [r[0] for r in store.db.conn.execute("SELECT DISTINCT recipe FROM runs ORDER BY recipe")]


def list_runs(store: Store, *, recipe: str | None = None, limit: int = 20) -> list[dict[str, Any]]:
    """The newest runs first (the columns of RUN_LIST_COLUMNS; outcome and cause after labels)."""
    args: list[Any] = []
    where = ""
    if recipe:
        where = " WHERE recipe = ?"
        args.append(recipe)
    rows = store.db.query(
        "SELECT id, batch, trial, recipe, final_outcome AS outcome, final_cause AS failure_cause, duration_s,"
        f" started, seed, trial_seed FROM run_outcomes{where} ORDER BY id DESC LIMIT ?", [*args, limit])
    return [dict(r) for r in rows]


def find_runs(store: Store, *, recipe: str | None = None, outcome: str | None = None, since: str | None = None,
              until: str | None = None, limit: int = 500) -> list[dict[str, Any]]:
    """Runs newest first, filtered for the history view: by recipe name, by outcome (after labels), and by
    start date (``since`` ≤ started, started < the day after ``until``; ISO dates, UTC).

    Each row has the `list_runs` columns plus ``recorded_outcome``/``recorded_cause`` (as the runner wrote
    them), ``labelled`` (0/1) and ``message``.
    """
    where, args = [], []
    if recipe:
        where.append("recipe = ?")
        args.append(recipe)
    if outcome:
        where.append("final_outcome = ?")
        args.append(outcome)
    if since:
        where.append("started >= ?")
        args.append(since)
    if until:
        where.append("started < date(?, '+1 day')")
        args.append(until[:10])
    sql = ("SELECT id, batch, trial, recipe, final_outcome AS outcome, final_cause AS failure_cause, duration_s,"
           " started, seed, trial_seed, outcome AS recorded_outcome, failure_cause AS recorded_cause, labelled,"
           " message FROM run_outcomes" + (" WHERE " + " AND ".join(where) if where else "")
           + " ORDER BY id DESC LIMIT ?")
    return [dict(r) for r in store.db.query(sql, [*args, limit])]


def _loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def run_detail(store: Store, run_id: int) -> dict[str, Any]:
    """Everything about one run: the run row, its attempts (with params, measurements, artifacts), its
    artifacts, the number of events, and operator labels."""
    run = store.run(run_id)
    run["params"] = _loads(run.pop("params_json"))
    run["world"] = _loads(run.pop("world_json"))
    artifacts = [dict(r) for r in store.db.query(
        "SELECT id, attempt, kind, path FROM artifacts WHERE run = ? ORDER BY id", [run_id])]
    by_attempt: dict[int | None, list[dict]] = {}
    for a in artifacts:
        by_attempt.setdefault(a["attempt"], []).append({"kind": a["kind"], "path": a["path"]})
    attempts = []
    for a in store.db.query("SELECT * FROM attempts WHERE run = ? ORDER BY seq", [run_id]):
        a = dict(a)
        a["params"] = _loads(a.pop("params_json"))
        a["measurements"] = _loads(a.pop("measurements_json")) or {}
        a["artifacts"] = by_attempt.get(a["id"], [])
        attempts.append(a)
    n_events = store.db.conn.execute("SELECT COUNT(*) FROM events WHERE run = ?", (run_id,)).fetchone()[0]
    labels = [dict(r) for r in store.db.query(
        "SELECT id, attempt, outcome, cause, note, author, created FROM labels WHERE run = ?"
        " OR attempt IN (SELECT id FROM attempts WHERE run = ?) ORDER BY id", [run_id, run_id])]
    return {"run": run, "attempts": attempts, "artifacts": artifacts, "events": n_events, "labels": labels}


def events(store: Store, run_id: int) -> list[dict[str, Any]]:
    """The node-status events of a run in order (tick, t, node, status, message)."""
    return [dict(r) for r in store.db.query(
        "SELECT tick, t, node, status, message FROM events WHERE run = ? ORDER BY id", [run_id])]
