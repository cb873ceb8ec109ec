"""The runner: recipe → trials, each on a freshly opened cell, ticking the tree and logging everything.

For each trial the runner opens a fresh cell (``open_cell(config, trial_seed)``; the trial seed comes from
``numpy.random.SeedSequence(seed, spawn_key=(trial,))``, so trial *i* of seed *s* is the same world whichever
trials run before it), builds the tree, calls ``setup(cell=…, sink=…)`` on every node, then ticks the root at
the cell config's ``tick_hz``, calling ``cell.clock.advance(1 / tick_hz)`` after each tick — the simulated
world steps in lockstep (deterministic, faster than real time), a real cell's clock sleeps — until the root
ends in SUCCESS or FAILURE or ``max_duration_s`` of cell time has passed.

What is logged (`cell.store.Store`): the run row (recipe and its content hash, code version, cell config hash,
seed and trial seed, the sim's sampled randomisation), every node status change as an event (the statuses
of all nodes are compared after each tick — a list walk, no py_trees visitor machinery), every skill attempt
through the `AttemptSink` of `skills.base`, artifacts under ``<store dir>/artifacts/<run id>/``.

Control (thread-safe; meant for a UI thread or a signal handler): `request_stop` (also the first Ctrl-C)
interrupts the tree (``root.stop(INVALID)`` → each running skill's ``terminate`` → ``halt``), stops the robot
and ends the run ``stopped``; `estop` stops the robot at the next loop turn (before any further tick or clock
step), moves the lifecycle to ``estopped`` and ends the run ``estopped``; `pause`/`resume` stop and restart
ticking (the simulated clock does not advance while paused). A skill that hits a `DeviceError` faults the
cell: the tree is interrupted, the run fails with cause ``device_fault`` and the lifecycle goes ``faulted``.
After a stop, e-stop or fault no further trials start.

Events for a UI (``on_event``): called from the runner's thread with one of `TrialStarted`, `Tick`,
`AttemptFinished`, `TrialEnded`, `StateChanged`. Keep the callback cheap (post a message, append to a
queue); it runs inside the tick loop. `Tick` comes once per tick with every node's status.

Sim randomisation hook: if the opened cell's ``truth`` has an attribute ``sampled`` (a JSON-able dict of what
the world randomised: cable length, colours, poses …), it is stored in ``runs.world_json``. The runner reads
only that attribute of the ground truth and gives nothing of it to the skills.
"""

from __future__ import annotations

import operator
import signal
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import compress
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from cell.config import CellConfig, load_cell_config
from cell.devices import open_cell
from cell.devices.base import Cell
from cell.errors import CellError, ConfigError, DeviceError, EmergencyStop, LifecycleError
from cell.lifecycle import CellLifecycle
from cell.store import Store
from skills.base import AttemptRecord, Skill, node_path

#: Events are handed to the store at least this often (wall seconds) and whenever this many are buffered;
#: what a SIGKILL can lose is at most that window of node-status events (never a run row or an attempt).
EVENT_FLUSH_S = 0.25
EVENT_FLUSH_ROWS = 2000

DEFAULT_MAX_DURATION_S = 600.0


# --- recipes written in Python -------------------------------------------------------------------
@dataclass
class TreeRecipe:
    """A recipe whose tree is built by Python code (tests, notebooks); the YAML `cell.recipes.Recipe` has the
    same fields, and is built with `skills.builder.build_tree` instead of ``make_tree``."""

    name: str
    make_tree: Callable[[], py_trees.behaviour.Behaviour]
    cell: str | Path = "sim"
    trials: int = 1
    params: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    path: Path | None = None
    cell_path: Path | None = None
    content_hash: str = ""


def build_recipe_tree(recipe: Any) -> py_trees.behaviour.Behaviour:
    """A fresh tree for one trial of ``recipe``."""
    make_tree = getattr(recipe, "make_tree", None)
    if make_tree is not None:
        return make_tree()
    from skills.builder import build_tree

    return build_tree(recipe)


def trial_seed(seed: int, trial: int) -> int:
    """The world seed of trial ``trial`` (0-based) of a batch seeded ``seed``: a 32-bit int (SeedSequence)."""
    return int(np.random.SeedSequence(int(seed), spawn_key=(int(trial),)).generate_state(1, dtype=np.uint32)[0])


# --- events for UIs ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialStarted:
    batch: str
    run_id: int
    trial: int  # 0-based
    trials: int
    trial_seed: int
    recipe: str


@dataclass(frozen=True)
class Tick:
    """After each tick: ``statuses`` maps every node path to its status value ('RUNNING', 'SUCCESS', …) —
    treat it as read-only: a tick that changed nothing passes the previous tick's dict again; ``changed``
    lists (path, status, message) of the nodes whose status changed in this tick."""

    run_id: int
    tick: int
    t: float  # cell-clock seconds
    statuses: dict[str, str]
    changed: tuple[tuple[str, str, str | None], ...]


@dataclass(frozen=True)
class AttemptFinished:
    run_id: int
    attempt_id: int
    record: AttemptRecord


@dataclass(frozen=True)
class TrialEnded:
    run_id: int
    trial: int
    outcome: str  # success | failure | stopped | estopped
    failure_cause: str | None
    duration_s: float  # cell-clock seconds


@dataclass(frozen=True)
class StateChanged:
    old: str
    new: str
    trigger: str


RunnerEvent = TrialStarted | Tick | AttemptFinished | TrialEnded | StateChanged


# --- the per-run attempt sink ------------------------------------------------------------------------
class RunRecorder:
    """The `AttemptSink` of one run: artifacts under ``<artifacts>/<run id>/``, attempts into the store."""

    def __init__(self, store: Store, run_id: int, on_attempt: Callable[[int, AttemptRecord], None]):
        self.store = store
        self.run_id = run_id
        self.dir = store.artifacts_dir / str(run_id)
        self.records: list[AttemptRecord] = []
        self._n_artifacts = 0
        self._on_attempt = on_attempt

    def artifact_path(self, record: AttemptRecord, filename: str) -> Path:
        self._n_artifacts += 1
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in filename)
        return self.dir / f"{self._n_artifacts:03d}-{record.skill or 'skill'}-{safe}"

    def attempt_finished(self, record: AttemptRecord) -> None:
        self.records.append(record)
        attempt_id = self.store.add_attempt(self.run_id, len(self.records), record)
        self._on_attempt(attempt_id, record)


# --- the tick loop -----------------------------------------------------------------------------------
class TickLoop:
    """Ticks one tree on one clock and records node status changes; shared by the runner and the benchmark.

    Events are rows ``(run, tick, t, node_path, status, message)``, buffered and handed to the store's
    background `EventWriter` every `EVENT_FLUSH_S` wall seconds and at the end (`close` waits until they are
    written).
    """

    def __init__(self, root: py_trees.behaviour.Behaviour, *, clock, dt: float, store: Store, run_id: int,
                 on_tick: Callable[[Tick], None] | None = None):
        self.root = root
        self.clock = clock
        self.dt = dt
        self.store = store
        self.run_id = run_id
        self.on_tick = on_tick
        self.nodes = list(root.iterate())
        self.paths = [node_path(n) for n in self.nodes]
        self.last = [n.status for n in self.nodes]
        self.buffer: list[tuple] = []
        self.ticks = 0
        self.writer = store.event_writer()
        self._last_flush = time.monotonic()
        self._status_of = operator.attrgetter("status")
        self._indices = range(len(self.nodes))
        self._statuses: dict[str, str] | None = None

    def record_changes(self) -> list[tuple[str, str, str | None]]:
        """Buffer an event for every node whose status differs from the last look; returns (path, status,
        message) of those when a tick listener wants them. The comparison runs in C (map/compress): a tick
        that changes nothing costs ~2 µs."""
        statuses = list(map(self._status_of, self.nodes))
        last = self.last
        if statuses == last:
            return []
        self.last = statuses
        t, run_id, tick, nodes, paths = self.clock.now(), self.run_id, self.ticks, self.nodes, self.paths
        first = len(self.buffer)
        append = self.buffer.append
        for i in compress(self._indices, map(operator.is_not, statuses, last)):
            # ._value_ is the plain attribute; Enum.value is a slow descriptor
            append((run_id, tick, t, paths[i], statuses[i]._value_, nodes[i].feedback_message or None))
        if self.on_tick is None:
            return []
        return [row[3:] for row in self.buffer[first:]]  # (path, status, message)

    def tick(self) -> Status:
        """One tick of the root, its events recorded (the clock is advanced by the caller)."""
        self.root.tick_once()
        self.ticks += 1
        changed = self.record_changes()
        if self.on_tick is not None:
            if changed or self._statuses is None:  # unchanged: the same (read-only) dict as the last Tick
                self._statuses = dict(zip(self.paths, [s._value_ for s in self.last]))
            self.on_tick(Tick(self.run_id, self.ticks, self.clock.now(), self._statuses, tuple(changed)))
        if len(self.buffer) >= EVENT_FLUSH_ROWS or time.monotonic() - self._last_flush > EVENT_FLUSH_S:
            self.flush()
        return self.root.status

    def flush(self) -> None:
        """Hand the buffered events to the background writer (returns at once)."""
        if self.buffer:
            rows, self.buffer = self.buffer, []
            self.writer.submit(rows)
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Flush and wait until every event of this loop is in the database."""
        self.flush()
        self.writer.drain()


# --- the runner --------------------------------------------------------------------------------------
class _TrialEnd(Exception):
    """Internal: leave the tick loop with an outcome."""

    def __init__(self, outcome: str, cause: str | None = None, message: str = ""):
        self.outcome, self.cause, self.message = outcome, cause, message


class Runner:
    """Runs the trials of one recipe and logs them. One Runner per batch: a stop request sticks to it, so
    make a new Runner (passing the same ``lifecycle``) for the next batch.

    Args:
        recipe: a `cell.recipes.Recipe` (YAML) or a `TreeRecipe` (Python).
        store: the run log to write.
        cell_ref: a cell config path or name overriding the recipe's ``cell``.
        seed: the batch seed; trial *i* gets `trial_seed(seed, i)`.
        trials: number of trials (default: the recipe's).
        realtime: on a simulated cell, also hold the tick rate in wall time (for watching it live).
        on_event: callback for `RunnerEvent`s (runner thread; keep it cheap).
        max_duration_s: cell-clock seconds after which a trial fails with cause ``max_duration``.
        lifecycle: share a `CellLifecycle` between runs (a UI does, so an e-stop outlives one run). The Runner
            listens to it from construction until `run` returns (or raises), then takes its listener off.
        cell_factory: ``(config, seed) -> Cell`` replacing `cell.devices.open_cell` (tests).
        tick_events: send a `Tick` to ``on_event`` after every tick (False: trial and attempt events only).
    """

    def __init__(self, recipe: Any, *, store: Store, cell_ref: str | Path | None = None, seed: int = 0,
                 trials: int | None = None, realtime: bool = False,
                 on_event: Callable[[RunnerEvent], None] | None = None,
                 max_duration_s: float = DEFAULT_MAX_DURATION_S, lifecycle: CellLifecycle | None = None,
                 cell_factory: Callable[[CellConfig, int], Cell] | None = None, tick_events: bool = True):
        self.recipe = recipe
        self.store = store
        self.cell_ref = cell_ref
        self.seed = int(seed)
        self.trials = int(trials if trials is not None else getattr(recipe, "trials", 1))
        if self.trials < 1:
            raise CellError(f"trials must be at least 1, got {self.trials}")
        self.realtime = realtime
        self.on_event = on_event
        self.tick_events = tick_events
        self.max_duration_s = float(max_duration_s)
        self.cell_factory = cell_factory or open_cell
        self.lifecycle = lifecycle or CellLifecycle()
        self.lifecycle.on_change(self._state_changed)
        self.batch = uuid.uuid4().hex[:12]
        self.cell: Cell | None = None  # the cell of the trial in progress
        self._stop = threading.Event()
        self._estop = threading.Event()
        self._wake = threading.Condition()
        self._control = False  # any control request pending: checked once per tick
        self._fault: tuple[AttemptRecord, str] | None = None
        self._sigint_count = 0
        self._run_id: int | None = None

    # --- control (any thread) ------------------------------------------------------------------
    def request_stop(self) -> None:
        """Interrupt the tree, stop the robot, end the run ``stopped``; no further trials."""
        self._stop.set()
        self._poke()

    def estop(self) -> None:
        """E-stop: the robot stops before the next tick; lifecycle → estopped; run ``estopped``."""
        self._estop.set()
        self.lifecycle.estop()
        self._poke()

    def pause(self) -> None:
        """Stop ticking (running → paused); LifecycleError when nothing runs."""
        self.lifecycle.pause()
        self._poke()

    def resume(self) -> None:
        """Tick again (paused → running); LifecycleError when not paused."""
        self.lifecycle.resume()
        self._poke()

    def reset(self) -> None:
        """faulted/estopped → idle, after the operator made the cell safe."""
        self._estop.clear()
        self.lifecycle.reset()

    def _poke(self) -> None:
        self._control = True
        with self._wake:
            self._wake.notify_all()

    # --- events --------------------------------------------------------------------------------
    def _emit(self, event: RunnerEvent) -> None:
        if self.on_event is not None:
            self.on_event(event)

    def _state_changed(self, old: str, new: str, trigger: str) -> None:
        if new != "running":  # leaving running: the tick loop must look at the state
            self._control = True
        self._emit(StateChanged(old, new, trigger))

    def _attempt_finished(self, attempt_id: int, record: AttemptRecord) -> None:
        if record.cause == "device_fault" and self._fault is None:
            self._fault = (record, record.message)
            self._control = True
        self._emit(AttemptFinished(self._run_id, attempt_id, record))

    # --- running -------------------------------------------------------------------------------
    def _cell_config(self) -> CellConfig:
        if self.cell_ref is not None:
            return load_cell_config(self.cell_ref)
        path = getattr(self.recipe, "cell_path", None)
        if path is not None:
            return load_cell_config(path)
        recipe_path = getattr(self.recipe, "path", None)
        return load_cell_config(self.recipe.cell, Path(recipe_path).parent if recipe_path else None)

    def run(self) -> dict[str, Any]:
        """Run the trials; returns ``{"recipe", "batch", "trials", "successes", "runs": [{"id", "outcome",
        "failure_cause", "duration_s"}]}`` (``runs`` holds the trials that ran; a stop ends the batch early).

        Raises ConfigError (bad cell config) before any run is logged; LifecycleError when the cell is
        faulted or e-stopped (reset it first).
        """
        try:
            runs = self._run_batch()
        finally:
            # the batch is over: a shared lifecycle (the UI's) outlives this Runner, so stop listening to it
            self.lifecycle.remove_listener(self._state_changed)
        successes = sum(1 for r in runs if r["outcome"] == "success")
        return {"recipe": self.recipe.name, "batch": self.batch, "trials": self.trials, "successes": successes,
                "runs": runs}

    def _run_batch(self) -> list[dict[str, Any]]:
        """Connect the cell, run the trials until done or stopped, disconnect; the trials' summaries."""
        config = self._cell_config()
        if self.lifecycle.state == "offline":
            self.lifecycle.connect()
        elif self.lifecycle.state != "idle":
            self.lifecycle.start()  # raises the lifecycle's one-line reason (estopped, faulted, running)
        runs: list[dict[str, Any]] = []
        restore = self._install_sigint()
        try:
            for trial in range(self.trials):
                if self._stop.is_set() or self._estop.is_set() or self.lifecycle.state != "idle":
                    break
                runs.append(self._run_trial(config, trial))
        finally:
            restore()
        if self.lifecycle.state == "idle":
            try:
                self.lifecycle.disconnect()
            except LifecycleError:  # e-stopped or faulted by another thread just now: that state stays
                pass
        return runs

    def _install_sigint(self) -> Callable[[], None]:
        """First Ctrl-C: a clean stop; a second one: KeyboardInterrupt (handled as a stop by the loop)."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def on_sigint(signum, frame):
            self._sigint_count += 1
            if self._sigint_count > 1:
                raise KeyboardInterrupt
            self.request_stop()

        previous = signal.signal(signal.SIGINT, on_sigint)
        return lambda: signal.signal(signal.SIGINT, previous)

    def _run_trial(self, config: CellConfig, trial: int) -> dict[str, Any]:
        recipe = self.recipe
        tseed = trial_seed(self.seed, trial)
        run_id = self.store.start_run(
            batch=self.batch, trial=trial, recipe=recipe.name,
            recipe_path=str(recipe.path) if getattr(recipe, "path", None) else None,
            recipe_hash=getattr(recipe, "content_hash", None) or None, params=getattr(recipe, "params", None),
            cell=config.name, cell_path=str(config.path) if config.path else None, cell_hash=config.content_hash,
            seed=self.seed, trial_seed=tseed)
        self._run_id = run_id
        self._fault = None
        wall0 = time.monotonic()
        loop: TickLoop | None = None
        duration = 0.0
        try:
            self._emit(TrialStarted(self.batch, run_id, trial, self.trials, tseed, recipe.name))
            try:
                try:
                    cell = self.cell_factory(config, tseed)
                except DeviceError as e:
                    self.lifecycle.fault()
                    raise _TrialEnd("failure", "device_fault", str(e)) from None
                except ConfigError as e:  # a user mistake in the cell config: say it once, run nothing more
                    self.store.end_run(run_id, "failure", failure_cause="config_error", message=str(e))
                    self._stop.set()
                    raise
                except CellError as e:
                    raise _TrialEnd("failure", "internal_error", f"opening the cell: {e}") from None
                except Exception as e:  # a bug in a device implementation: logged, the batch goes on
                    raise _TrialEnd("failure", "internal_error",
                                    f"opening the cell: {type(e).__name__}: {e}\n{traceback.format_exc(limit=6)}"
                                    ) from None
                self.cell = cell
                try:
                    sampled = getattr(cell.truth, "sampled", None) if cell.truth is not None else None
                    if sampled:
                        self.store.set_world(run_id, dict(sampled))
                    py_trees.blackboard.Blackboard.storage.clear()  # nothing leaks from the previous trial
                    root = build_recipe_tree(recipe)
                    recorder = RunRecorder(self.store, run_id, self._attempt_finished)
                    for node in root.iterate():
                        node.setup(cell=cell, sink=recorder)
                    t0 = cell.clock.now()
                    loop = TickLoop(root, clock=cell.clock, dt=1.0 / config.tick_hz, store=self.store,
                                    run_id=run_id,
                                    on_tick=self._emit if self.on_event is not None and self.tick_events else None)
                    self._start_lifecycle()
                    try:
                        end = self._tick_until_done(cell, loop, recorder, t0)
                    finally:
                        duration = cell.clock.now() - t0
                finally:
                    self._close_cell(cell, loop)
            except _TrialEnd as e:
                end = e
            except ConfigError:
                raise
            except CellError as e:  # e.g. a tree that cannot be set up on this cell: the trial fails, with why
                end = _TrialEnd("failure", "internal_error", str(e))
        except BaseException as e:  # never leave the row `running` while this process lives on
            if not isinstance(e, ConfigError):
                self.store.end_run(run_id, "aborted", failure_cause="internal_error",
                                   message=f"{type(e).__name__}: {e}", duration_s=round(duration, 6),
                                   wall_s=round(time.monotonic() - wall0, 6))
            self._finish_lifecycle()
            raise
        self._finish_lifecycle()
        self.store.end_run(run_id, end.outcome, failure_cause=end.cause, message=end.message,
                           duration_s=round(duration, 6), wall_s=round(time.monotonic() - wall0, 6),
                           ticks=loop.ticks if loop is not None else 0)
        self._emit(TrialEnded(run_id, trial, end.outcome, end.cause, duration))
        return {"id": run_id, "outcome": end.outcome, "failure_cause": end.cause, "duration_s": round(duration, 4)}

    def _start_lifecycle(self) -> None:
        """idle → running; an e-stop or fault that arrived while the cell was opening ends the trial."""
        try:
            self.lifecycle.start()
        except LifecycleError:
            if self.lifecycle.state == "estopped":
                raise _TrialEnd("estopped", None, "e-stopped before the first tick") from None
            if self.lifecycle.state == "faulted":
                raise _TrialEnd("failure", "device_fault", "the cell faulted before the first tick") from None
            raise

    def _finish_lifecycle(self) -> None:
        """running/paused → idle, unless another thread e-stopped or faulted the cell meanwhile (kept)."""
        if self.lifecycle.state in ("running", "paused"):
            try:
                self.lifecycle.finish()
            except LifecycleError:
                if self.lifecycle.state not in ("estopped", "faulted"):
                    raise

    def _close_cell(self, cell: Cell, loop: TickLoop | None) -> None:
        try:
            if loop is not None:
                for node in loop.nodes:
                    node.shutdown()
        finally:
            if loop is not None:
                loop.close()
            self.cell = None
            cell.close()

    def _tick_until_done(self, cell: Cell, loop: TickLoop, recorder: RunRecorder, t0: float) -> _TrialEnd:
        """Tick until the root ends, a control request or a fault ends the trial; returns how it ended."""
        dt = loop.dt
        robot = cell.robot
        wall_next = time.monotonic()
        try:
            while True:
                if self._control:
                    self._handle_control(cell, loop)
                if robot.emergency_stopped():
                    self.lifecycle.estop()
                    self._halt(cell, loop)
                    return _TrialEnd("estopped", None, "the robot reported an emergency stop")
                try:
                    status = loop.tick()
                except EmergencyStop as e:
                    self.lifecycle.estop()
                    self._halt(cell, loop)
                    return _TrialEnd("estopped", None, str(e))
                if self._fault is not None:
                    self.lifecycle.fault()
                    self._halt(cell, loop)
                    record, message = self._fault
                    return _TrialEnd("failure", "device_fault", f"{record.node_path}: {message}")
                if status == Status.SUCCESS:
                    return _TrialEnd("success")
                if status == Status.FAILURE:
                    cause = failure_cause(loop.root, recorder.records)
                    return _TrialEnd("failure", cause, _failure_message(recorder.records, cause))
                if cell.clock.now() - t0 >= self.max_duration_s:
                    self._halt(cell, loop)
                    return _TrialEnd("failure", "max_duration",
                                     f"the tree was still running after {self.max_duration_s:g} s of cell time")
                cell.clock.advance(dt)
                if self.realtime and cell.config.is_sim:
                    wall_next += dt
                    delay = wall_next - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    else:
                        wall_next = time.monotonic()
        except _TrialEnd as e:
            return e
        except KeyboardInterrupt:
            self._stop.set()
            self._halt(cell, loop)
            return _TrialEnd("stopped", None, "interrupted (Ctrl-C)")
        except Exception as e:  # a bug outside the skills (a composite, a decorator): log it, keep the batch
            self._halt(cell, loop)
            return _TrialEnd("failure", "internal_error",
                             f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=6)}")

    def _handle_control(self, cell: Cell, loop: TickLoop) -> None:
        """Called when a control request is pending; raises _TrialEnd when the trial must end."""
        self._control = False
        while True:
            if self._estop.is_set() or self.lifecycle.state == "estopped":
                self._halt(cell, loop)
                raise _TrialEnd("estopped", None, "e-stop requested")
            if self._stop.is_set():
                self._halt(cell, loop)
                raise _TrialEnd("stopped", None, "stop requested")
            if self.lifecycle.state == "faulted":
                self._halt(cell, loop)
                raise _TrialEnd("failure", "device_fault", "the cell was put in the faulted state")
            if self.lifecycle.state != "paused":
                return
            loop.close()  # paused: everything so far is in the log
            with self._wake:  # paused: no ticks, no clock steps, until resume / stop / e-stop
                self._wake.wait_for(lambda: self.lifecycle.state != "paused" or self._stop.is_set()
                                    or self._estop.is_set(), timeout=1.0)
            self._control = False

    def _halt(self, cell: Cell, loop: TickLoop) -> None:
        """Interrupt the tree (running skills' terminate → halt), then stop the robot; log the final statuses."""
        try:
            loop.root.stop(Status.INVALID)
        finally:
            try:
                cell.robot.stop_l()
            except CellError:
                pass  # a faulted robot may refuse; the cell is closed next anyway
            loop.record_changes()


def failure_cause(root: py_trees.behaviour.Behaviour, records: list[AttemptRecord]) -> str:
    """Why a tree failed: the cause of the failing attempt deepest and last in the failing branch.

    Walks from the root down through children in FAILURE (the last one where several failed, as in a
    selector); a skill at the bottom gives its own cause. A timeout decorator that interrupted its child
    gives ``timeout``. Otherwise the last failed attempt recorded below the deepest failing node, else
    ``"<node name> failed"`` (e.g. an inverter over a success).
    """
    node = root
    while True:
        failing = [c for c in node.children if c.status == Status.FAILURE]
        if not failing:
            break
        node = failing[-1]
    if isinstance(node, Skill) and node.record is not None and node.record.cause:
        return node.record.cause
    if "timeout" in type(node).__name__.lower():
        return "timeout"
    prefix = node_path(node)
    for rec in reversed(records):
        if rec.outcome == "failure" and rec.cause and (rec.node_path == prefix or rec.node_path.startswith(prefix + "/")):
            return rec.cause
    return f"{node.name} failed"


def _failure_message(records: list[AttemptRecord], cause: str) -> str:
    for rec in reversed(records):
        if rec.cause == cause and rec.message:
            return f"{rec.node_path}: {rec.message.splitlines()[0]}"
    return ""
