"""Benchmarks of the simulated cell (not part of the test run).

Prints:
1. physics speed of the insertion scene (wire grasped, tip pushed into the terminal block's hole), as a
   real-time factor (sim seconds per wall second), with the idle scene measured in the same run as a baseline;
2. render time per camera at 640×480: RGB, depth, segmentation;
3. one trial of recipes/smoke.yaml through the runner (`cell run`), wall seconds.

Targets (issue 3): physics ≥ 5× real time, 640×480 RGB ≤ 40 ms, a smoke trial ≤ 10 s.
Run: MUJOCO_GL=egl .venv/bin/python bench/bench_sim.py [--quick]
     MUJOCO_GL=egl .venv/bin/python bench/bench_sim.py --images docs/img   (the pictures of docs/sim.md)
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.progress import Progress  # noqa: E402
from rich.table import Table  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cell.config import load_cell_config  # noqa: E402
from cell.devices.sim import open_sim_cell  # noqa: E402

DOWN = Rotation.from_rotvec([np.pi, 0.0, 0.0])


def _run_until(cell, pred, timeout=20.0):
    t0 = cell.clock.now()
    while not pred() and cell.clock.now() - t0 < timeout:
        cell.clock.advance(1 / 50)


def _move(cell, pose, speed=0.25):
    cell.robot.move_l(pose, speed, 1.2)
    _run_until(cell, cell.robot.motion_done)


def _grasp_near_tip(cell) -> None:
    """Grasp the wire 3 cm from its tip (ground truth; the hand turned to the heading of its last stretch) and
    lift it 6 cm."""
    pts = cell.truth.centreline()
    p = cell.truth.point_from_tip(0.03)
    d = pts[-1] - pts[-3]
    rv = (Rotation.from_euler("z", np.arctan2(d[1], d[0])) * DOWN).as_rotvec()
    _move(cell, np.r_[p + [0, 0, 0.04], rv])
    _move(cell, np.r_[p, rv], 0.1)
    cell.gripper.move(0.0, 0.05, 10.0)
    _run_until(cell, cell.gripper.motion_done)
    _move(cell, np.r_[p + [0, 0, 0.06], rv], 0.1)


def insertion_scene(seed: int = 2):
    """A cell with the wire grasped 3 cm from its tip and the tip aligned 1 cm before the hole entry."""
    cell = open_sim_cell(load_cell_config("sim"), seed=seed, resolution=(64, 48),
                         overrides={"sim": {"randomize": {"cable_curvature": [0, 0], "tip_bend_deg": [0, 0]}}})
    _grasp_near_tip(cell)
    _move(cell, cell.pose("above_hole"))
    hole = cell.truth.hole_T("terminal_1")
    pose = cell.pose("above_hole").copy()
    pose[:3] += hole[:3, 3] - 0.01 * hole[:3, 2] - cell.truth.tip_pose().position
    _move(cell, pose, 0.05)
    return cell, pose, hole


def rtf(cell, sim_seconds: float, tick: float = 1 / 50, blocks: int = 6) -> dict[str, float]:
    """Real-time factors while ticking the clock for ``sim_seconds`` in ``blocks`` equal blocks.

    ``wall``: sim seconds per wall second; ``cpu``: per CPU second of this process (what one idle core gives —
    on a shared machine the wall figure depends on the other processes). Median and best block of each: the
    best block is the one least disturbed by other load."""
    n = max(1, int(round(sim_seconds / tick / blocks)))
    wall, cpu = [], []
    for _ in range(blocks):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            cell.clock.advance(tick)
        wall.append(n * tick / (time.perf_counter() - t0))
        cpu.append(n * tick / max(time.process_time() - c0, 1e-9))
    return {"wall": statistics.median(wall), "wall_best": max(wall), "cpu": statistics.median(cpu),
            "cpu_best": max(cpu)}


def mj_step_cost(cell, steps: int = 300, repeats: int = 5) -> float:
    """CPU µs per bare mj_step from the current state (best of ``repeats``; the state is restored each time)."""
    import mujoco

    m, d = cell.truth.world.model, cell.truth.world.data
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(m, kind))
    mujoco.mj_getState(m, d, state, kind)
    best = float("inf")
    for _ in range(repeats):
        mujoco.mj_setState(m, d, state, kind)
        c0 = time.process_time()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        best = min(best, (time.process_time() - c0) / steps * 1e6)
    mujoco.mj_setState(m, d, state, kind)
    return best


def bench_physics(console: Console, sim_seconds: float) -> dict:
    idle = open_sim_cell(load_cell_config("sim"), seed=2, resolution=(64, 48))
    idle_r = rtf(idle, sim_seconds)
    idle_step = mj_step_cost(idle)
    idle.close()
    cell, pose, hole = insertion_scene()
    ins = pose.copy()
    ins[:3] += 0.018 * hole[:3, 2]
    cell.robot.move_l(ins, 0.01, 0.5)  # a slow insertion keeps the tip in contact with the hole all along
    cell.clock.advance(0.5)
    ins_step = mj_step_cost(cell)
    ins_r = rtf(cell, sim_seconds)
    depth = cell.truth.inserted_depth("terminal_1")
    ncon = cell.truth.world.data.ncon
    cell.close()
    t = Table(title="physics real-time factor (dt 2 ms, 41-vertex 2 mm wire): median / best block")
    for col in ("scene", "wall", "per CPU second", "bare mj_step (CPU)", "note"):
        t.add_column(col)
    t.add_row("idle cell (baseline)", f"{idle_r['wall']:.1f}× / {idle_r['wall_best']:.1f}×",
              f"{idle_r['cpu']:.1f}× / {idle_r['cpu_best']:.1f}×", f"{idle_step:.0f} µs", "wire resting, robot still")
    t.add_row("insertion", f"{ins_r['wall']:.1f}× / {ins_r['wall_best']:.1f}×",
              f"{ins_r['cpu']:.1f}× / {ins_r['cpu_best']:.1f}×", f"{ins_step:.0f} µs",
              f"tip pushed {depth * 1000:.1f} mm into the hole, {ncon} contacts; "
              f"{ins_r['cpu'] / idle_r['cpu']:.2f}× the idle speed")
    console.print(t)
    return {"idle": idle_r, "insertion": ins_r, "insertion_step_us": ins_step}


def bench_render(console: Console, repeats: int) -> dict:
    cell = open_sim_cell(load_cell_config("sim"), seed=2)
    w = cell.truth.world
    t = Table(title="render 640×480 (ms, median of %d)" % repeats)
    for col in ("camera", "rgb", "depth", "seg", "grab() rgb+depth+noise"):
        t.add_column(col)
    out = {}
    with Progress(console=console, transient=True) as prog:
        task = prog.add_task("rendering", total=len(cell.cameras) * 4 * repeats)
        for name, cam in cell.cameras.items():
            w.render(name, 640, 480)  # warm up the renderer
            row = []
            for kind in ("rgb", "depth", "seg", "grab"):
                times = []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    cam.grab() if kind == "grab" else w.render(name, 640, 480, kind)
                    times.append((time.perf_counter() - t0) * 1000)
                    prog.advance(task)
                row.append(statistics.median(times))
            out[name] = row[0]
            t.add_row(name, *(f"{v:.1f}" for v in row))
    cell.close()
    console.print(t)
    return out


def bench_smoke(console: Console) -> float | None:
    recipe = ROOT / "recipes" / "smoke.yaml"
    if not recipe.exists():
        console.print("smoke trial: recipes/smoke.yaml not found — skipped")
        return None
    env = dict(os.environ, CELL_HOME=str(ROOT / "out" / "bench_sim_home"))
    t0 = time.perf_counter()
    res = subprocess.run([str(ROOT / ".venv" / "bin" / "cell"), "run", str(recipe), "--trials", "1"],
                         capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    ok = res.returncode == 0
    console.print(f"smoke trial (cell run recipes/smoke.yaml --trials 1, process start included): "
                  f"{wall:.2f} s wall, {'success' if ok else 'FAILED: ' + res.stderr.strip()[-200:]}")
    return wall


def write_images(console: Console, out_dir: Path, seed: int = 2) -> None:
    """The pictures of docs/sim.md: every camera with the wire grasped and its tip at the correction pose,
    plus the top camera's depth and ground-truth masks."""
    import cv2

    from cell.devices.sim import view_image

    out_dir.mkdir(parents=True, exist_ok=True)
    cell = open_sim_cell(load_cell_config("sim"), seed=seed)
    scans = {"gripper_scan": view_image(cell, "gripper")}
    cell.robot.move_l(cell.pose("above_warehouse"), 0.5, 2.0)
    _run_until(cell, cell.robot.motion_done)
    scans["gripper_scan"] = view_image(cell, "gripper")
    _grasp_near_tip(cell)
    _move(cell, cell.pose("correction"))
    cell.clock.advance(0.5)
    images = {**scans, "gripper": view_image(cell, "gripper"), "side": view_image(cell, "side"),
              "top": view_image(cell, "top"), "top_depth": view_image(cell, "top", "depth"),
              "side_seg": view_image(cell, "side", "seg")}
    cell.close()
    for name, img in images.items():
        path = out_dir / f"sim_{name}.png"
        cv2.imwrite(str(path), img[..., ::-1])
        console.print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (a rough figure in a few seconds)")
    ap.add_argument("--images", type=Path, default=None,
                    help="only write the docs pictures (sim_<camera>.png) into this folder")
    args = ap.parse_args()
    console = Console()
    if args.images is not None:
        write_images(console, args.images)
        return
    console.print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    phys = bench_physics(console, 2.0 if args.quick else 6.0)
    rend = bench_render(console, 5 if args.quick else 20)
    smoke = bench_smoke(console)
    console.print("targets: physics ≥ 5× real time · RGB ≤ 40 ms · smoke trial ≤ 10 s")
    ins = phys["insertion"]
    console.print(f"  physics insertion {ins['wall']:.1f}× wall (best block {ins['wall_best']:.1f}×), "
                  f"{ins['cpu']:.1f}× per CPU second (best {ins['cpu_best']:.1f}×) "
                  f"({'ok' if ins['wall'] >= 5 else 'wall BELOW TARGET'}); "
                  f"RGB worst {max(rend.values()):.1f} ms ({'ok' if max(rend.values()) <= 40 else 'ABOVE TARGET'})"
                  + ("" if smoke is None else f"; smoke {smoke:.1f} s ({'ok' if smoke <= 10 else 'ABOVE TARGET'})"))


if __name__ == "__main__":
    main()
