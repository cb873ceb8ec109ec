"""What watching a run in the TUI costs: the same trials run by the bare `Runner` and inside the headless app.

    nice -n 10 .venv/bin/python bench/bench_tui.py [--trials 3] [--recipe recipes/smoke.yaml]

Both run the recipe's trials on the simulated cell, not paced to wall time (``realtime`` off), with the same
seed, each into its own fresh run log; the app run goes through the worker thread, the thinned tick messages
and the live redraws of the run screen (headless, 120×40). Printed: wall seconds of each, the ratio app/bare,
the process CPU seconds of each (the UI's own cost, less sensitive to other load than wall time), the UI
messages the app received, and whether the two logs agree run by run (outcome and cell-clock
duration) — the UI must not change what the cell does.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]


def bare(recipe_path: Path, trials: int, seed: int, db: Path) -> tuple[float, list[tuple]]:
    from cell.recipes import load_recipe
    from cell.runner import Runner
    from cell.store import Store

    store = Store(db)
    t0, c0 = time.perf_counter(), time.process_time()
    summary = Runner(load_recipe(recipe_path), store=store, seed=seed, trials=trials).run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    store.close()
    return wall, cpu, [(r["outcome"], r["duration_s"]) for r in summary["runs"]]


async def in_app(recipe_path: Path, trials: int, seed: int, db: Path) -> tuple[float, float, list[tuple], dict]:
    from cell.ui import messages
    from cell.ui.app import create_app

    app = create_app(db=db, recipes_dir=recipe_path.parent, realtime=False)
    counts: dict[str, int] = {}
    original = app.post_message

    def counting(message):
        name = type(message).__name__
        if isinstance(message, messages.RunnerMessage):
            counts[name] = counts.get(name, 0) + 1
        return original(message)

    app.post_message = counting
    async with app.run_test(size=(120, 40)):
        t0, c0 = time.perf_counter(), time.process_time()
        app.start(recipe_path, trials=trials, seed=seed)
        while not (app.live is not None and app.live.finished):
            await asyncio.sleep(0.05)  # not pilot.pause: that forces extra refreshes
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ended = [(e["outcome"], round(e["duration_s"], 4)) for e in app.live.ended]
    return wall, cpu, ended, counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "smoke.yaml")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as home:
        os.environ["CELL_HOME"] = home
        wall_bare, cpu_bare, runs_bare = bare(args.recipe, args.trials, args.seed, Path(home) / "bare.db")
        wall_app, cpu_app, runs_app, counts = asyncio.run(in_app(args.recipe, args.trials, args.seed, Path(home) / "app.db"))
    print(f"recipe {args.recipe.name}, {args.trials} trial(s), seed {args.seed}, simulated cell, not real time")
    print(f"  bare Runner      {wall_bare:7.2f} s wall  {cpu_bare:7.2f} s CPU")
    print(f"  in the TUI       {wall_app:7.2f} s wall  {cpu_app:7.2f} s CPU   (ratio TUI/bare: wall "
          f"{wall_app / wall_bare:.2f}, CPU {cpu_app / cpu_bare:.2f})")
    print(f"  load average     {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall ratios need an idle machine)")
    print(f"  UI messages      {', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}")
    same = [(o1, round(d1, 4)) for o1, d1 in runs_bare] == runs_app
    print(f"  same outcomes and cell-clock durations: {same}  {runs_app}")


if __name__ == "__main__":
    main()
