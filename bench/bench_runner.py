"""Tick overhead of the runner: a 50-node tree ticked bare (py_trees ``tick_once``) vs through `cell.runner`.

The runner path is the real one — `Runner.run()` with a real SQLite store, every node status change logged as
an event, attempt sink, control checks, the robot e-stop poll — on a bench cell whose clock does nothing but
count (so physics or sleeping does not hide the runner's own cost). Two trees of 50 nodes, both a memoryless
sequence of 7 selectors over 41 leaves and one RUNNING leaf that keeps the tree alive:

- ``trivial``: py_trees' Success/Failure leaves — statuses settle after the first tick (the runner's own
  per-tick cost: the loop, the status diff, the checks);
- ``churn``: "flipper" leaves alternating SUCCESS/FAILURE with periods of 2–8 ticks, so ~5.5 nodes change
  status every tick and every change is an SQLite row — far more logging than a robot task makes.

    .venv/bin/python bench/bench_runner.py [--ticks 3000] [--repeats 15] [--tree trivial|churn|both]

Each repeat measures bare, runner and runner + Tick events back to back, so a ratio compares runs made
under the same machine load. Prints, per tree, the best per-tick cost of each path, the events written per
tick, and the median [quartiles] of the per-repeat ratios — of CPU time of the process (all threads, the
event writer included; robust on a shared machine) and of wall time.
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


def make_tree(kind: str = "churn") -> py_trees.behaviour.Behaviour:
    """The 50-node bench tree (see the module docstring)."""
    selectors = []
    k = 0
    for s in range(7):
        leaves: list[py_trees.behaviour.Behaviour] = []
        for j in range(6 if s < 6 else 5):
            last = j == (5 if s < 6 else 4)
            if last:  # never fails, so the sequence goes on to the RUNNING leaf
                leaves.append(py_trees.behaviours.Success(name=f"leaf{k}"))
            elif kind == "churn":
                leaves.append(Flipper(f"leaf{k}", period=2 + (k % 7), phase=k))
            else:
                leaves.append(py_trees.behaviours.Failure(name=f"leaf{k}") if (k + s) % 3
                              else py_trees.behaviours.Success(name=f"leaf{k}"))
            k += 1
        selectors.append(py_trees.composites.Selector(f"sel{s}", memory=False, children=leaves))
    root = py_trees.composites.Sequence("root", memory=False,
                                        children=[*selectors, py_trees.behaviours.Running(name="alive")])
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


def bare(ticks: int, kind: str) -> tuple[float, float]:
    """(wall, CPU) seconds per tick of ``root.tick_once()``."""
    root = make_tree(kind)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(ticks):
        root.tick_once()
    return (time.perf_counter() - t0) / ticks, (time.process_time() - c0) / ticks


def through_runner(ticks: int, kind: str, folder: Path, cell_yaml: Path, on_event=None
                   ) -> tuple[float, float, float]:
    """(wall, CPU of all threads incl. the event writer) seconds per tick of a whole `Runner.run()` trial, and
    events logged per tick."""
    store = Store(folder / f"bench-{time.monotonic_ns()}.db")
    recipe = TreeRecipe("bench", lambda: make_tree(kind), cell=cell_yaml)
    runner = Runner(recipe, store=store, cell_factory=bench_cell_factory, max_duration_s=(ticks - 1.5) / TICK_HZ,
                    on_event=on_event)
    t0, c0 = time.perf_counter(), time.process_time()
    summary = runner.run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    run_id = summary["runs"][0]["id"]
    n_ticks = store.run(run_id)["ticks"]
    n_events = store.db.conn.execute("SELECT COUNT(*) FROM events WHERE run = ?", (run_id,)).fetchone()[0]
    store.close()
    assert n_ticks == ticks, (n_ticks, ticks)
    return wall / ticks, cpu / ticks, n_events / ticks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--tree", choices=["trivial", "churn", "both"], default="both")
    args = ap.parse_args()
    kinds = ["trivial", "churn"] if args.tree == "both" else [args.tree]
    results: dict[str, dict[str, list]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cell_yaml = folder / "bench_cell.yaml"
        cell_yaml.write_text(f"name: bench\ntick_hz: {TICK_HZ}\nrobot: {{type: bench}}\ngripper: {{type: bench}}\n")
        load_cell_config(cell_yaml)
        with Progress(transient=True) as bar:
            task = bar.add_task("ticking", total=args.repeats * 3 * len(kinds))
            for _ in range(args.repeats):  # interleaved, so drifts in machine load hit every path alike
                for kind in kinds:
                    r = results.setdefault(kind, {"bare": [], "runner": [], "tick events": [], "events": []})
                    r["bare"].append(bare(args.ticks, kind))
                    bar.advance(task)
                    wall, cpu, events = through_runner(args.ticks, kind, folder, cell_yaml)
                    r["runner"].append((wall, cpu))
                    r["events"].append(events)
                    bar.advance(task)
                    wall, cpu, _ = through_runner(args.ticks, kind, folder, cell_yaml, on_event=lambda e: None)
                    r["tick events"].append((wall, cpu))
                    bar.advance(task)
    print(f"50-node tree, {args.ticks} ticks per measurement, {args.repeats} repeats; per tick: best CPU time of "
          f"the process (all threads) | best wall time; ratio to bare: median [quartiles] over the repeats")
    for kind, r in results.items():
        b_cpu, b_wall = min(c for _, c in r["bare"]), min(w for w, _ in r["bare"])
        print(f"[{kind}]  {statistics.mean(r['events']):.2f} events/tick logged to SQLite")
        print(f"  bare py_trees tick_once   : cpu {b_cpu * 1e6:6.1f} µs | wall {b_wall * 1e6:6.1f} µs")
        for path, label in (("runner", "through the runner"), ("tick events", "runner + Tick events")):
            cpu, wall = min(c for _, c in r[path]), min(w for w, _ in r[path])
            rc = _quartiles([c / bc for (_, c), (_, bc) in zip(r[path], r["bare"])])
            rw = _quartiles([w / bw for (w, _), (bw, _) in zip(r[path], r["bare"])])
            print(f"  {label:26s}: cpu {cpu * 1e6:6.1f} µs | wall {wall * 1e6:6.1f} µs   ratio cpu {rc[1]:.3f}x "
                  f"[{rc[0]:.3f}–{rc[2]:.3f}] | wall {rw[1]:.3f}x [{rw[0]:.3f}–{rw[2]:.3f}]")
    print("aim: runner / bare <= 1.2x ('runner + Tick events' adds the on_event callback a UI uses)")


def _quartiles(xs: list[float]) -> tuple[float, float, float]:
    if len(xs) < 2:
        return (xs[0], xs[0], xs[0])
    q = statistics.quantiles(xs, n=4)
    return (q[0], statistics.median(xs), q[2])


if __name__ == "__main__":
    main()
