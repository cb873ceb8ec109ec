"""Seed 001's experiment on the simulated cell: success of the three insert_wire recipes, tip error vs truth.

For each recipe (full correction, position only, none) the same trial worlds (trial i of batch seed S gets
`cell.runner.trial_seed(S, i)`, so the three recipes meet identical wires, bends, lights and noise) are run
through the real runner and store, spread over ``--workers`` processes. Per recipe it prints successes / trials
with the 95 % Wilson interval, the leading failure causes, the tip error of `correct_tip` against the
simulator's ground truth at the moment of the measurement (position mm, direction °) and the wall time per
trial. The ground truth is read here, in the bench, never by a skill.

    MUJOCO_GL=egl nice -n 10 .venv/bin/python bench/bench_insert.py --trials 50 [--workers 2] [--seed 0]
        [--recipes insert_wire,insert_wire_position_only,insert_wire_no_correction]
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

RECIPES = ("insert_wire", "insert_wire_position_only", "insert_wire_no_correction")


def run_trial(recipe_name: str, seed: int, trial: int, db: str) -> dict:
    """One trial of a recipe on the sim cell: outcome, cause, wall time and the tip error against truth."""
    from cell.devices.sim import open_sim_cell
    from cell.recipes import load_recipe
    from cell.runner import AttemptFinished, Runner, trial_seed
    from cell.store import Store

    recipe = load_recipe(ROOT / "recipes" / f"{recipe_name}.yaml")
    world_seed = trial_seed(seed, trial)
    out: dict = {"recipe": recipe_name, "trial": trial, "world_seed": world_seed}
    runner: Runner | None = None

    def on_event(event) -> None:
        if runner is not None and runner.cell is not None and "bend_deg" not in out:
            out["bend_deg"] = runner.cell.truth.sampled.get("tip_bend_deg")
        if isinstance(event, AttemptFinished) and event.record.skill == "correct_tip" \
                and "tip_base" in event.record.measurements:
            m = event.record.measurements
            truth = runner.cell.truth.tip_pose()
            err = np.asarray(m["tip_base"]) - truth.position
            out["tip_error_mm"] = 1000 * float(np.linalg.norm(err))
            out["tip_error_xyz_mm"] = (1000 * err).round(2).tolist()
            d = np.asarray(m["direction_base"])
            out["dir_error_deg"] = float(np.degrees(np.arccos(np.clip(d @ truth.direction, -1, 1))))
            out["alpha_deg"], out["beta_deg"] = m["alpha_deg"], m["beta_deg"]
            # the difficulty: how far the true tip is from the nominal one (grasp distance straight along x_g)
            from cell.geometry import inv, pose_to_T

            T_gb = inv(pose_to_T(runner.cell.robot.tcp_pose()))
            tip_g = T_gb[:3, :3] @ truth.position + T_gb[:3, 3]
            dir_g = T_gb[:3, :3] @ truth.direction
            out["true_lateral_mm"] = 1000 * float(np.hypot(tip_g[1], tip_g[2]))
            out["true_dir_dev_deg"] = float(np.degrees(np.arccos(np.clip(dir_g[0], -1, 1))))

    store = Store(db)
    runner = Runner(recipe, store=store, seed=seed, trials=1, on_event=on_event, tick_events=False,
                    cell_factory=lambda config, _s: open_sim_cell(config, world_seed))
    t0 = time.perf_counter()
    summary = runner.run()
    out["wall_s"] = time.perf_counter() - t0
    run = summary["runs"][0]
    out["outcome"], out["cause"], out["cell_s"] = run["outcome"], run["failure_cause"], run["duration_s"]
    return out


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    from cell.store.queries import wilson_interval

    return wilson_interval(k, n, z)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--recipes", default=",".join(RECIPES))
    args = ap.parse_args()
    names = [r.strip() for r in args.recipes.split(",") if r.strip()]
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    tmp = Path(tempfile.mkdtemp(prefix="bench-insert-"))
    jobs = [(name, i) for i in range(args.trials) for name in names]
    results: dict[str, list[dict]] = collections.defaultdict(list)
    t0 = time.perf_counter()
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()) as bar:
        task = bar.add_task("trials", total=len(jobs))
        # one store file per trial so two processes never write the same SQLite file at once
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = [pool.submit(run_trial, name, args.seed, i, str(tmp / f"{name}-{i}.db")) for name, i in jobs]
            for fut in as_completed(futures):
                r = fut.result()
                results[r["recipe"]].append(r)
                bar.advance(task)
    elapsed = time.perf_counter() - t0
    print(f"\n{args.trials} trials per recipe, batch seed {args.seed}, {args.workers} workers, "
          f"{elapsed:.0f} s wall in all")
    for name in names:
        rs = sorted(results[name], key=lambda r: r["trial"])
        n = len(rs)
        k = sum(r["outcome"] == "success" for r in rs)
        lo, hi = wilson(k, n)
        causes = collections.Counter(r["cause"] for r in rs if r["outcome"] != "success")
        tip = [r["tip_error_mm"] for r in rs if "tip_error_mm" in r]
        ang = [r["dir_error_deg"] for r in rs if "dir_error_deg" in r]
        wall = [r["wall_s"] for r in rs]
        print(f"\n{name}: {k}/{n} = {100 * k / n:.0f}%  (95% Wilson {100 * lo:.1f}–{100 * hi:.1f}%)")
        if causes:
            print("  failure causes: " + ", ".join(f"{c} ×{m}" for c, m in causes.most_common()))
        if tip:
            print(f"  tip position error vs truth: mean {np.mean(tip):.2f} mm, median {np.median(tip):.2f}, "
                  f"p95 {np.percentile(tip, 95):.2f}, max {np.max(tip):.2f} (n={len(tip)})")
            print(f"  tip direction error vs truth: mean {np.mean(ang):.2f}°, median {np.median(ang):.2f}°, "
                  f"p95 {np.percentile(ang, 95):.2f}°, max {np.max(ang):.2f}°")
        lat = [r["true_lateral_mm"] for r in rs if "true_lateral_mm" in r]
        dev = [r["true_dir_dev_deg"] for r in rs if "true_dir_dev_deg" in r]
        if lat:
            print(f"  true tip vs nominal (x_g at the grasp distance): lateral offset mean {np.mean(lat):.2f} mm "
                  f"(p95 {np.percentile(lat, 95):.2f}), direction off x_g mean {np.mean(dev):.1f}° "
                  f"(p95 {np.percentile(dev, 95):.1f}°)")
        print(f"  wall per trial: mean {np.mean(wall):.1f} s, max {np.max(wall):.1f} s "
              f"(cell time mean {np.mean([r['cell_s'] for r in rs]):.1f} s)")
        if os.environ.get("BENCH_VERBOSE"):
            for r in rs:
                print(f"    trial {r['trial']:3d} bend {r.get('bend_deg') or 0:6.1f}° {r['outcome']:8s} "
                      f"{r['cause'] or '':20s} tip {r.get('tip_error_mm', float('nan')):.2f} mm "
                      f"dir {r.get('dir_error_deg', float('nan')):.2f}° α {r.get('alpha_deg', float('nan')):.1f}° "
                      f"β {r.get('beta_deg', float('nan')):.1f}° err {r.get('tip_error_xyz_mm')}")


if __name__ == "__main__":
    main()
