"""Pilot tests of the run path on the simulated cell: pick a recipe, start it, watch node statuses change,
pause/resume, stop it (robot stopped), e-stop it (cell estopped until reset), then find the runs in history
and stats. The recipes are tiny (tests/ui_support.py) and the cameras 64×48, so each test takes seconds."""

from __future__ import annotations

import numpy as np
import pytest
from textual.widgets import DataTable, Static

from cell.store.queries import run_detail
from cell.runner import TrialStarted
from cell.ui.app import create_app
from cell.ui.messages import TrialStartedMessage
from cell.ui.widgets import CameraPreview, EventLog, LiveTree
from ui_support import SimFactory, select_recipe, wait_for, write_recipes


@pytest.fixture(autouse=True)
def colour_terminal(monkeypatch):
    monkeypatch.setenv("COLORTERM", "truecolor")  # rich (and so the preview) sees a true-colour terminal


@pytest.fixture
def factory():
    return SimFactory()


@pytest.fixture
def app(tmp_path, factory):
    return create_app(db=tmp_path / "cell.db", recipes_dir=write_recipes(tmp_path / "recipes"),
                      cell_factory=factory, realtime=True)


async def start_from_recipes_screen(pilot, app, name: str, trials: str = "1", realtime: bool = True,
                                    params: str = "") -> None:
    if app.screen is not app.get_screen("recipes"):
        await pilot.press("1")
    table = app.screen.query_one("#recipe-table", DataTable)
    table.focus()
    table.move_cursor(row=select_recipe(app, name))
    await pilot.pause()
    assert app.screen.selected.name == name
    app.screen.query_one("#trials").value = ""
    await pilot.click("#trials")
    await pilot.press(*trials)
    app.screen.query_one("#params").value = params
    box = app.screen.query_one("#realtime")
    if box.value != realtime:
        await pilot.click("#realtime")
    await pilot.click("#start")


def status_line(app) -> str:
    return app.get_screen("run").query_one("#run-status").render().plain


@pytest.mark.asyncio
async def test_start_watch_pause_stop_then_find_it_in_history_and_stats(app, factory):
    async with app.run_test(size=(120, 40)) as pilot:
        await start_from_recipes_screen(pilot, app, "tiny")
        assert app.screen is app.get_screen("run")
        tree = app.screen.query_one(LiveTree)
        await wait_for(pilot, lambda: tree.status_of("tiny/creep") == "RUNNING", what="creep running")
        first = dict(tree.statuses)
        assert first["tiny/open gripper"] == "SUCCESS" and first["tiny/snap side"] == "SUCCESS"
        assert first["tiny/hold"] == "INVALID" and first["tiny"] == "RUNNING"
        lines = tree.render_text().plain.splitlines()
        assert any(line.endswith("— moving to above_warehouse") and "▶ move_to \"creep\"" in line for line in lines)
        assert any("✔ gripper \"open gripper\"" in line for line in lines)
        # as drawn on the screen: one line per node, none wrapped (the last one is the last node)
        drawn = ["".join(seg.text for seg in strip) for strip in tree.render_lines(tree.region.reset_offset)]
        assert len(drawn) == len(tree.rows) == 6 and drawn[-1].lstrip().startswith("└─ · move_to \"go home\"")
        assert "▶ move_to \"creep\"" in drawn[3]
        assert "running: creep — moving to above_warehouse" in status_line(app)
        assert "trial 1/1" in status_line(app)
        log = app.screen.query_one(EventLog).entries
        assert any("tiny/open gripper ▶ running" in e for e in log) and any("tiny/open gripper ✔ success" in e for e in log)
        # the captured frame of the real rendered side camera is in the preview, as half blocks
        preview = app.screen.query_one(CameraPreview)
        assert preview.camera == "side" and preview.latest["side"].name.endswith("capture-side.png")
        assert "▀" in preview.render().plain and preview.note == ""
        attempts = app.screen.query_one("#run-attempts", DataTable)
        assert attempts.row_count == 2 and "width_m=" in str(attempts.get_row_at(0)[4])

        # pause: the cell clock stands still; resume: it goes on
        clock = factory.cells[-1].clock
        await pilot.press("p")
        await wait_for(pilot, lambda: app.lifecycle.state == "paused", what="paused")
        await pilot.pause(0.5)  # the tick in flight when p was pressed has ended by now
        t_paused = clock.now()
        await pilot.pause(0.5)
        assert clock.now() == t_paused and "paused" in status_line(app)
        await pilot.press("p")
        await wait_for(pilot, lambda: clock.now() > t_paused + 0.1 and app.live.t > t_paused,
                       what="clock running again")

        await pilot.press("s")
        await wait_for(pilot, lambda: app.live.finished, what="the batch to end")
        [ended] = app.live.ended
        assert ended["outcome"] == "stopped"
        assert tree.status_of("tiny/creep") == "INTERRUPTED" and tree.status_of("tiny/hold") == "INVALID"
        assert "robot stopped" in status_line(app) and app.lifecycle.state == "offline"
        run = run_detail(app.reader, ended["run_id"])
        assert run["run"]["outcome"] == "stopped"
        # the robot was stopped by the halt, and the cell clock did not move after it
        t_stop, pose_at_stop = factory.stops[0]
        assert t_stop == pytest.approx(run["run"]["duration_s"], abs=1e-6)
        assert [a["outcome"] for a in run["attempts"]] == ["success", "success", "interrupted"]

        # a second recipe, not in real time, to success
        await start_from_recipes_screen(pilot, app, "quick", realtime=False)
        await wait_for(pilot, lambda: app.live.recipe.name == "quick" and app.live.finished, what="quick to end")
        assert [e["outcome"] for e in app.live.ended] == ["success"]

        await pilot.press("3")
        history = app.screen
        runs = history.query_one("#runs-table", DataTable)
        assert runs.row_count == 2
        outcomes = {str(runs.get_row_at(i)[1]): str(runs.get_row_at(i)[3]) for i in range(2)}
        assert outcomes == {"tiny": "stopped", "quick": "success"}
        runs.move_cursor(row=1)  # newest first: the stopped tiny run is second
        await pilot.pause()
        assert history.run_id == ended["run_id"]
        assert "stop requested" in history.query_one("#run-summary", Static).render().plain
        detail = history.query_one("#detail-attempts", DataTable)
        assert [str(detail.get_row_at(i)[2]) for i in range(detail.row_count)] == ["success", "success", "interrupted"]
        assert "capture-side.png" in history.query_one("#detail-artifacts", Static).render().plain

        await pilot.press("4")
        stats = app.screen
        by_recipe = stats.query_one("#by-recipe", DataTable)
        assert [(str(by_recipe.get_row_at(i)[0]), by_recipe.get_row_at(i)[1]) for i in range(by_recipe.row_count)] == \
            [("quick", "1/1")]  # a stopped run is not a result of its recipe…
        by_skill = stats.query_one("#by-skill", DataTable)
        skills = {(str(by_skill.get_row_at(i)[0]), str(by_skill.get_row_at(i)[1])): by_skill.get_row_at(i)[2]
                  for i in range(by_skill.row_count)}
        assert skills[("tiny", "gripper")] == "1/1" and skills[("tiny", "capture")] == "1/1"  # …its attempts are


@pytest.mark.asyncio
async def test_estop_mid_motion_stops_the_robot_and_the_cell_stays_estopped_until_reset(app, factory):
    async with app.run_test(size=(120, 40)) as pilot:
        await start_from_recipes_screen(pilot, app, "tiny")
        tree = app.screen.query_one(LiveTree)
        await wait_for(pilot, lambda: tree.status_of("tiny/creep") == "RUNNING" and app.live.t > 0.3,
                       what="the robot creeping")
        await pilot.press("e")
        await wait_for(pilot, lambda: app.live.finished, what="the batch to end")
        [ended] = app.live.ended
        assert ended["outcome"] == "estopped" and app.lifecycle.state == "estopped"
        run = run_detail(app.reader, ended["run_id"])["run"]
        assert run["outcome"] == "estopped"
        t_stop, pose_at_stop = factory.stops[0]
        assert t_stop == pytest.approx(run["duration_s"], abs=1e-6)  # stopped before any further step
        home = factory.cells[0].config.named_pose("home")
        assert np.linalg.norm(np.array(pose_at_stop[:3]) - home[:3]) > 0.002  # it was moving when stopped
        line = status_line(app)
        assert "estopped" in line and "robot stopped" in line and "press r to reset" in line
        assert tree.status_of("tiny/creep") == "INTERRUPTED"

        # nothing starts while e-stopped
        token = app.live.token
        await start_from_recipes_screen(pilot, app, "quick", realtime=False)
        await pilot.pause()
        assert app.live.token == token and app.screen is app.get_screen("recipes")
        assert any("estopped" in n.message for n in app._notifications)

        await pilot.press("2", "r")
        await wait_for(pilot, lambda: app.lifecycle.state == "idle", what="reset to idle")
        await start_from_recipes_screen(pilot, app, "quick", realtime=False)
        await wait_for(pilot, lambda: app.live.token != token and app.live.finished, what="quick after reset")
        assert [e["outcome"] for e in app.live.ended] == ["success"]


@pytest.mark.asyncio
async def test_a_bad_recipe_is_a_notification_not_a_traceback(app):
    async with app.run_test(size=(120, 40)) as pilot:
        screen = app.screen
        assert screen.query_one("#recipe-table", DataTable).get_row_at(select_recipe(app, "broken"))[0].plain == "broken"
        table = screen.query_one("#recipe-table", DataTable)
        table.focus()
        table.move_cursor(row=select_recipe(app, "broken"))
        await pilot.pause()
        assert "no_such_skill" in screen.query_one("#recipe-tree", Static).render().plain
        await pilot.press("g")
        await pilot.pause()
        assert app.live is None
        [note] = [n for n in app._notifications if "cannot start" in n.title]
        assert note.severity == "error" and "no_such_skill" in note.message and "broken.yaml" in note.message


@pytest.mark.asyncio
async def test_quit_during_a_run_stops_it_cleanly_first(app):
    async with app.run_test(size=(120, 40)) as pilot:
        await start_from_recipes_screen(pilot, app, "tiny")
        tree = app.screen.query_one(LiveTree)
        await wait_for(pilot, lambda: tree.status_of("tiny/creep") == "RUNNING", what="creep running")
        run_id = app.live.run_id
        await pilot.press("q")
        await wait_for(pilot, lambda: not app.is_running, what="the app to exit")
    assert app.reader.run(run_id)["outcome"] == "stopped"  # closed in the log, not left 'running'


@pytest.mark.asyncio
async def test_f9_estops_even_while_typing_in_a_field(app):
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.click("#seed")
        assert app.focused.id == "seed"
        await pilot.press("4", "f9")
        assert app.screen.query_one("#seed").value in ("04", "40")  # typing still types
        assert app.lifecycle.state == "estopped"
        assert any("E-STOP" in n.message for n in app._notifications)


@pytest.mark.asyncio
async def test_a_device_fault_is_a_notification_and_the_cell_stays_faulted_until_reset(tmp_path):
    from cell.errors import DeviceError

    def unplugged(config, seed):
        raise DeviceError("robot", "no answer from 192.168.1.10:30004")

    app = create_app(db=tmp_path / "cell.db", recipes_dir=write_recipes(tmp_path / "recipes"),
                     cell_factory=unplugged, realtime=False)
    async with app.run_test(size=(120, 40)) as pilot:
        assert app.start(tmp_path / "recipes" / "quick.yaml")
        await wait_for(pilot, lambda: app.live.finished, what="the failed batch")
        [ended] = app.live.ended
        assert (ended["outcome"], ended["cause"]) == ("failure", "device_fault")
        assert app.lifecycle.state == "faulted"
        assert any("device fault" in n.message and n.severity == "error" for n in app._notifications)
        assert "FAULTED: press r to reset" in status_line(app)
        assert "192.168.1.10" in app.reader.run(ended["run_id"])["message"]
        assert not app.start(tmp_path / "recipes" / "quick.yaml")  # refused while faulted
        await pilot.press("r")
        await wait_for(pilot, lambda: app.lifecycle.state == "idle", what="reset")


@pytest.mark.asyncio
async def test_the_status_timer_survives_a_screen_whose_children_are_gone(app):
    # While the app shuts down it removes a screen's children before the screen's half-second timer stops;
    # a tick in between once crashed the app (NoMatches on StatusLines).
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("2")
        await pilot.pause()
        run = app.get_screen("run")
        await run.query_one("#run-status").remove()
        run.refresh_status()  # nothing to draw on, and no error
        assert not run.query("#run-status")


@pytest.mark.asyncio
async def test_params_typed_on_the_recipes_screen_replace_the_recipes_own(app):
    async with app.run_test(size=(120, 40)) as pilot:
        await start_from_recipes_screen(pilot, app, "tiny", params="creep = 0.05", realtime=False)
        assert app.screen is app.get_screen("recipes")  # "creep = 0.05" is three words, not NAME=VALUE
        assert any("'creep'" in n.message and "NAME=VALUE" in n.message for n in app._notifications)
        assert not any("--param" in n.message for n in app._notifications)  # the box is not the CLI option
        await start_from_recipes_screen(pilot, app, "tiny", params="nope=1", realtime=False)
        assert app.screen is app.get_screen("recipes")  # the recipe has no parameter 'nope'
        assert any("nope" in n.message for n in app._notifications)

        await start_from_recipes_screen(pilot, app, "tiny", params="creep=0.05", realtime=False)
        assert app.screen is app.get_screen("run") and app.live.recipe.params == {"creep": 0.05}
        await wait_for(pilot, lambda: app.live.finished, what="the tiny run")
        [ended] = app.live.ended
        creep = [a for a in run_detail(app.reader, ended["run_id"])["attempts"] if a["node_path"] == "tiny/creep"]
        assert creep[0]["params"]["speed"] == 0.05  # the recipe's own is 0.01

        await pilot.press("1")
        await pilot.pause()
        box = app.screen.query_one("#params")
        assert box.value == "creep=0.05" and "creep=0.01" in box.placeholder  # kept for the same recipe
        app.screen.query_one("#recipe-table", DataTable).move_cursor(row=select_recipe(app, "quick"))
        await pilot.pause()
        assert box.value == "" and box.placeholder == "this recipe has no parameters"
        app.screen.query_one("#recipe-table", DataTable).move_cursor(row=select_recipe(app, "tiny"))
        await pilot.pause()
        assert box.value == "creep=0.05"


@pytest.mark.asyncio
async def test_a_skills_overlay_is_a_view_in_the_preview_beside_the_cameras(tmp_path, factory):
    (tmp_path / "recipes").mkdir()
    (tmp_path / "recipes" / "scan.yaml").write_text("""\
name: scan
cell: sim
tree:
  skill: scan_cable
  with: {views: 3}
""")
    app = create_app(db=tmp_path / "cell.db", recipes_dir=tmp_path / "recipes", cell_factory=factory, realtime=False)
    async with app.run_test(size=(120, 40)) as pilot:
        assert app.start(tmp_path / "recipes" / "scan.yaml")
        await wait_for(pilot, lambda: app.live.finished, what="the scan", timeout=120)
        overlay = app.live.frames.get("scan_cable")
        assert overlay is not None and overlay.endswith("scan.png")  # saved whether or not the scan succeeded
        preview = app.get_screen("run").query_one(CameraPreview)
        cameras = list(factory.cells[0].config.cameras)
        assert preview.cameras[:len(cameras)] == cameras and preview.cameras[-1] == "scan_cable"
        while preview.camera != "scan_cable":
            await pilot.press("c")
        await pilot.pause()
        drawn = preview.render().plain
        assert drawn.startswith("view scan_cable") and "scan.png" in drawn.splitlines()[0] and "▀" in drawn
        await pilot.press("c")
        assert preview.camera == cameras[0] and preview.render().plain.startswith("camera ")


@pytest.mark.asyncio
async def test_runner_events_after_the_run_screen_lost_its_widgets_are_kept_not_drawn(app):
    # At exit the screen's widgets go first; an event the worker posts in between must not crash the app.
    async with app.run_test(size=(120, 40)) as pilot:
        assert app.start(app.recipes_dir / "quick.yaml", realtime=False)
        await wait_for(pilot, lambda: app.live.finished, what="the quick run")
        run = app.get_screen("run")
        assert app._run_screen() is run
        await run.query_one("#event-log").remove()
        app.post_message(TrialStartedMessage(app.live.token, TrialStarted("b", 99, 1, 2, 5, "quick")))
        await pilot.pause()
        assert app.live.run_id == 99 and app.live.log[-1][1].startswith("trial 2/2 started: run 99")  # kept
