"""The run log: one SQLite file (WAL) that the runner writes and the CLI, TUI and Datasette read.

`Store` opens (and creates) the file, migrates it (`cell.store.migrations`), and on every open marks runs
that a dead process left ``running`` as ``aborted`` — a run killed with SIGKILL leaves a consistent log
because every row is written in its own short transaction and WAL keeps the file readable at any moment.

Writes go through one connection guarded by a lock, so the runner may live in a worker thread while the UI
reads. Node-status events are the high-volume write: the runner buffers them and hands batches to an
`EventWriter`, a background thread that inserts each batch in one transaction (SQLite does its work with
the GIL released), so a tick costs a list append, not an insert.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import sqlite3
import subprocess
import queue
import threading
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from functools import lru_cache
from itertools import chain
from pathlib import Path
from typing import Any

import platformdirs
import sqlite_utils

from cell.errors import CellError
from cell.store.migrations import migrate

DB_NAME = "cell.db"


class StoreError(CellError):
    """The run log cannot be opened or a run id does not exist."""


def cell_home() -> Path:
    """The data directory: ``$CELL_HOME``, else the platform's user data dir for harnesscell."""
    env = os.environ.get("CELL_HOME")
    return Path(env).expanduser() if env else Path(platformdirs.user_data_dir("harnesscell"))


def default_db_path() -> Path:
    return cell_home() / DB_NAME


def utc_now() -> str:
    """UTC wall time, ISO-8601 with milliseconds (sorts as text)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


@lru_cache(maxsize=1)
def code_version() -> str:
    """``harnesscell <version>`` plus ``git describe --always --dirty`` of the source tree when it is a clone."""
    from cell import __version__

    version = f"harnesscell {__version__}"
    src = Path(__file__).resolve().parents[2]
    if (src / ".git").exists():
        try:
            out = subprocess.run(["git", "-C", str(src), "describe", "--always", "--dirty", "--tags"],
                                 capture_output=True, text=True, timeout=3)
            if out.returncode == 0 and out.stdout.strip():
                version += f" ({out.stdout.strip()})"
        except (OSError, subprocess.SubprocessError):
            pass
    return version


def _proc_start(pid: int) -> int | None:
    """Start time of process ``pid`` in clock ticks since boot (Linux /proc), None when unknown or dead/zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
    if fields[0] in ("Z", "X"):  # a zombie has exited; only its parent has not reaped it yet
        return None
    return int(fields[19])


def _process_alive(pid: int, pid_start: int | None) -> bool:
    if Path("/proc").is_dir():
        start = _proc_start(pid)
        if start is None:
            return False
        return pid_start is None or start == pid_start  # a different start time: the pid was reused
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: rows per multi-row INSERT: 6 parameters a row, within SQLite's variable limit (32766 since 3.32, else 999)
_EVENT_CHUNK = 500 if sqlite3.sqlite_version_info >= (3, 32, 0) else 166


@lru_cache(maxsize=8)
def _events_insert(n: int) -> str:
    return "INSERT INTO events (run, tick, t, node, status, message) VALUES " + ", ".join(["(?, ?, ?, ?, ?, ?)"] * n)


def _r6(x: float | None) -> float | None:
    """Cell times to the microsecond (sums of tick periods carry float noise like 0.020000000000000018)."""
    return None if x is None else round(float(x), 6)


def _json(value: Any) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True, default=str)


class Store:
    """The run log at ``path`` (default ``$CELL_HOME/cell.db``); artifacts live in ``<dir>/artifacts/<run id>/``
    for a file named cell.db, else in ``<dir>/<stem>-artifacts/<run id>/``.

    Attributes:
        path: the database file.
        db: the sqlite-utils Database (for queries; write through the methods here).
        artifacts_dir: where runs put their files, one folder per run id.
        recovered: run ids this open marked ``aborted`` (their process had died while they were running).
    """

    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path is not None else default_db_path()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            conn = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None, timeout=10.0)
            self.db = sqlite_utils.Database(conn)
            self.db.enable_wal()
            conn.execute("PRAGMA synchronous = NORMAL")  # with WAL: durable against a process crash
            conn.execute("PRAGMA foreign_keys = ON")
            migrate(self.db)
        except sqlite3.DatabaseError as e:
            raise StoreError(f"{self.path}: cannot open the run log: {e} (is it an SQLite file? use --db)") from None
        except OSError as e:
            raise StoreError(f"{self.path}: cannot create the run log: {e.strerror}; set CELL_HOME or use --db") from None
        # the default log keeps $CELL_HOME/artifacts; any other file its own folder beside it, so two logs
        # in one directory never share run-id folders
        name = "artifacts" if self.path.name == DB_NAME else f"{self.path.stem}-artifacts"
        self.artifacts_dir = self.path.parent / name
        self._lock = threading.RLock()
        self.host = socket.gethostname()
        self.pid = os.getpid()
        self.pid_start = _proc_start(self.pid)
        self.recovered = self.mark_dead_runs_aborted()
        self._event_writer: EventWriter | None = None

    def event_writer(self) -> "EventWriter":
        """This store's background event writer (started on first use, stopped by `close`)."""
        with self._lock:
            if self._event_writer is None:
                self._event_writer = EventWriter(self)
            return self._event_writer

    # --- lifecycle ---------------------------------------------------------------------------------
    def close(self) -> None:
        if self._event_writer is not None:
            self._event_writer.close()
            self._event_writer = None
        with self._lock:
            self.db.conn.close()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _write(self, sql: str, params: Sequence[Any] = ()) -> sqlite3.Cursor:
        with self._lock:
            return self.db.conn.execute(sql, params)

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction under the store's lock: COMMIT when the block ends, ROLLBACK (and the error
        goes on) when it raises — so a crash mid-way leaves none of the block's rows."""
        with self._lock:
            conn = self.db.conn
            conn.execute("BEGIN")
            try:
                yield conn
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise

    # --- crash recovery --------------------------------------------------------------------------
    def mark_dead_runs_aborted(self) -> list[int]:
        """Mark ``running`` runs of this host whose process is gone as ``aborted``; returns their ids.

        Runs of another host are left alone (their process cannot be checked from here).
        """
        rows = self.db.conn.execute(
            "SELECT id, pid, pid_start FROM runs WHERE outcome = 'running' AND host = ?", (self.host,)).fetchall()
        dead = [rid for rid, pid, start in rows if pid is None or not _process_alive(int(pid), start)]
        for rid in dead:
            last = self.db.conn.execute("SELECT MAX(t) FROM events WHERE run = ?", (rid,)).fetchone()[0]
            self._write(
                "UPDATE runs SET outcome = 'aborted', failure_cause = 'process_died', ended = ?, duration_s = ?,"
                " message = 'the process running this trial ended without closing it (killed or crashed)'"
                " WHERE id = ? AND outcome = 'running'", (utc_now(), last, rid))
        return dead

    # --- runs --------------------------------------------------------------------------------------
    def start_run(self, *, batch: str, trial: int, recipe: str, recipe_path: str | None = None,
                  recipe_hash: str | None = None, params: dict | None = None, cell: str | None = None,
                  cell_path: str | None = None, cell_hash: str | None = None, seed: int | None = None,
                  trial_seed: int | None = None, world: dict | None = None) -> int:
        """Insert a run in state ``running`` (with this process's pid and host) and return its id."""
        cur = self._write(
            "INSERT INTO runs (batch, trial, recipe, recipe_path, recipe_hash, params_json, code_version, cell,"
            " cell_path, cell_hash, seed, trial_seed, started, outcome, pid, pid_start, host, world_json)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, ?, ?)",
            (batch, trial, recipe, recipe_path, recipe_hash, _json(params or {}), code_version(), cell, cell_path,
             cell_hash, seed, trial_seed, utc_now(), self.pid, self.pid_start, self.host, _json(world)))
        return int(cur.lastrowid)

    def set_world(self, run_id: int, world: dict | None) -> None:
        """Record the simulator's sampled randomisation of this run (JSON)."""
        self._write("UPDATE runs SET world_json = ? WHERE id = ?", (_json(world), run_id))

    def end_run(self, run_id: int, outcome: str, *, failure_cause: str | None = None, message: str = "",
                duration_s: float | None = None, wall_s: float | None = None, ticks: int | None = None) -> None:
        """Close a run with its outcome (success | failure | stopped | estopped | aborted)."""
        self._write("UPDATE runs SET outcome = ?, failure_cause = ?, message = ?, duration_s = ?, wall_s = ?,"
                    " ticks = ?, ended = ? WHERE id = ?",
                    (outcome, failure_cause, message or None, duration_s, wall_s, ticks, utc_now(), run_id))

    def run(self, run_id: int) -> dict:
        """The row of run ``run_id`` (StoreError when there is none)."""
        rows = list(self.db.query("SELECT * FROM runs WHERE id = ?", [run_id]))
        if not rows:
            raise StoreError(f"no run {run_id} in {self.path}; see `cell runs`")
        return rows[0]

    # --- attempts, artifacts, events ---------------------------------------------------------------
    def add_attempt(self, run_id: int, seq: int, record: Any) -> int:
        """Insert a finished `skills.base.AttemptRecord` and its artifacts (one transaction); returns its id."""
        wall = _dt.datetime.fromtimestamp(record.wall_started, _dt.timezone.utc).isoformat(timespec="milliseconds")
        duration = None if record.ended is None else record.ended - record.started
        with self._transaction() as conn:
            cur = conn.execute(
                "INSERT INTO attempts (run, seq, skill, node_path, params_json, started, t_start, t_end,"
                " duration_s, outcome, cause, message, measurements_json)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, seq, record.skill, record.node_path, _json(record.params), wall, _r6(record.started),
                 _r6(record.ended), _r6(duration), record.outcome or "failure", record.cause,
                 record.message or None,
                 _json(record.measurements)))
            attempt_id = int(cur.lastrowid)
            conn.executemany("INSERT INTO artifacts (run, attempt, kind, path) VALUES (?, ?, ?, ?)",
                             [(run_id, attempt_id, kind, str(path)) for kind, path in record.artifacts])
        return attempt_id

    def add_events(self, rows: Iterable[tuple[int, int, float, str, str, str | None]]) -> None:
        """Insert events ``(run, tick, t, node, status, message)`` in one transaction.

        Rows go in as multi-row ``INSERT … VALUES (…), (…)`` statements of `_EVENT_CHUNK` rows: one SQLite
        step (and one GIL release) per chunk instead of per row — about 30 % less CPU than executemany.
        """
        rows = list(rows)
        with self._transaction() as conn:
            for k in range(0, len(rows), _EVENT_CHUNK):
                part = rows[k:k + _EVENT_CHUNK]
                conn.execute(_events_insert(len(part)), list(chain.from_iterable(part)))

    # --- operator labels ---------------------------------------------------------------------------
    def add_label(self, *, run: int | None = None, attempt: int | None = None, outcome: str | None = None,
                  cause: str | None = None, note: str = "", author: str | None = None) -> int:
        """Record an operator's correction of a run's (or an attempt's) outcome and/or cause.

        The views ``run_outcomes``/``attempt_outcomes`` (and so `cell stats`) use the newest label's outcome
        and cause in place of the recorded ones. Give ``attempt`` to label an attempt, else ``run``.
        """
        if run is None and attempt is None:
            raise StoreError("a label needs a run or an attempt id")
        if outcome is not None and outcome not in ("success", "failure"):
            raise StoreError(f"label outcome must be 'success' or 'failure', got {outcome!r}")
        if attempt is not None:
            row = self.db.conn.execute("SELECT run FROM attempts WHERE id = ?", (attempt,)).fetchone()
            if row is None:
                raise StoreError(f"no attempt {attempt} in {self.path}")
            run = run if run is not None else row[0]
        else:
            self.run(run)  # raises if missing
        cur = self._write("INSERT INTO labels (run, attempt, outcome, cause, note, author, created)"
                          " VALUES (?, ?, ?, ?, ?, ?, ?)",
                          (run if attempt is None else None, attempt, outcome, cause, note or None,
                           author or os.environ.get("USER"), utc_now()))
        return int(cur.lastrowid)


class EventWriter:
    """A background thread that writes batches of events (`Store.add_events`) so the tick loop never waits
    for SQLite. ``submit`` returns at once; ``drain`` blocks until everything submitted is written and
    re-raises a write error. One writer per store; it stops with ``close``.
    """

    def __init__(self, store: Store):
        self.store = store
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._pending = 0
        self._cond = threading.Condition()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="cell-store-events", daemon=True)
        self._thread.start()

    def submit(self, rows: list[tuple]) -> None:
        with self._cond:
            self._pending += 1
        self._queue.put(rows)

    def _work(self) -> None:
        while True:
            rows = self._queue.get()
            if rows is None:
                return
            try:
                self.store.add_events(rows)
            except BaseException as e:  # kept for drain(): the runner's thread reports it
                self._error = e
            with self._cond:
                self._pending -= 1
                self._cond.notify_all()

    def drain(self, timeout: float | None = 30.0) -> None:
        """Wait until every submitted batch is in the database."""
        with self._cond:
            self._cond.wait_for(lambda: self._pending == 0, timeout=timeout)
        if self._error is not None:
            error, self._error = self._error, None
            raise StoreError(f"{self.store.path}: writing events failed: {error}")

    def close(self) -> None:
        self.drain()
        self._queue.put(None)
        self._thread.join(5)
