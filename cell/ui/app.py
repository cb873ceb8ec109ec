"""`cell tui`: the operator terminal UI (Textual) — pick a recipe, run it, watch the tree, stop it, read and
correct the outcomes.

Four screens, switched with the keys 1–4 (always in the footer): **Recipes** (list, detail, start),
**Run** (live tree, running skill, event log, measurements, camera preview; pause/stop/e-stop/reset),
**History** (runs filtered by recipe, outcome and date; a run's attempts and artifacts; operator labels),
**Stats** (success by recipe and skill with Wilson intervals, causes ranked, success per day).

Threads: the app owns one `CellLifecycle` (so an e-stop outlives the run that saw it) and at most one
`Runner`, which runs in a Textual thread worker. The runner's ``on_event`` callback runs in that thread and
only posts typed messages (`cell.ui.messages`) to the app — `post_message` is thread-safe and never blocks,
so the tick loop does not wait on the UI. Ticks are thinned to one every `TICK_MESSAGE_S` wall seconds (the
status changes in between are merged into the next message), which bounds the message rate of a simulated
run going faster than real time. UI controls call the runner's thread-safe `request_stop`/`estop`/`pause`/
`resume`. Errors (a bad recipe, a device fault, an illegal state change) become notifications.

The run log is opened twice: the runner writes through its own `Store`; the screens read (and write operator
labels) through a second connection, so a UI query never waits inside the runner's write lock.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from textual import work
from textual.app import App
from textual.binding import Binding

from cell.config import CELLS_DIR, CellConfig
from cell.devices.base import Cell
from cell.errors import CellError, LifecycleError, RecipeError
from cell.lifecycle import CellLifecycle
from cell.runner import (
    DEFAULT_MAX_DURATION_S,
    AttemptFinished,
    Runner,
    StateChanged,
    Tick,
    TrialEnded,
    TrialStarted,
)
from cell.store import Store
from cell.ui.messages import (
    AttemptMessage,
    BatchFinished,
    CellStateChanged,
    LabelSaved,
    RunnerMessage,
    StartRequested,
    TickMessage,
    TrialEndedMessage,
    TrialStartedMessage,
)
from cell.ui.widgets.title_bar import TitleBar

#: wall seconds between two tick messages to the UI (status changes in between are merged)
TICK_MESSAGE_S = 0.1
#: what a LiveRun keeps for redrawing the run screen (older entries scroll out, as in the widgets)
LOG_KEEP = 1000
ATTEMPTS_KEEP = 200
#: recipes shown when no --recipes folder is given and ./recipes does not exist
DEFAULT_RECIPES_DIR = CELLS_DIR.parent


def error_text(e: BaseException) -> str:
    """A CellError as notification text (every line of a RecipeError)."""
    if isinstance(e, RecipeError):
        return "\n".join(e.errors)
    return str(e)


@dataclass
class AttemptRow:
    """What the run screen shows of one finished attempt."""

    attempt_id: int
    run_id: int
    skill: str
    node_path: str
    outcome: str
    cause: str | None
    message: str
    measurements: dict[str, Any]
    artifacts: list[tuple[str, str]]


@dataclass
class LiveRun:
    """The state of the batch the run screen shows (kept by the app, so the screen can be rebuilt any time)."""

    token: int
    recipe: Any
    path: Path
    rows: list  # cell.ui.widgets.TreeRow of the recipe's tree
    cameras: list[str]
    trials: int
    seed: int
    trial: int = 0  # 0-based index of the trial in progress
    run_id: int | None = None
    t: float = 0.0  # cell-clock seconds of the trial in progress
    statuses: dict[str, str] = field(default_factory=dict)
    feedback: dict[str, str] = field(default_factory=dict)
    attempts: list[AttemptRow] = field(default_factory=list)
    log: list[tuple[float | None, str, str | None, str | None]] = field(default_factory=list)
    ended: list[dict[str, Any]] = field(default_factory=list)  # one per finished trial
    wall_started: float = field(default_factory=time.monotonic)
    wall_ended: float | None = None
    finished: bool = False
    error: str | None = None
    frames: dict[str, str] = field(default_factory=dict)  # camera (or view) → newest image artifact path

    @property
    def elapsed_s(self) -> float:
        return (self.wall_ended or time.monotonic()) - self.wall_started

    @property
    def running_skill(self) -> tuple[str, str] | None:
        """(path, feedback) of the deepest running skill node, if any."""
        found = None
        for row in self.rows:
            if row.is_skill and self.statuses.get(row.path) == "RUNNING":
                found = (row.path, self.feedback.get(row.path, ""))
        return found


#: artifact kinds that skills draw for people (scan_cable's and correct_tip's overlays, pull_test's force plot);
#: the preview shows each skill's newest one as a view beside the cameras
VIEW_ARTIFACTS = ("overlay", "force_plot")


def camera_of(measurements: dict[str, Any], path: str, cameras: list[str]) -> str | None:
    """Which camera an RGB artifact came from: the attempt's ``camera`` measurement, else a camera name at the
    end of the file name (``001-capture-side.png``)."""
    cam = measurements.get("camera")
    if isinstance(cam, str):
        return cam
    stem = Path(path).stem
    for name in sorted(cameras, key=len, reverse=True):
        if stem.endswith(name) or stem.endswith(f"{name}-rgb"):
            return name
    return None


class CellApp(App):
    """The operator UI. Build it with `create_app`."""

    CSS_PATH = "app.tcss"
    TITLE = "harnesscell"
    ENABLE_COMMAND_PALETTE = False  # every action has a key in the footer; ctrl+p would only take its space
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (120, "-wide")]
    BINDINGS = [
        Binding("1", "show('recipes')", "Recipes"),
        Binding("2", "show('run')", "Run"),
        Binding("3", "show('history')", "History"),
        Binding("4", "show('stats')", "Stats"),
        Binding("f9", "estop", "E-STOP", priority=True),
        Binding("q", "quit", "Quit"),
    ]

    def __init__(self, *, store: Store, reader: Store, recipes_dir: Path,
                 cell_factory: Callable[[CellConfig, int], Cell] | None = None, realtime: bool = True,
                 max_duration_s: float = DEFAULT_MAX_DURATION_S):
        super().__init__()
        self.store = store  # the runner writes through this one
        self.reader = reader  # the screens read through this one
        self.recipes_dir = Path(recipes_dir)
        self.cell_factory = cell_factory
        self.realtime_default = realtime
        self.max_duration_s = max_duration_s
        self.lifecycle = CellLifecycle()
        self.lifecycle.on_change(self._lifecycle_changed)
        self.runner: Runner | None = None
        self.worker = None
        self.live: LiveRun | None = None
        self._token = 0

    # --- screens -------------------------------------------------------------------------------
    def on_mount(self) -> None:
        from cell.ui.screens import HistoryScreen, RecipesScreen, RunScreen, StatsScreen

        self.install_screen(RecipesScreen(), "recipes")
        self.install_screen(RunScreen(), "run")
        self.install_screen(HistoryScreen(), "history")
        self.install_screen(StatsScreen(), "stats")
        self.push_screen("recipes")

    def action_show(self, name: str) -> None:
        if self.screen is not self.get_screen(name):
            self.switch_screen(name)

    @property
    def busy(self) -> bool:
        """A batch is running (its worker has not finished)."""
        return self.live is not None and not self.live.finished

    # --- starting a batch ----------------------------------------------------------------------
    def on_start_requested(self, message: StartRequested) -> None:
        self.start(message.path, trials=message.trials, seed=message.seed, realtime=message.realtime,
                   overrides=message.overrides)

    def start(self, path: Path, *, trials: int | None = None, seed: int = 0, realtime: bool | None = None,
              overrides: dict[str, Any] | None = None) -> bool:
        """Load ``path`` (``overrides`` replace recipe parameters, as ``cell run -p``) and run it in the worker;
        False (with a notification) when it cannot start."""
        from cell.config import load_cell_config
        from cell.recipes import load_recipe
        from cell.runner import build_recipe_tree
        from cell.ui.widgets import tree_rows

        if self.busy:
            self.notify("a run is in progress: stop it first (s on the Run screen)", severity="warning")
            return False
        if self.lifecycle.state in ("estopped", "faulted"):
            self.notify(f"the cell is {self.lifecycle.state}: make it safe, then reset it (r on the Run screen)",
                        severity="error")
            return False
        try:
            recipe = load_recipe(path, overrides=overrides)
            config = load_cell_config(recipe.cell_path)
            rows = tree_rows(build_recipe_tree(recipe))
            runner = Runner(recipe, store=self.store, seed=seed, trials=trials,
                            realtime=self.realtime_default if realtime is None else realtime,
                            on_event=None, max_duration_s=self.max_duration_s, lifecycle=self.lifecycle,
                            cell_factory=self.cell_factory)
        except CellError as e:
            self.notify(error_text(e), title=f"cannot start {Path(path).name}", severity="error", timeout=10,
                        markup=False)
            return False
        self._token += 1
        token = self._token
        runner.on_event = self._event_poster(token)
        self.runner = runner
        self.live = LiveRun(token=token, recipe=recipe, path=Path(path), rows=rows, cameras=list(config.cameras),
                            trials=runner.trials, seed=seed)
        self.action_show("run")
        self.get_screen("run").show_live(self.live)
        self.worker = self._run_batch(runner, token)
        return True

    @work(thread=True, exclusive=True, group="runner", exit_on_error=False)
    def _run_batch(self, runner: Runner, token: int) -> None:
        try:
            summary = runner.run()
        except CellError as e:
            self.post_message(BatchFinished(token, error=error_text(e)))
        except Exception as e:  # a bug: say it in one line; the batch is over either way
            self.post_message(BatchFinished(token, error=f"internal error: {type(e).__name__}: {e}"))
        else:
            self.post_message(BatchFinished(token, summary=summary))

    def _event_poster(self, token: int) -> Callable[[Any], None]:
        """The runner's on_event (runner thread): wrap, thin ticks, post."""
        pending: list[tuple[str, str, str | None]] = []
        held: list[Tick] = []  # the newest tick not posted yet
        last_post = [0.0]

        def flush() -> None:
            if held:
                self.post_message(TickMessage(token, held[0], tuple(pending)))
                held.clear()
                pending.clear()
                last_post[0] = time.monotonic()

        def on_event(event: Any) -> None:
            if isinstance(event, Tick):
                pending.extend(event.changed)
                held[:] = [event]
                if time.monotonic() - last_post[0] >= TICK_MESSAGE_S:
                    flush()
                return
            flush()
            if isinstance(event, TrialStarted):
                self.post_message(TrialStartedMessage(token, event))
            elif isinstance(event, AttemptFinished):
                self.post_message(AttemptMessage(token, event))
            elif isinstance(event, TrialEnded):
                self.post_message(TrialEndedMessage(token, event))
            # StateChanged: the app listens to the lifecycle itself (_lifecycle_changed)

        return on_event

    def _lifecycle_changed(self, old: str, new: str, trigger: str) -> None:
        self.post_message(CellStateChanged(StateChanged(old, new, trigger)))

    # --- runner messages -------------------------------------------------------------------------
    def _current(self, message: RunnerMessage) -> LiveRun | None:
        live = self.live
        return live if live is not None and live.token == message.token else None

    def _run_screen(self):
        """The run screen when it can be drawn on (`RunScreen.drawable`), else None."""
        screen = self.get_screen("run")
        return screen if screen.drawable else None

    def on_trial_started_message(self, message: TrialStartedMessage) -> None:
        live = self._current(message)
        if live is None:
            return
        e = message.event
        live.trial, live.run_id, live.t = e.trial, e.run_id, 0.0
        live.statuses, live.feedback = {}, {}
        entry = (None, f"trial {e.trial + 1}/{e.trials} started: run {e.run_id}, world seed {e.trial_seed}", None, None)
        live.log.append(entry)
        if (screen := self._run_screen()) is not None:
            screen.trial_started(live, entry)

    def on_tick_message(self, message: TickMessage) -> None:
        live = self._current(message)
        if live is None:
            return
        e = message.event
        live.t = e.t
        live.statuses = dict(e.statuses)
        entries = []
        for path, status, msg in message.changed:
            if msg:
                live.feedback[path] = msg
            entries.append((e.t, path, status, msg))
        live.log.extend(entries)
        del live.log[:-LOG_KEEP]
        if (screen := self._run_screen()) is not None:
            screen.ticked(live, entries)

    def on_attempt_message(self, message: AttemptMessage) -> None:
        live = self._current(message)
        if live is None:
            return
        e = message.event
        rec = e.record
        row = AttemptRow(e.attempt_id, e.run_id, rec.skill, rec.node_path, rec.outcome or "failure", rec.cause,
                         rec.message or "", dict(rec.measurements), [(k, str(p)) for k, p in rec.artifacts])
        live.attempts.append(row)
        del live.attempts[:-ATTEMPTS_KEEP]
        new_frames = {}
        for kind, path in row.artifacts:
            if kind == "rgb":
                cam = camera_of(row.measurements, path, live.cameras)
                if cam is not None:
                    new_frames[cam] = path
            elif kind in VIEW_ARTIFACTS:
                new_frames[row.skill] = path  # a view after the cameras: what the skill saw or measured
        live.frames.update(new_frames)
        if (screen := self._run_screen()) is not None:
            screen.attempt_finished(live, row, new_frames)

    def on_trial_ended_message(self, message: TrialEndedMessage) -> None:
        live = self._current(message)
        if live is None:
            return
        e = message.event
        live.ended.append({"run_id": e.run_id, "trial": e.trial, "outcome": e.outcome, "cause": e.failure_cause,
                           "duration_s": e.duration_s})
        if e.outcome != "success":  # the halt interrupted whatever was running (the log has them INVALID)
            live.statuses = {k: ("INTERRUPTED" if v == "RUNNING" else v) for k, v in live.statuses.items()}
        cause = f" ({e.failure_cause})" if e.failure_cause else ""
        stopped = ": robot stopped" if e.outcome in ("stopped", "estopped") else ""
        entry = (None, f"trial {e.trial + 1}/{live.trials} ended: {e.outcome}{cause}{stopped}", None, None)
        live.log.append(entry)
        if e.outcome == "failure" and e.failure_cause == "device_fault":
            self.notify(f"device fault in run {e.run_id}: the cell is faulted; reset it (r) when it is safe",
                        severity="error", timeout=10)
        if (screen := self._run_screen()) is not None:
            screen.trial_ended(live, entry)

    def on_batch_finished(self, message: BatchFinished) -> None:
        live = self._current(message)
        if live is None:
            return
        live.finished = True
        live.wall_ended = time.monotonic()
        if message.error:
            live.error = message.error
            self.notify(message.error, title="the run could not go on", severity="error", timeout=10, markup=False)
        elif message.summary is not None:
            s = message.summary
            self.notify(f"{s['recipe']}: {s['successes']}/{len(s['runs'])} trials succeeded", timeout=5, markup=False)
        self.runner = None
        if (screen := self._run_screen()) is not None:
            screen.batch_finished(live)
        self._refresh_data_screens()

    def on_cell_state_changed(self, message: CellStateChanged) -> None:
        e = message.event
        entry = (None, f"cell {e.old} → {e.new} ({e.trigger})", None, None)
        if self.live is not None:
            self.live.log.append(entry)
        if (screen := self._run_screen()) is not None:
            screen.cell_state(entry)
        for bar in self.screen.query(TitleBar):
            bar.redraw()

    def on_label_saved(self, message: LabelSaved) -> None:
        self._refresh_data_screens()

    def _refresh_data_screens(self) -> None:
        for name in ("recipes", "history", "stats"):
            screen = self.get_screen(name)
            if screen.is_mounted:
                screen.reload()

    # --- controls --------------------------------------------------------------------------------
    def _control(self, what: str, fn: Callable[[], Any]) -> bool:
        try:
            fn()
        except LifecycleError as e:
            self.notify(str(e), title=f"cannot {what}", severity="warning", markup=False)
            return False
        return True

    def action_pause(self) -> None:
        """Pause a running trial, or resume a paused one."""
        runner = self.runner
        if runner is None:
            self.notify("nothing is running", severity="warning")
            return
        if self.lifecycle.state == "paused":
            if self._control("resume", runner.resume):
                self.notify("resumed")
        elif self._control("pause", runner.pause):
            self.notify("paused: no ticks, the cell clock stands still (p resumes)")

    def action_stop(self) -> None:
        """A clean stop: the tree is interrupted, the robot stopped, the run ends 'stopped'."""
        if self.runner is None:
            self.notify("nothing is running", severity="warning")
            return
        self.runner.request_stop()
        self.notify("stopping: interrupting the tree and stopping the robot")

    def action_estop(self) -> None:
        """E-stop: immediate; the cell goes to 'estopped' and stays there until reset."""
        if self.runner is not None:
            self.runner.estop()
        elif self.lifecycle.state != "estopped":
            self.lifecycle.estop()
        self.notify("E-STOP: the robot is stopped; the cell stays estopped until reset (r)", severity="error",
                    timeout=10)

    def action_reset(self) -> None:
        """faulted/estopped → idle, after the operator made the cell safe."""
        if self.busy:
            self.notify("wait until the run has ended before resetting", severity="warning")
            return
        if self._control("reset", self.lifecycle.reset):
            self.notify("cell reset: idle")

    async def action_quit(self) -> None:
        """Quit; a running batch is stopped cleanly first (the robot stopped, the run closed in the log)."""
        if self.runner is not None and self.worker is not None and self.worker.is_running:
            self.notify("stopping the run before quitting")
            self.runner.request_stop()
            try:
                await self.worker.wait()
            except Exception:  # the worker reports its own errors; quitting goes on
                pass
        self.exit()

    def on_unmount(self) -> None:
        if self.runner is not None:
            self.runner.request_stop()  # the worker thread ends soon; the log is closed consistently


def create_app(db: str | Path | None = None, recipes_dir: str | Path | None = None, *,
               cell_factory: Callable[[CellConfig, int], Cell] | None = None, realtime: bool = True,
               max_duration_s: float = DEFAULT_MAX_DURATION_S) -> CellApp:
    """The app over the run log ``db`` (default ``$CELL_HOME/cell.db``) and the recipes in ``recipes_dir``
    (default ``./recipes`` when it exists, else the recipes shipped with the source tree).

    ``realtime`` is the default of the recipes screen's "real time" switch (a simulated cell paced to wall
    time, for watching). ``cell_factory`` replaces `cell.devices.open_cell` (tests). Raises StoreError when
    the log cannot be opened.
    """
    if recipes_dir is None:
        here = Path.cwd() / "recipes"
        recipes_dir = here if here.is_dir() else DEFAULT_RECIPES_DIR
    recipes_dir = Path(recipes_dir)
    if not recipes_dir.is_dir():
        raise CellError(f"{recipes_dir}: no such recipes folder; use --recipes DIR")
    store = Store(db)
    reader = Store(store.path)
    return CellApp(store=store, reader=reader, recipes_dir=recipes_dir, cell_factory=cell_factory,
                   realtime=realtime, max_duration_s=max_duration_s)
