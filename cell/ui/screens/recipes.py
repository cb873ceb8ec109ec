"""Recipes: every recipe of the recipes folder with its last run and success n/N; the highlighted one's tree,
parameters and cell; trials, seed and real-time inputs; start (g, or the Start button)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import Screen
from textual.widgets import Button, Checkbox, DataTable, Footer, Input, Label, Static

from cell.errors import CellError
from cell.ui.widgets import TitleBar
from cell.ui.messages import StartRequested
from cell.ui.screens.common import outcome_text, started_text

#: description characters shown in the list (the detail pane has all of it)
DESCRIPTION_CHARS = 34


@dataclass
class RecipeEntry:
    """One recipe file: the loaded recipe, or the reason it does not load."""

    path: Path
    recipe: Any = None
    error: str | None = None

    @property
    def name(self) -> str:
        return self.recipe.name if self.recipe is not None else self.path.stem


def scan_recipes(folder: Path) -> list[RecipeEntry]:
    """Every ``*.yaml`` directly in ``folder`` (sub-folders hold cells and sub-trees), loaded and validated."""
    from cell.recipes import load_recipe
    from cell.ui.app import error_text

    entries = []
    for path in sorted(folder.glob("*.yaml")) + sorted(folder.glob("*.yml")):
        try:
            entries.append(RecipeEntry(path, recipe=load_recipe(path)))
        except CellError as e:
            entries.append(RecipeEntry(path, error=error_text(e)))
    return entries


def parse_param_text(text: str) -> dict[str, Any]:
    """The params box: ``grasp_distance=0.04 mode="two words"`` → overrides, as ``cell run -p`` takes them one by
    one (shell-like quoting; raises RecipeError naming the bad item)."""
    import shlex

    from cell.errors import RecipeError
    from cell.recipes import parse_param_overrides

    try:
        items = shlex.split(text)
    except ValueError as e:
        raise RecipeError([f"params {text!r}: {e} (close the quote)"]) from None
    return parse_param_overrides(items, source="params")


class RecipesScreen(Screen):
    """Pick a recipe, set trials and seed, start it."""

    BINDINGS = [
        Binding("g", "start", "Start"),
        Binding("f5", "reload", "Reload"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.entries: list[RecipeEntry] = []
        self.selected: RecipeEntry | None = None
        self.param_texts: dict[Path, str] = {}  # the params box's text per recipe file

    def compose(self) -> ComposeResult:
        yield TitleBar("Recipes")
        with Horizontal(id="recipes-main"):
            with Vertical(id="recipe-list-pane"):
                yield Label("Recipes", classes="pane-title")
                yield DataTable(id="recipe-table", cursor_type="row", zebra_stripes=True)
            with Vertical(id="recipe-detail-pane"):
                with VerticalScroll(id="recipe-detail"):
                    yield Static(id="recipe-title")
                    yield Static(id="recipe-tree")
                    yield Static(id="recipe-params")
                with Horizontal(id="params-row"):
                    yield Label("params")
                    yield Input(id="params", placeholder="name=value …")
                with Horizontal(id="start-row"):
                    yield Label("trials")
                    yield Input(id="trials", type="integer", placeholder="n", restrict=r"[0-9]*")
                    yield Label("seed")
                    yield Input(id="seed", type="integer", value="0", restrict=r"-?[0-9]*")
                    yield Checkbox("real time", value=self.app.realtime_default, id="realtime")
                    yield Button("Start ▶", id="start", variant="success")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        table = self.query_one("#recipe-table", DataTable)
        table.add_columns("recipe", "description", "last run", "success")
        self.reload()
        table.focus()

    # --- data ------------------------------------------------------------------------------------
    def reload(self) -> None:
        """Rescan the folder and refresh last runs and success rates (after a run or a label)."""
        from cell.store.queries import find_runs, stats

        self.entries = scan_recipes(self.app.recipes_dir)
        rates = {r["recipe"]: r for r in stats(self.app.reader, by="recipe")}
        table = self.query_one("#recipe-table", DataTable)
        keep = self.selected.path if self.selected is not None else None
        table.clear()
        for entry in self.entries:
            if entry.recipe is None:
                table.add_row(Text(entry.name, style="red"), Text("✘ does not load (see the detail)", style="red"),
                              "-", "-", key=str(entry.path))
                continue
            last = find_runs(self.app.reader, recipe=entry.name, limit=1)
            last_text = Text("never", style="grey50")
            if last:
                last_text = Text(started_text(last[0]["started"])[5:16] + " ")
                last_text.append_text(outcome_text(last[0]["outcome"]))
            rate = rates.get(entry.name)
            success = f"{rate['successes']}/{rate['runs']}" if rate else "0/0"
            description = entry.recipe.description or ""
            if len(description) > DESCRIPTION_CHARS:  # the whole text is in the detail pane
                description = description[:DESCRIPTION_CHARS - 1] + "…"
            table.add_row(Text(entry.name), Text(description), last_text, success, key=str(entry.path))
        if not self.entries:
            self.query_one("#recipe-title", Static).update(
                Text(f"no recipes (*.yaml) in {self.app.recipes_dir}", style="italic"))
            return
        row = next((i for i, e in enumerate(self.entries) if e.path == keep), 0)
        table.move_cursor(row=row)
        self.show(self.entries[row])

    def show(self, entry: RecipeEntry) -> None:
        """Fill the detail pane with ``entry``'s tree, parameters and cell."""
        from cell.runner import build_recipe_tree
        from skills.builder import render_text

        previous, self.selected = self.selected, entry
        box = self.query_one("#params", Input)
        if previous is None or previous.path != entry.path:  # each recipe keeps what was typed for it
            if previous is not None:
                self.param_texts[previous.path] = box.value
            box.value = self.param_texts.get(entry.path, "")
        title = self.query_one("#recipe-title", Static)
        tree = self.query_one("#recipe-tree", Static)
        params = self.query_one("#recipe-params", Static)
        if entry.recipe is None:
            title.update(Text.assemble((entry.name, "bold red"), f"  {entry.path}"))
            tree.update(Text(entry.error or "", style="red"))
            params.update("")
            box.placeholder = ""
            return
        r = entry.recipe
        title.update(Text.assemble((r.name, "bold"), ("  " + r.description, "italic"), "\n",
                                   (f"{entry.path}  ·  cell {r.cell}  ·  {r.trials} trial(s) by default", "grey50")))
        try:
            tree.update(Text(render_text(build_recipe_tree(r)).rstrip(), no_wrap=True, overflow="ellipsis"))
        except CellError as e:
            tree.update(Text(str(e), style="red"))
        lines = Text("parameters\n", style="bold")
        if r.params:
            for k, v in r.params.items():
                lines.append(f"  {k} = ", style="")
                lines.append(f"{v!r}\n", style="cyan")
        else:
            lines.append("  (none)\n", style="grey50")
        params.update(lines)
        trials = self.query_one("#trials", Input)
        trials.placeholder = str(r.trials)
        box.placeholder = (" ".join(f"{k}={v!r}" for k, v in r.params.items()) + "  (empty: the recipe's own)"
                           if r.params else "this recipe has no parameters")

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        if event.data_table.id != "recipe-table" or event.row_key is None or event.row_key.value is None:
            return
        path = Path(event.row_key.value)
        entry = next((e for e in self.entries if e.path == path), None)
        if entry is not None and entry is not self.selected:
            self.show(entry)

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        if event.data_table.id == "recipe-table":
            self.query_one("#trials", Input).focus()

    # --- actions -----------------------------------------------------------------------------------
    def action_reload(self) -> None:
        self.reload()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "start":
            self.action_start()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.action_start()

    def action_start(self) -> None:
        entry = self.selected
        if entry is None:
            self.notify("no recipe selected", severity="warning")
            return
        if entry.recipe is None:
            self.notify(entry.error or "the recipe does not load", title=f"cannot start {entry.path.name}",
                        severity="error", timeout=10)
            return
        trials_text = self.query_one("#trials", Input).value.strip()
        seed_text = self.query_one("#seed", Input).value.strip() or "0"
        try:
            trials = int(trials_text) if trials_text else None
            seed = int(seed_text)
        except ValueError:
            self.notify("trials and seed are whole numbers", severity="error")
            return
        if trials is not None and trials < 1:
            self.notify("trials: at least 1", severity="error")
            return
        try:
            overrides = parse_param_text(self.query_one("#params", Input).value)
        except CellError as e:
            from cell.ui.app import error_text

            self.notify(error_text(e), title="params", severity="error", timeout=10)
            return
        realtime = self.query_one("#realtime", Checkbox).value
        self.post_message(StartRequested(entry.path, trials, seed, realtime, overrides))
