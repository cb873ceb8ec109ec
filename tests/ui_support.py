"""Shared pieces of the TUI tests: small recipes on the simulated cell, a low-resolution sim cell factory that
remembers its cells (and spies on robot stops), and a bounded wait on a condition."""

from __future__ import annotations

import time
from pathlib import Path

from cell.devices.sim import open_sim_cell

RECIPES = {
    # a long wait after a slow move: a run that is still going when the test stops or e-stops it
    "tiny.yaml": """\
name: tiny
description: Open the gripper, capture the side camera, creep towards the warehouse, hold, go home.
cell: sim
trials: 1
params: {creep: 0.01}
tree:
  sequence:
    name: tiny
    children:
      - skill: gripper
        name: open gripper
        with: {action: open}
      - skill: capture
        name: snap side
        with: {camera: side}
      - skill: move_to
        name: creep
        with: {pose: above_warehouse, speed: $creep}
      - skill: wait
        name: hold
        with: {seconds: 30}
      - skill: move_to
        name: go home
        with: {pose: home}
""",
    # done in a fraction of a second of cell time
    "quick.yaml": """\
name: quick
description: Capture the side camera and wait a moment.
cell: sim
trials: 1
tree:
  sequence:
    name: quick
    children:
      - skill: capture
        name: snap side
        with: {camera: side}
      - skill: wait
        name: settle
        with: {seconds: 0.1}
""",
    "broken.yaml": """\
name: broken
cell: sim
tree:
  skill: no_such_skill
""",
}


def write_recipes(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in RECIPES.items():
        (folder / name).write_text(text)
    return folder


class SimFactory:
    """``(config, seed) -> Cell``: the simulated cell at 64×48 pixels; records each cell and every robot stop
    as (cell-clock time, TCP pose) at the moment `stop_l` was called."""

    def __init__(self) -> None:
        self.cells = []
        self.stops: list[tuple[float, list[float]]] = []

    def __call__(self, config, seed):
        cell = open_sim_cell(config, seed, resolution=(64, 48))
        robot, clock = cell.robot, cell.clock
        stop_l = robot.stop_l

        def spy(*args, **kwargs):
            self.stops.append((clock.now(), [float(x) for x in robot.tcp_pose()]))
            return stop_l(*args, **kwargs)

        robot.stop_l = spy
        self.cells.append(cell)
        return cell


async def wait_for(pilot, condition, timeout: float = 30.0, what: str = "condition") -> None:
    """Let the app run until ``condition()`` holds; fail after ``timeout`` wall seconds."""
    t0 = time.monotonic()
    while not condition():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        await pilot.pause(0.02)


def select_recipe(app, name: str) -> int:
    """The row of recipe ``name`` in the recipes table."""
    screen = app.get_screen("recipes")
    return [e.name for e in screen.entries].index(name)
