"""Stats: success by recipe and by skill with counts and 95 % Wilson intervals, failure causes ranked, and
success per day as bars. ``l`` switches between outcomes after operator labels (default) and the outcomes
as recorded. Only runs (attempts) that ended in success or failure count (`cell.store.queries.stats`)."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, VerticalScroll
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Label, Select, Static

from cell.ui.screens.common import pct, refresh_recipe_options
from cell.ui.widgets import DayBars, TitleBar, interval_bar


class StatsScreen(Screen):
    """Success rates of the run log."""

    BINDINGS = [
        Binding("l", "toggle_labels", "Labels on/off"),
        Binding("f5", "reload", "Refresh"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.labelled = True
        self.data: dict[str, list[dict]] = {}

    def compose(self) -> ComposeResult:
        yield TitleBar("Stats")
        with Horizontal(id="stats-controls"):
            yield Static(id="stats-mode")
            yield Select([], prompt="all recipes", id="s-recipe")
        with VerticalScroll(id="stats-body"):
            yield Label("Success by recipe", classes="pane-title")
            yield DataTable(id="by-recipe", zebra_stripes=True, show_cursor=False)
            yield Label("Success by skill", classes="pane-title")
            yield DataTable(id="by-skill", zebra_stripes=True, show_cursor=False)
            yield Label("Failure causes, most frequent first", classes="pane-title")
            yield DataTable(id="by-cause", zebra_stripes=True, show_cursor=False)
            yield Label("Success per day", classes="pane-title")
            yield DayBars(id="by-day")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        self.query_one("#by-recipe", DataTable).add_columns("recipe", "ok/n", "rate", "95% interval", "")
        self.query_one("#by-skill", DataTable).add_columns("recipe", "skill", "ok/n", "rate", "95% interval", "")
        self.query_one("#by-cause", DataTable).add_columns("#", "recipe", "cause", "runs", "of runs", "share")
        self.reload()

    def reload(self) -> None:
        from cell.store.queries import stats

        reader = self.app.reader
        select = self.query_one("#s-recipe", Select)
        refresh_recipe_options(self, select, reader)
        recipe = None if select.value is Select.NULL else select.value
        self.data = {by: stats(reader, by=by, recipe=recipe, labelled=self.labelled)
                     for by in ("recipe", "skill", "cause", "day")}
        mode = Text("counting ")
        mode.append("operator-labelled outcomes" if self.labelled else "outcomes as recorded", style="bold cyan")
        mode.append("  (l switches)", style="grey50")
        self.query_one("#stats-mode", Static).update(mode)

        t = self.query_one("#by-recipe", DataTable)
        t.clear()
        for r in self.data["recipe"]:
            t.add_row(Text(r["recipe"]), f"{r['successes']}/{r['runs']}", pct(r["rate"]),
                      f"{pct(r['lo'])}–{pct(r['hi'])}", interval_bar(r["rate"], r["lo"], r["hi"]))
        t = self.query_one("#by-skill", DataTable)
        t.clear()
        for r in self.data["skill"]:
            t.add_row(Text(r["recipe"]), Text(r["skill"]), f"{r['successes']}/{r['attempts']}", pct(r["rate"]),
                      f"{pct(r['lo'])}–{pct(r['hi'])}", interval_bar(r["rate"], r["lo"], r["hi"]))
        t = self.query_one("#by-cause", DataTable)
        t.clear()
        causes = sorted(self.data["cause"], key=lambda r: (-r["runs"], r["recipe"], r["cause"]))
        for i, r in enumerate(causes, 1):
            t.add_row(str(i), Text(r["recipe"]), Text(r["cause"]), str(r["runs"]), str(r["of_runs"]), pct(r["rate"]))
        self.query_one(DayBars).set_rows(self.data["day"])

    def on_select_changed(self, event: Select.Changed) -> None:
        self.reload()

    def action_toggle_labels(self) -> None:
        self.labelled = not self.labelled
        self.reload()

    def action_reload(self) -> None:
        self.reload()
