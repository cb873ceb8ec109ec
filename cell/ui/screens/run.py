"""Run: the live tree, the running skill and its feedback, elapsed time and trial k of N, the latest attempts
with key measurements, a camera preview and the event log. Keys: p pause/resume, s stop, e e-stop, r reset,
c next camera.

The screen keeps no state of its own: the app's `LiveRun` is the model, and the app calls the methods below
as runner messages arrive (`show_live` redraws everything, e.g. when the screen is first shown).
"""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import Screen
from textual.widget import Widget
from textual.widgets import DataTable, Footer

from cell.ui.screens.common import measurements_text, outcome_text
from cell.ui.widgets import STATE_STYLE, CameraPreview, EventLog, LiveTree, TitleBar


#: attempts listed in the run screen's table (newest first)
ATTEMPT_ROWS = 50


class StatusLines(Widget):
    """The two status lines; `set` repaints them without a new layout (they have a fixed height)."""

    DEFAULT_CSS = "StatusLines { height: 2; text-wrap: nowrap; text-overflow: ellipsis; }"

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.text = Text()

    def set(self, text: Text) -> None:
        self.text = text
        self.refresh()

    def render(self) -> Text:
        return self.text


def _clock(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h:d}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class RunScreen(Screen):
    """Watch and control the batch in progress (or the last one)."""

    BINDINGS = [
        Binding("p", "app.pause", "Pause/resume"),
        Binding("s", "app.stop", "Stop"),
        Binding("e", "app.estop", "E-stop"),
        Binding("r", "app.reset", "Reset"),
        Binding("c", "camera", "Camera"),
    ]

    def compose(self) -> ComposeResult:
        yield TitleBar("Run")
        yield StatusLines(id="run-status")
        with Horizontal(id="run-main"):
            with VerticalScroll(id="tree-pane"):
                yield LiveTree(id="live-tree")
            with Vertical(id="side-pane"):
                yield DataTable(id="run-attempts", cursor_type="row", zebra_stripes=True)
                yield CameraPreview(id="preview")
        yield EventLog(id="event-log")
        yield Footer(compact=True)

    ready = False  # composed and mounted (``is_mounted`` only turns True after on_mount)
    #: the widgets the screen draws on
    PANES = ("#run-status", "#live-tree", "#run-attempts", "#preview", "#event-log")

    @property
    def drawable(self) -> bool:
        """Mounted and whole. At exit the app removes a screen's widgets before the screen itself; a tick of the
        status timer or a runner event that comes in between has nothing to draw on."""
        return self.ready and all(self.query(pane) for pane in self.PANES)

    def on_mount(self) -> None:
        self.ready = True
        table = self.query_one("#run-attempts", DataTable)
        table.add_columns("run", "skill", "outcome", "cause", "measurements")
        self.set_interval(0.5, self.refresh_status)
        if self.app.live is not None:
            self.show_live(self.app.live)
        else:
            self.refresh_status()

    # --- drawing from the model ------------------------------------------------------------------
    def show_live(self, live) -> None:
        """Redraw everything from ``live`` (a new batch, or the screen shown for the first time)."""
        if not self.drawable:
            return
        tree = self.query_one(LiveTree)
        tree.show(live.rows)
        tree.set_statuses(live.statuses, live.feedback)
        table = self.query_one("#run-attempts", DataTable)
        table.clear()
        for row in live.attempts[-ATTEMPT_ROWS:]:
            self._add_attempt(row)
        log = self.query_one(EventLog)
        log.clear()
        log.entries.clear()
        for entry in live.log:
            log.add(*entry)
        preview = self.query_one(CameraPreview)
        preview.latest = {}
        preview.set_cameras(live.cameras)
        for cam, path in live.frames.items():
            preview.set_frame(cam, path)
        self.refresh_status()

    def refresh_status(self) -> None:
        """The status lines: recipe, trial k/N, run, cell state, elapsed wall time, cell time, running skill."""
        if not self.drawable:
            return
        live = self.app.live
        state = self.app.lifecycle.state
        text = Text(no_wrap=True, overflow="ellipsis")
        if live is None:
            text.append("no run yet: pick a recipe (1) and start it (g)", style="italic")
            text.append("\ncell ")
            text.append(f" {state} ", style=STATE_STYLE.get(state, "bold"))
            self.query_one(StatusLines).set(text)
            return
        text.append(live.recipe.name, style="bold")
        text.append(f"  trial {min(live.trial + 1, live.trials)}/{live.trials}")
        if live.run_id is not None:
            text.append(f"  run {live.run_id}")
        text.append(f"  seed {live.seed}  ")
        text.append(f" {state} ", style=STATE_STYLE.get(state, "bold"))
        text.append(f"  elapsed {_clock(live.elapsed_s)}  cell t {live.t:.2f} s")
        text.append("\n")
        if live.finished:
            if state in ("estopped", "faulted"):
                text.append(f"{state.upper()}: press r to reset once the cell is safe", style="bold white on red")
                text.append("  ")
            ok = sum(1 for e in live.ended if e["outcome"] == "success")
            text.append(f"done: {ok}/{len(live.ended)} ok", style="bold")
            if live.ended:
                last = live.ended[-1]
                text.append(" · last ")
                text.append_text(outcome_text(last["outcome"]))
                if last["cause"]:
                    text.append(f" ({last['cause']})")
                if last["outcome"] in ("stopped", "estopped"):
                    text.append(" · robot stopped")
            if live.error:
                text.append(f"  {live.error.splitlines()[0]}", style="red")
        else:
            running = live.running_skill
            if running is None:
                text.append("running: -", style="grey50")
            else:
                path, feedback = running
                text.append("running: ")
                text.append(path.split("/")[-1], style="bold yellow")
                if feedback:
                    text.append(f" — {feedback}", style="italic cyan")
        self.query_one(StatusLines).set(text)

    def _add_attempt(self, row) -> None:
        table = self.query_one("#run-attempts", DataTable)
        label = row.node_path.split("/")[-1]
        skill = label if label == row.skill else f"{label} ({row.skill})"
        table.add_row(str(row.run_id), Text(skill), outcome_text(row.outcome), Text(row.cause or ""),
                      measurements_text(row.measurements), key=str(row.attempt_id))
        while table.row_count > ATTEMPT_ROWS:
            table.remove_row(next(iter(table.rows)))
        table.move_cursor(row=table.row_count - 1)

    # --- incremental updates (called by the app) --------------------------------------------------
    def trial_started(self, live, entry) -> None:
        self.query_one(LiveTree).set_statuses({}, {})
        self.query_one(EventLog).add(*entry)
        self.refresh_status()

    def ticked(self, live, entries) -> None:
        self.query_one(LiveTree).set_statuses(live.statuses, live.feedback)
        log = self.query_one(EventLog)
        for entry in entries:
            log.add(*entry)
        self.refresh_status()

    def attempt_finished(self, live, row, frames: dict[str, str]) -> None:
        self._add_attempt(row)
        preview = self.query_one(CameraPreview)
        for cam, path in frames.items():
            preview.set_frame(cam, path)

    def trial_ended(self, live, entry) -> None:
        self.query_one(LiveTree).set_statuses(live.statuses, live.feedback)
        self.query_one(EventLog).add(*entry)
        self.refresh_status()

    def batch_finished(self, live) -> None:
        self.query_one(LiveTree).set_statuses(live.statuses, live.feedback)
        self.refresh_status()

    def cell_state(self, entry) -> None:
        self.query_one(EventLog).add(*entry)
        self.refresh_status()

    def action_camera(self) -> None:
        cam = self.query_one(CameraPreview).cycle_camera()
        if cam is None:
            self.notify("this cell has no cameras", severity="warning")
