"""Schema of the run log, as an ordered list of named migrations recorded in ``_migrations``.

Each migration is a function that takes the sqlite-utils `Database` and changes the schema once; its name is
written to ``_migrations`` in the same transaction, so a database is always at a known step (simonw/llm
style). Add a new function at the end — never edit one that has shipped.

Tables (times: ``started``/``ended`` are UTC ISO-8601 wall times; ``t``, ``t_start``, ``t_end`` are cell-clock
seconds since the cell was opened, which on the simulated cell is simulated time):

- ``runs``: one trial of a recipe. ``batch`` groups the trials of one ``cell run``; outcome is one of
  running | success | failure | aborted | stopped | estopped.
- ``attempts``: one execution of one skill (params, outcome, cause, measurements as JSON).
- ``events``: every behaviour-tree node status change (``tick``, ``t``, node path, status, message).
- ``artifacts``: files written by a run (images, traces), by attempt.
- ``labels``: operator corrections of a run's or an attempt's outcome/cause, added afterwards.

Views (open the file in Datasette): ``run_outcomes`` / ``attempt_outcomes`` (outcome and cause after the
newest operator label), ``success_by_recipe``, ``success_by_skill``, ``failure_causes``.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable

import sqlite_utils

RUN_OUTCOMES = ("running", "success", "failure", "aborted", "stopped", "estopped")

MIGRATIONS: list[Callable[[sqlite_utils.Database], None]] = []


def migration(fn: Callable[[sqlite_utils.Database], None]) -> Callable[[sqlite_utils.Database], None]:
    """Register ``fn`` as the next migration (order of definition = order of application)."""
    MIGRATIONS.append(fn)
    return fn


def migrate(db: sqlite_utils.Database) -> list[str]:
    """Apply every migration not yet recorded in ``_migrations``; returns the names applied now."""
    conn = db.conn
    conn.execute("CREATE TABLE IF NOT EXISTS _migrations (name TEXT PRIMARY KEY, applied_at TEXT NOT NULL)")
    done = {row[0] for row in conn.execute("SELECT name FROM _migrations")}
    applied = []
    for fn in MIGRATIONS:
        if fn.__name__ in done:
            continue
        conn.execute("BEGIN IMMEDIATE")
        try:
            # a second process may have migrated while we waited for the write lock
            if conn.execute("SELECT 1 FROM _migrations WHERE name = ?", (fn.__name__,)).fetchone():
                conn.execute("COMMIT")
                continue
            fn(db)
            conn.execute("INSERT INTO _migrations (name, applied_at) VALUES (?, ?)",
                         (fn.__name__, _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")))
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        applied.append(fn.__name__)
    return applied


def _script(db: sqlite_utils.Database, sql: str) -> None:
    # statement by statement: executescript() would commit the migration's open transaction
    for stmt in sql.split(";"):
        if stmt.strip():
            db.conn.execute(stmt)


@migration
def m001_runs_attempts_events_artifacts(db: sqlite_utils.Database) -> None:
    outcomes = ", ".join(f"'{o}'" for o in RUN_OUTCOMES)
    _script(db, f"""
    CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        batch TEXT NOT NULL,
        trial INTEGER NOT NULL,
        recipe TEXT NOT NULL,
        recipe_path TEXT,
        recipe_hash TEXT,
        params_json TEXT,
        code_version TEXT,
        cell TEXT,
        cell_path TEXT,
        cell_hash TEXT,
        seed INTEGER,
        trial_seed INTEGER,
        started TEXT NOT NULL,
        ended TEXT,
        outcome TEXT NOT NULL DEFAULT 'running' CHECK (outcome IN ({outcomes})),
        failure_cause TEXT,
        message TEXT,
        duration_s REAL,
        wall_s REAL,
        ticks INTEGER,
        pid INTEGER,
        pid_start INTEGER,
        host TEXT,
        world_json TEXT
    );
    CREATE INDEX runs_recipe ON runs (recipe, started);
    CREATE INDEX runs_batch ON runs (batch, trial);
    CREATE INDEX runs_outcome ON runs (outcome);
    CREATE TABLE attempts (
        id INTEGER PRIMARY KEY,
        run INTEGER NOT NULL REFERENCES runs (id),
        seq INTEGER NOT NULL,
        skill TEXT NOT NULL,
        node_path TEXT NOT NULL,
        params_json TEXT,
        started TEXT,
        t_start REAL,
        t_end REAL,
        duration_s REAL,
        outcome TEXT NOT NULL,
        cause TEXT,
        message TEXT,
        measurements_json TEXT
    );
    CREATE INDEX attempts_run ON attempts (run, seq);
    CREATE INDEX attempts_skill ON attempts (skill);
    CREATE TABLE events (
        id INTEGER PRIMARY KEY,
        run INTEGER NOT NULL REFERENCES runs (id),
        tick INTEGER NOT NULL,
        t REAL NOT NULL,
        node TEXT NOT NULL,
        status TEXT NOT NULL,
        message TEXT
    );
    CREATE INDEX events_run ON events (run, tick);
    CREATE TABLE artifacts (
        id INTEGER PRIMARY KEY,
        run INTEGER NOT NULL REFERENCES runs (id),
        attempt INTEGER REFERENCES attempts (id),
        kind TEXT NOT NULL,
        path TEXT NOT NULL
    );
    CREATE INDEX artifacts_run ON artifacts (run)
    """)


@migration
def m002_labels(db: sqlite_utils.Database) -> None:
    _script(db, """
    CREATE TABLE labels (
        id INTEGER PRIMARY KEY,
        run INTEGER REFERENCES runs (id),
        attempt INTEGER REFERENCES attempts (id),
        outcome TEXT,
        cause TEXT,
        note TEXT,
        author TEXT,
        created TEXT NOT NULL,
        CHECK (run IS NOT NULL OR attempt IS NOT NULL)
    );
    CREATE INDEX labels_run ON labels (run);
    CREATE INDEX labels_attempt ON labels (attempt)
    """)


@migration
def m003_outcome_views(db: sqlite_utils.Database) -> None:
    # The newest label with an outcome (or cause) overrides the recorded one; rates count only runs and
    # attempts that ended in success or failure (stopped / estopped / aborted / interrupted are not results).
    _script(db, """
    CREATE VIEW run_outcomes AS
    SELECT r.*,
        COALESCE((SELECT l.outcome FROM labels l WHERE l.run = r.id AND l.attempt IS NULL
                  AND l.outcome IS NOT NULL ORDER BY l.id DESC LIMIT 1), r.outcome) AS final_outcome,
        COALESCE((SELECT l.cause FROM labels l WHERE l.run = r.id AND l.attempt IS NULL
                  AND l.cause IS NOT NULL ORDER BY l.id DESC LIMIT 1), r.failure_cause) AS final_cause,
        EXISTS (SELECT 1 FROM labels l WHERE l.run = r.id AND l.attempt IS NULL) AS labelled
    FROM runs r;
    CREATE VIEW attempt_outcomes AS
    SELECT a.*, r.recipe AS recipe, r.started AS run_started,
        COALESCE((SELECT l.outcome FROM labels l WHERE l.attempt = a.id AND l.outcome IS NOT NULL
                  ORDER BY l.id DESC LIMIT 1), a.outcome) AS final_outcome,
        COALESCE((SELECT l.cause FROM labels l WHERE l.attempt = a.id AND l.cause IS NOT NULL
                  ORDER BY l.id DESC LIMIT 1), a.cause) AS final_cause
    FROM attempts a JOIN runs r ON r.id = a.run;
    CREATE VIEW success_by_recipe AS
    SELECT recipe,
        COUNT(*) AS runs,
        SUM(final_outcome = 'success') AS successes,
        SUM(final_outcome = 'failure') AS failures,
        ROUND(1.0 * SUM(final_outcome = 'success') / COUNT(*), 4) AS rate
    FROM run_outcomes WHERE final_outcome IN ('success', 'failure')
    GROUP BY recipe;
    CREATE VIEW success_by_skill AS
    SELECT recipe, skill,
        COUNT(*) AS attempts,
        SUM(final_outcome = 'success') AS successes,
        ROUND(1.0 * SUM(final_outcome = 'success') / COUNT(*), 4) AS rate
    FROM attempt_outcomes WHERE final_outcome IN ('success', 'failure')
    GROUP BY recipe, skill;
    CREATE VIEW failure_causes AS
    SELECT recipe, COALESCE(final_cause, 'unknown') AS cause, COUNT(*) AS runs
    FROM run_outcomes WHERE final_outcome = 'failure'
    GROUP BY recipe, COALESCE(final_cause, 'unknown')
    ORDER BY recipe, runs DESC
    """)
