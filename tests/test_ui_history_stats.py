"""Pilot tests of history and stats: filters, a run's details, operator labels stored beside the original
outcome, and stats that count labelled or recorded outcomes."""

from __future__ import annotations

import datetime as dt

import pytest
from textual.widgets import DataTable, Input, Select, Static

from cell.store.queries import run_detail
from cell.ui.app import create_app
from cell.ui.screens import AnnotateScreen
from cell.ui.widgets import DayBars
from ui_support import RECIPES, SimFactory, select_recipe, wait_for, write_recipes


def cells(table: DataTable, col: int) -> list[str]:
    return [str(table.get_row_at(i)[col]) for i in range(table.row_count)]


@pytest.mark.asyncio
async def test_labels_are_stored_beside_the_outcome_and_stats_count_either(tmp_path):
    app = create_app(db=tmp_path / "cell.db", recipes_dir=write_recipes(tmp_path / "recipes"),
                     cell_factory=SimFactory(), realtime=False)
    async with app.run_test(size=(120, 40)) as pilot:
        assert app.start(tmp_path / "recipes" / "quick.yaml", trials=2, seed=3)
        await wait_for(pilot, lambda: app.live.finished, what="two quick trials")
        assert [e["outcome"] for e in app.live.ended] == ["success", "success"]
        first, second = (e["run_id"] for e in app.live.ended)
        status = app.get_screen("run").query_one("#run-status").render().plain
        assert f"trial 2/2  run {second}" in status and "done: 2/2 ok" in status

        # the recipes list shows the last run and n/N
        await pilot.press("1")
        row = app.screen.query_one("#recipe-table", DataTable).get_row_at(select_recipe(app, "quick"))
        assert row[3] == "2/2" and "success" in str(row[2])

        await pilot.press("3")
        history = app.screen
        runs = history.query_one("#runs-table", DataTable)
        assert cells(runs, 0) == [str(second), str(first)]
        runs.focus()
        runs.move_cursor(row=1)
        await pilot.pause()
        assert history.run_id == first
        await pilot.press("w")  # the recorded success was wrong
        await pilot.pause()
        labels = run_detail(app.reader, first)["labels"]
        assert [(l["outcome"], l["attempt"]) for l in labels] == [("failure", None)]
        assert app.reader.run(first)["outcome"] == "success"  # the original stays
        assert str(runs.get_row_at(1)[3]) == "failure ✎ (was success)"
        assert f"run {first}: labelled failure (the recorded success is kept)" in \
            [n.message for n in app._notifications]
        assert "label ✎ failure" in history.query_one("#run-summary", Static).render().plain

        await pilot.press("a")  # annotate the cause
        await wait_for(pilot, lambda: isinstance(app.screen, AnnotateScreen), what="the annotate dialog")
        cause = app.screen.query_one("#annotate-cause", Input)
        cause.value = ""
        cause.focus()
        await pilot.press(*"wire_not_secured", "enter")
        await wait_for(pilot, lambda: app.screen is history, what="the dialog to close")
        labels = run_detail(app.reader, first)["labels"]
        assert [(l["outcome"], l["cause"]) for l in labels] == [("failure", None), (None, "wire_not_secured")]
        assert str(runs.get_row_at(1)[4]) == "wire_not_secured"
        assert f"run {first}: cause labelled wire_not_secured" in [n.message for n in app._notifications]

        # an attempt's outcome: focus the attempts table, highlight the second (the wait), mark it wrong
        attempts = history.query_one("#detail-attempts", DataTable)
        attempts.focus()
        attempts.move_cursor(row=1)
        await pilot.pause()
        await pilot.press("w")
        await pilot.pause()
        wait_attempt = run_detail(app.reader, first)["attempts"][1]
        assert wait_attempt["skill"] == "wait"
        [attempt_label] = [l for l in run_detail(app.reader, first)["labels"] if l["attempt"] is not None]
        assert (attempt_label["attempt"], attempt_label["outcome"]) == (wait_attempt["id"], "failure")
        assert str(attempts.get_row_at(1)[2]) == "failure ✎ (was success)"
        assert "attempt 2 (wait): labelled failure (the recorded success is kept)" in \
            [n.message for n in app._notifications]
        assert str(attempts.get_row_at(0)[2]) == "success"  # the capture attempt is untouched
        assert len([l for l in run_detail(app.reader, first)["labels"] if l["attempt"] is None]) == 2

        # filters: outcome after labels, dates
        history.query_one("#f-outcome", Select).value = "failure"
        await pilot.pause()
        assert cells(runs, 0) == [str(first)]
        history.query_one("#f-outcome", Select).value = Select.NULL
        tomorrow = (dt.datetime.now(dt.timezone.utc).date() + dt.timedelta(days=1)).isoformat()
        history.query_one("#f-since", Input).value = tomorrow
        await pilot.pause()
        assert runs.row_count == 0
        history.query_one("#f-since", Input).value = "2026-13-99"
        await pilot.pause()
        assert any("not a date" in n.message for n in app._notifications)
        history.query_one("#f-since", Input).value = ""
        await pilot.pause()
        assert runs.row_count == 2
        # the recipe filter offers the recipes with runs, and a reload keeps the choice
        recipe_filter = history.query_one("#f-recipe", Select)
        recipe_filter.value = "quick"  # refused (InvalidSelectValueError) were it not offered
        await pilot.pause()
        history.reload()
        assert recipe_filter.value == "quick" and runs.row_count == 2
        recipe_filter.value = Select.NULL
        await pilot.pause()

        await pilot.press("4")
        stats = app.screen
        stats.query_one("#s-recipe", Select).value = "quick"  # offered: the recipe has runs
        await pilot.pause()
        by_recipe = stats.query_one("#by-recipe", DataTable)
        assert [str(c) for c in by_recipe.get_row_at(0)[:4]] == ["quick", "1/2", "50%", "9%–91%"]
        causes = stats.query_one("#by-cause", DataTable)
        assert cells(causes, 2) == ["wire_not_secured"]
        assert "operator-labelled" in stats.query_one("#stats-mode", Static).render().plain
        bars = stats.query_one(DayBars)
        assert [(k, n) for _, k, n in bars.days] == [(1, 2)]
        await pilot.press("l")  # count the outcomes as recorded
        assert [str(c) for c in by_recipe.get_row_at(0)[:3]] == ["quick", "2/2", "100%"]
        assert causes.row_count == 0 and [(k, n) for _, k, n in bars.days] == [(2, 2)]
        assert "as recorded" in stats.query_one("#stats-mode", Static).render().plain
        by_skill = stats.query_one("#by-skill", DataTable)
        assert {str(r[1]): r[2] for r in map(by_skill.get_row_at, range(by_skill.row_count))} == \
            {"capture": "2/2", "wait": "2/2"}  # recorded
        await pilot.press("l")
        assert {str(r[1]): r[2] for r in map(by_skill.get_row_at, range(by_skill.row_count))} == \
            {"capture": "2/2", "wait": "1/2"}  # the attempt label counts


@pytest.mark.asyncio
async def test_names_and_causes_show_as_written(tmp_path):
    """A recipe's name and a cause are the user's text, not markup: brackets show as typed in every table and
    filter ('[/x]' used to stop the app with a MarkupError when a table drew it)."""
    from cell.store import Store

    recipes = write_recipes(tmp_path / "recipes")
    name = "quick [/beta]"
    (recipes / "odd.yaml").write_text(RECIPES["quick.yaml"].replace("name: quick\n", f"name: {name}\n", 1))
    app = create_app(db=tmp_path / "cell.db", recipes_dir=recipes, cell_factory=SimFactory(), realtime=False)
    async with app.run_test(size=(120, 40)) as pilot:
        assert str(app.screen.query_one("#recipe-table", DataTable).get_row_at(select_recipe(app, name))[0]) == name
        assert app.start(recipes / "odd.yaml", trials=1, seed=3)
        await wait_for(pilot, lambda: app.live.finished, what="one trial")
        run_id = app.live.ended[0]["run_id"]
        await wait_for(pilot, lambda: f"{name}: 1/1 trials succeeded" in [n.message for n in app._notifications],
                       what="the batch's notification")
        Store(tmp_path / "cell.db").add_label(run=run_id, outcome="failure", cause="torque [limit] [/x]")

        await pilot.press("3")
        runs = app.screen.query_one("#runs-table", DataTable)
        await pilot.pause()
        assert cells(runs, 1) == [name] and cells(runs, 4) == ["torque [limit] [/x]"]
        app.screen.query_one("#f-recipe", Select).value = name  # offered as a choice
        await pilot.pause()
        assert runs.row_count == 1

        await pilot.press("4")
        await pilot.pause()
        assert cells(app.screen.query_one("#by-recipe", DataTable), 0) == [name]
        assert cells(app.screen.query_one("#by-cause", DataTable), 2) == ["torque [limit] [/x]"]
