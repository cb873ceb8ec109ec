"""Tick overhead of the runner: a 50-node tree ticked bare (py_trees ``tick_once``) vs through `cell.runner`.

The runner path is the real one — `Runner.run()` with a real SQLite store, every node status change logged as
an event, attempt sink, control checks, the robot e-stop poll — on a bench cell whose clock does nothing but
count (so physics or sleeping does not hide the runner's own cost). The tree: a memoryless sequence of 7
selectors over 41 "flipper" leaves that alternate SUCCESS/FAILURE with different periods (so statuses keep
changing and events keep being written) and one RUNNING leaf that keeps the tree alive; 50 nodes.

    .venv/bin/python bench/bench_runner.py [--ticks 5000] [--repeats 3]

Prints the per-tick cost of each path (best of the repeats), the events written per tick and the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import py_trees
from py_trees.common import Status
from rich.progress import Progress

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cell.config import load_cell_config  # noqa: E402
from cell.runner import Runner, TreeRecipe  # noqa: E402
from cell.store import Store  # noqa: E402

TICK_HZ = 50.0


class Flipper(py_trees.behaviour.Behaviour):
    """SUCCESS or FAILURE, flipping every ``period`` ticks of its own."""

    def __init__(self, name: str, period: int, phase: int):
        super().__init__(name)
        self.period, self.n = period, phase

    def update(self) -> Status:
        self.n += 1
        return Status.SUCCESS if (self.n // self.period) % 2 else Status.FAILURE


def make_tree() -> py_trees.behaviour.Behaviour:
    selectors = []
    k = 0
    for s in range(7):
        leaves = []
        for j in range(6 if s < 6 else 5):
            leaves.append(Flipper(f"leaf{k}", period=2 + (k % 7), phase=k))
            k += 1
        selectors.append(py_trees.composites.Selector(f"sel{s}", memory=False, children=leaves))
    root = py_trees.composites.Sequence("root", memory=False,
                                        children=[*selectors, py_trees.behaviours.Running(name="alive")])
    # a selector whose leaves all failed would fail the sequence: the last leaf of each selector never fails
    for sel in selectors:
        sel.children[-1].update = lambda: Status.SUCCESS  # type: ignore[method-assign]
    n = len(list(root.iterate()))
    assert n == 50, n
    return root


class CountingClock:
    """A clock that only counts: the runner's cost without physics or sleeping."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def bench_cell_factory(config, seed):
    from cell.devices.base import Cell

    class Robot:  # only what the runner's loop and Cell.close touch
        is_connected = False

        def emergency_stopped(self):
            return False

        def stop_l(self, decel=10.0):
            pass

    return Cell(config=config, robot=Robot(), gripper=Robot(), cameras={}, operator=None, clock=CountingClock())


def bare(ticks: int) -> float:
    root = make_tree()
    t0 = time.perf_counter()
    for _ in range(ticks):
        root.tick_once()
    return (time.perf_counter() - t0) / ticks


def through_runner(ticks: int, folder: Path, cell_yaml: Path, on_event=None) -> tuple[float, float]:
    store = Store(folder / f"bench-{time.monotonic_ns()}.db")
    recipe = TreeRecipe("bench", make_tree, cell=cell_yaml)
    runner = Runner(recipe, store=store, cell_factory=bench_cell_factory, max_duration_s=(ticks - 1.5) / TICK_HZ,
                    on_event=on_event)
    t0 = time.perf_counter()
    summary = runner.run()
    wall = time.perf_counter() - t0
    run_id = summary["runs"][0]["id"]
    n_ticks = store.run(run_id)["ticks"]
    n_events = store.db.conn.execute("SELECT COUNT(*) FROM events WHERE run = ?", (run_id,)).fetchone()[0]
    store.close()
    assert n_ticks == ticks, (n_ticks, ticks)
    return wall / ticks, n_events / ticks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cell_yaml = folder / "bench_cell.yaml"
        cell_yaml.write_text(f"name: bench\ntick_hz: {TICK_HZ}\nrobot: {{type: bench}}\ngripper: {{type: bench}}\n")
        load_cell_config(cell_yaml)
        bare_s, run_s, tui_s, per_tick_events = [], [], [], 0.0
        with Progress(transient=True) as bar:
            task = bar.add_task("ticking", total=args.repeats * 3)
            for _ in range(args.repeats):  # interleaved, so drifts in machine load hit both alike
                bare_s.append(bare(args.ticks))
                bar.advance(task)
                cost, per_tick_events = through_runner(args.ticks, folder, cell_yaml)
                run_s.append(cost)
                bar.advance(task)
                tui_s.append(through_runner(args.ticks, folder, cell_yaml, on_event=lambda e: None)[0])
                bar.advance(task)
    b, r, u = min(bare_s), min(run_s), min(tui_s)
    print(f"50-node tree, {args.ticks} ticks, best of {args.repeats} (median in brackets)")
    print(f"  bare py_trees tick_once : {b * 1e6:8.1f} µs/tick  [{statistics.median(bare_s) * 1e6:.1f}]")
    print(f"  through the runner      : {r * 1e6:8.1f} µs/tick  [{statistics.median(run_s) * 1e6:.1f}]"
          f"   ({per_tick_events:.1f} events/tick logged to SQLite)")
    print(f"  runner + Tick events    : {u * 1e6:8.1f} µs/tick  [{statistics.median(tui_s) * 1e6:.1f}]"
          f"   (on_event callback, as the TUI uses it)")
    print(f"  ratio runner / bare     : {r / b:.3f}x   (aim <= 1.2x)")
    print(f"  ratio with Tick events  : {u / b:.3f}x")


if __name__ == "__main__":
    main()
