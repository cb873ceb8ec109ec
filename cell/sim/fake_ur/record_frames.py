"""Record the replay frames of the fake-UR cell from the simulated cell: ``python -m cell.sim.fake_ur.record_frames``.

For each camera of ``recipes/cells/sim.yaml`` it renders one frame at each named pose given (default: home,
above_warehouse) at a reduced resolution and writes ``<out>/<camera>/<NNN>_<pose>.png`` and
``<out>/<camera>/intrinsics.yaml`` (K, dist, width, height) — what `cell.devices.replay` reads, so the
fake-UR cell (recipes/cells/fake_ur.yaml) shows real-looking images of the same layout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import yaml

from cell.config import load_cell_config
from cell.devices.sim import open_sim_cell


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="recipes/cells/replay", type=Path)
    ap.add_argument("--cell", default="sim")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--poses", nargs="+", default=["home", "above_warehouse"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cell = open_sim_cell(load_cell_config(args.cell), args.seed, resolution=(args.width, args.height))
    try:
        for i, pose in enumerate(args.poses):
            cell.robot.move_l(cell.pose(pose), 0.5, 2.0)
            for _ in range(2000):
                if cell.robot.motion_done():
                    break
                cell.clock.advance(0.02)
            for name, cam in cell.cameras.items():
                frame = cam.grab()
                folder = args.out / name
                folder.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(folder / f"{i:03d}_{pose}.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
                intr = {"K": frame.K.tolist(), "dist": frame.dist.tolist(), "width": frame.width,
                        "height": frame.height}
                (folder / "intrinsics.yaml").write_text(yaml.safe_dump(intr, default_flow_style=None))
                print(f"{folder / f'{i:03d}_{pose}.png'}")
    finally:
        cell.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
