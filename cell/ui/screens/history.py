"""History: the runs table filtered by recipe, outcome and date; the highlighted run's attempts (causes,
measurements) and artifacts; operator labels — w marks the outcome wrong (success ⇄ failure), a annotates
the cause, of the run or, when the attempts table has focus, of the highlighted attempt. A label is a separate row in the log's ``labels`` table beside the original outcome
(`Store.add_label`); the table shows the outcome after labels with ✎ and what was recorded."""

from __future__ import annotations

import datetime as dt

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen, Screen
from textual.widgets import Button, DataTable, Footer, Input, Label, Select, Static

from cell.errors import CellError
from cell.store.migrations import RUN_OUTCOMES
from cell.ui.widgets import TitleBar
from cell.ui.messages import LabelSaved
from cell.ui.screens.common import (measurements_text, outcome_text, refresh_recipe_options, short_value,
                                    started_text)


def _target_name(kind: str, target: dict) -> str:
    """How a notification names what a label is for: 'run 12' or 'attempt 3 (grasp)'."""
    return f"run {target['id']}" if kind == "run" else f"attempt {target['seq']} ({target['skill']})"


class AnnotateScreen(ModalScreen[tuple[str, str] | None]):
    """Ask for a failure cause and a note; dismisses with (cause, note) or None (cancel / escape)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, what: str, cause: str | None) -> None:
        super().__init__()
        self.what = what  # "run 12" or "attempt 3 (grasp)"
        self.cause = cause

    def compose(self) -> ComposeResult:
        with Vertical(id="annotate-box"):
            yield Label(f"Annotate the cause of {self.what}", classes="pane-title")
            yield Input(value=self.cause or "", placeholder="cause, e.g. grasp_missed", id="annotate-cause")
            yield Input(placeholder="note (optional)", id="annotate-note")
            with Horizontal(id="annotate-buttons"):
                yield Button("Save", id="annotate-save", variant="primary")
                yield Button("Cancel", id="annotate-cancel")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "annotate-save":
            self._save()
        else:
            self.dismiss(None)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self._save()

    def _save(self) -> None:
        cause = self.query_one("#annotate-cause", Input).value.strip()
        if not cause:
            self.notify("a cause is a short name, e.g. grasp_missed", severity="warning")
            return
        self.dismiss((cause, self.query_one("#annotate-note", Input).value.strip()))

    def action_cancel(self) -> None:
        self.dismiss(None)


def _parse_day(text: str, what: str) -> str | None:
    """'' → None; 'YYYY-MM-DD' → itself; anything else → ValueError naming the field."""
    text = text.strip()
    if not text:
        return None
    try:
        return dt.date.fromisoformat(text).isoformat()
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a date; write YYYY-MM-DD") from None


def _after_labels(attempt: dict, labels: list[dict]) -> dict:
    """An attempt's outcome and cause after its newest labels (as the ``attempt_outcomes`` view counts them)."""
    outcome, cause = attempt["outcome"], attempt["cause"]
    for label in labels:  # oldest first: the newest wins
        outcome = label["outcome"] or outcome
        cause = label["cause"] or cause
    return {"id": attempt["id"], "seq": attempt["seq"], "skill": attempt["skill"], "outcome": outcome,
            "cause": cause, "recorded_outcome": attempt["outcome"], "labelled": bool(labels)}


class HistoryScreen(Screen):
    """Browse finished runs and correct their outcomes."""

    BINDINGS = [
        Binding("w", "mark_wrong", "Outcome wrong"),
        Binding("a", "annotate", "Annotate cause"),
        Binding("f5", "reload", "Refresh"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict] = []
        self.run_id: int | None = None
        self.attempts: list[dict] = []  # the shown run's attempts, after labels

    def compose(self) -> ComposeResult:
        yield TitleBar("History")
        with Horizontal(id="history-filters"):
            yield Select([], prompt="any recipe", id="f-recipe")
            yield Select([(o, o) for o in RUN_OUTCOMES], prompt="any outcome", id="f-outcome")
            yield Input(placeholder="since YYYY-MM-DD", id="f-since")
            yield Input(placeholder="until YYYY-MM-DD", id="f-until")
        with Horizontal(id="history-main"):
            yield DataTable(id="runs-table", cursor_type="row", zebra_stripes=True)
            with VerticalScroll(id="run-detail"):
                yield Static(id="run-summary")
                yield DataTable(id="detail-attempts", cursor_type="row", zebra_stripes=True)
                yield Static(id="detail-artifacts")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        self.query_one("#runs-table", DataTable).add_columns("run", "recipe", "trial", "outcome", "cause",
                                                             "cell s", "started (UTC)")
        self.query_one("#detail-attempts", DataTable).add_columns("#", "skill", "outcome", "cause", "s",
                                                                  "measurements")
        self.reload()
        self.query_one("#runs-table", DataTable).focus()

    # --- filters and the table ---------------------------------------------------------------------
    def filters(self) -> dict:
        """The filter values as `cell.store.queries.find_runs` keywords (ValueError for a bad date)."""
        recipe = self.query_one("#f-recipe", Select).value
        outcome = self.query_one("#f-outcome", Select).value
        return {"recipe": None if recipe is Select.NULL else recipe,
                "outcome": None if outcome is Select.NULL else outcome,
                "since": _parse_day(self.query_one("#f-since", Input).value, "since"),
                "until": _parse_day(self.query_one("#f-until", Input).value, "until")}

    def reload(self) -> None:
        from cell.store.queries import find_runs

        reader = self.app.reader
        refresh_recipe_options(self, self.query_one("#f-recipe", Select), reader)
        try:
            filters = self.filters()
        except ValueError as e:
            self.notify(str(e), severity="error")
            return
        self.rows = find_runs(reader, **filters)
        table = self.query_one("#runs-table", DataTable)
        table.clear()
        for r in self.rows:
            table.add_row(str(r["id"]), Text(r["recipe"]), str(r["trial"] + 1),
                          outcome_text(r["outcome"], labelled=bool(r["labelled"]), recorded=r["recorded_outcome"]),
                          Text(r["failure_cause"] or ""), "-" if r["duration_s"] is None else f"{r['duration_s']:.2f}",
                          started_text(r["started"]), key=str(r["id"]))
        if not self.rows:
            self.run_id = None
            self.query_one("#run-summary", Static).update(Text("no runs match the filters", style="italic"))
            self.query_one("#detail-attempts", DataTable).clear()
            self.query_one("#detail-artifacts", Static).update("")
            return
        ids = [r["id"] for r in self.rows]
        row = ids.index(self.run_id) if self.run_id in ids else 0
        table.move_cursor(row=row)
        self.show_run(ids[row])

    def on_select_changed(self, event: Select.Changed) -> None:
        self.reload()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id in ("f-since", "f-until"):
            self.reload()

    def on_input_changed(self, event: Input.Changed) -> None:
        # an empty or complete date filters at once (a bad one is a notification); a partial one waits for Enter
        if event.input.id in ("f-since", "f-until") and len(event.value.strip()) in (0, 10):
            self.reload()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        if event.data_table.id == "runs-table" and event.row_key is not None and event.row_key.value:
            run_id = int(event.row_key.value)
            if run_id != self.run_id:
                self.show_run(run_id)

    # --- one run -------------------------------------------------------------------------------
    def show_run(self, run_id: int) -> None:
        from cell.store.queries import run_detail

        self.run_id = run_id
        try:
            d = run_detail(self.app.reader, run_id)
        except CellError as e:
            self.notify(str(e), severity="error")
            return
        run = d["run"]
        text = Text(no_wrap=False)
        text.append(f"run {run['id']}", style="bold")
        text.append(f"  {run['recipe']}  trial {run['trial'] + 1}  seed {run['seed']} (world {run['trial_seed']})\n")
        text.append("recorded: ")
        text.append_text(outcome_text(run["outcome"]))
        if run["failure_cause"]:
            text.append(f" ({run['failure_cause']})")
        if run["message"]:
            text.append(f"\n  {run['message'].splitlines()[0]}", style="italic")
        for label in d["labels"]:
            if label["attempt"] is not None:
                continue
            text.append("\nlabel ✎ ", style="bold cyan")
            if label["outcome"]:
                text.append_text(outcome_text(label["outcome"]))
            if label["cause"]:
                text.append(f" cause {label['cause']}")
            if label["note"]:
                text.append(f" — {label['note']}", style="italic")
            text.append(f"  ({label['author'] or '?'}, {started_text(label['created'])})", style="grey50")
        text.append(f"\n{started_text(run['started'])} · {run['duration_s'] or 0:.2f} s cell time · "
                    f"{run['ticks'] or 0} ticks · {d['events']} events · {run['code_version'] or ''}", style="grey50")
        self.query_one("#run-summary", Static).update(text)
        table = self.query_one("#detail-attempts", DataTable)
        table.clear()
        self.attempts = []
        for a in d["attempts"]:
            final = _after_labels(a, [lb for lb in d["labels"] if lb["attempt"] == a["id"]])
            self.attempts.append(final)
            label = a["node_path"].split("/")[-1]
            skill = label if label == a["skill"] else f"{label} ({a['skill']})"
            table.add_row(str(a["seq"]), Text(skill),
                          outcome_text(final["outcome"], labelled=final["labelled"], recorded=a["outcome"]),
                          Text(final["cause"] or ""),
                          "-" if a["duration_s"] is None else f"{a['duration_s']:.2f}",
                          measurements_text(a["measurements"], limit=6), key=str(a["id"]))
        arts = Text("artifacts\n", style="bold")
        if not d["artifacts"]:
            arts.append("  (none)", style="grey50")
        for art in d["artifacts"]:
            arts.append(f"  {art['kind']:<6} ", style="cyan")
            arts.append(f"{art['path']}\n")
        world = run.get("world") or {}
        if world:
            arts.append("world (sampled)\n", style="bold")
            for k, v in list(world.items())[:12]:
                arts.append(f"  {k} = {short_value(v)}\n", style="grey50")
        self.query_one("#detail-artifacts", Static).update(arts)

    def _row(self) -> dict | None:
        return next((r for r in self.rows if r["id"] == self.run_id), None)

    # --- labels ------------------------------------------------------------------------------------
    def _target(self) -> tuple[str, dict] | None:
        """What a label applies to: the highlighted attempt when the attempts table has focus, else the run."""
        attempts = self.query_one("#detail-attempts", DataTable)
        if self.focused is attempts and self.attempts and 0 <= attempts.cursor_row < len(self.attempts):
            return "attempt", self.attempts[attempts.cursor_row]
        row = self._row()
        if row is None:
            self.notify("no run selected", severity="warning")
            return None
        return "run", row

    def _label(self, kind: str, target: dict, **label) -> int:
        if kind == "attempt":
            return self.app.reader.add_label(attempt=target["id"], **label)
        return self.app.reader.add_label(run=target["id"], **label)

    def action_mark_wrong(self) -> None:
        """The outcome is wrong: label the run (or the focused attempt) with the opposite outcome."""
        found = self._target()
        if found is None:
            return
        kind, target = found
        what = _target_name(kind, target)
        if target["outcome"] not in ("success", "failure"):
            self.notify(f"{what} ended {target['outcome']}: only a success or a failure can be relabelled",
                        severity="warning")
            return
        new = "failure" if target["outcome"] == "success" else "success"
        label_id = self._label(kind, target, outcome=new,
                               note=f"operator: the recorded {target['outcome']} was wrong")
        self.notify(f"{what}: labelled {new} (the recorded {target['recorded_outcome']} is kept)")
        self._labelled(label_id)

    def action_annotate(self) -> None:
        """Annotate the cause of the run (or of the focused attempt)."""
        found = self._target()
        if found is None:
            return
        kind, target = found
        what = _target_name(kind, target)
        cause = target["failure_cause"] if kind == "run" else target["cause"]

        def done(result: tuple[str, str] | None) -> None:
            if result is None:
                return
            label_id = self._label(kind, target, cause=result[0], note=result[1])
            self.notify(f"{what}: cause labelled {result[0]}")
            self._labelled(label_id)

        self.app.push_screen(AnnotateScreen(what, cause), done)

    def _labelled(self, label_id: int) -> None:
        run_id = self.run_id
        focused = self.focused
        self.reload()
        if run_id is not None:
            self.show_run(run_id)
            if focused is not None:
                focused.focus()
        self.post_message(LabelSaved(run_id, label_id))

    def action_reload(self) -> None:
        self.reload()
