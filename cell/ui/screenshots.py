"""Screenshots of every TUI screen for docs/tui.md, taken headless from a real session on the simulated cell.

    python -m cell.ui.screenshots docs/img            # tui_<screen>.svg at 120×40 and tui_<screen>_80x24.svg

It runs recipes/smoke.yaml (2 trials, then one stopped and one e-stopped mid-way) into a throw-away run log,
marks one outcome wrong and annotates its cause, and saves the Recipes, Run (live mid-trial, stopped,
e-stopped), History (with the label), Annotate dialog and Stats screens as SVG (`App.save_screenshot`).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import tempfile
import time
from pathlib import Path

#: slow moves, so that the live screenshot catches the robot on its way
SLOW = {"speed": 0.05}
SIZES = {"": (120, 40), "_80x24": (80, 24), "_200x50": (200, 50)}


async def _wait(pilot, condition, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not condition():
        if time.monotonic() - t0 > timeout:
            notes = "; ".join(n.message for n in pilot.app._notifications)
            raise TimeoutError(f"the session did not reach the expected state (notifications: {notes})")
        await pilot.pause(0.05)


async def _session(out: Path, suffix: str, size: tuple[int, int], recipes: Path, db: Path) -> list[Path]:
    from cell.ui.app import create_app
    from cell.ui.screens import AnnotateScreen
    from cell.ui.widgets import LiveTree

    written: list[Path] = []

    def shot(name: str) -> None:
        path = out / f"tui_{name}{suffix}.svg"
        app.save_screenshot(path.name, path=str(out))
        written.append(path)

    app = create_app(db=db, recipes_dir=recipes, realtime=False)
    async with app.run_test(size=size) as pilot:
        smoke = recipes / "smoke.yaml"
        if not app.reader.db.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]:
            app.start(smoke, trials=2, seed=1)
            await _wait(pilot, lambda: app.live.finished)
            first = app.live.ended[0]["run_id"]
            app.reader.add_label(run=first, outcome="failure", cause="wire_not_secured",
                                 note="operator: tip not in the hole")
        await pilot.press("1")
        await pilot.pause(0.3)
        shot("recipes")
        # the run screen, live: real time, mid-trial
        app.start(smoke, trials=1, seed=7, realtime=True, overrides=SLOW)
        await _wait(pilot, lambda: app.get_screen("run").ready)
        tree = app.get_screen("run").query_one(LiveTree)
        await _wait(pilot, lambda: tree.status_of("smoke/go above warehouse") == "RUNNING")
        await pilot.press("c", "c")  # the top camera: the whole table
        await pilot.pause(0.6)
        shot("run")
        await pilot.press("s")
        await _wait(pilot, lambda: app.live.finished)
        await pilot.pause(0.2)
        shot("run_stopped")
        # e-stop in the middle of a move; the cell stays estopped until reset
        app.start(smoke, trials=1, seed=8, realtime=True, overrides=SLOW)
        await _wait(pilot, lambda: tree.status_of("smoke/go above warehouse") == "RUNNING")
        await pilot.press("e")
        await _wait(pilot, lambda: app.live.finished)
        await pilot.pause(0.2)
        shot("run_estopped")
        await pilot.press("r")
        await pilot.press("3")
        await pilot.pause(0.3)
        history = app.screen
        runs = history.query_one("#runs-table")
        labelled = [i for i, r in enumerate(history.rows) if r["labelled"]]
        runs.move_cursor(row=labelled[0] if labelled else 0)
        await pilot.pause(0.3)
        shot("history")
        await pilot.press("a")
        await _wait(pilot, lambda: isinstance(app.screen, AnnotateScreen))
        await pilot.pause(0.2)
        shot("annotate")
        await pilot.press("escape")
        await pilot.press("4")
        await pilot.pause(0.3)
        shot("stats")
        await pilot.press("q")
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="folder for the SVG files (e.g. docs/img)")
    parser.add_argument("--recipes", type=Path, default=Path(__file__).resolve().parents[2] / "recipes")
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("COLORTERM", "truecolor")  # the preview draws; an SVG has every colour
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as home:
        os.environ["CELL_HOME"] = home
        db = Path(home) / "cell.db"
        for suffix, size in SIZES.items():
            for path in asyncio.run(_session(args.out, suffix, size, args.recipes, db)):
                print(f"wrote {path}")


if __name__ == "__main__":
    main()
