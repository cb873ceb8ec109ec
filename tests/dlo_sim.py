"""Test helpers for the DLO-in-hole skills: open the simulated cell, tick skills on it like the runner does.

Full-resolution cameras (640×480): the 2 mm wire is 2–3 px wide in the scan views, so the perception the
skills run needs them; the scan uses 3 views in tests to keep the time down.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from cell.config import load_cell_config
from cell.devices.sim import open_sim_cell
from skills.base import _NullSink
from skills.registry import get

#: A trial world whose wire the whole pipeline handles (tip bend ≈ −17°: the correction matters).
SEED = 673228719
TICK = 1 / 50


def open_cell(seed: int = SEED, overrides: dict | None = None):
    py_trees.blackboard.Blackboard.storage.clear()
    return open_sim_cell(load_cell_config("sim"), seed=seed, overrides=overrides)


def run_skill(cell, name: str, params: dict | None = None, sink=None, max_s: float = 60.0):
    """Tick one skill to completion on ``cell`` (clock advanced one tick per tick). Returns (status, record)."""
    skill = get(name)(params or {})
    sink = sink or _NullSink()
    skill.setup(cell=cell, sink=sink)
    t_end = cell.clock.now() + max_s
    skill.tick_once()
    while skill.status == Status.RUNNING:
        assert cell.clock.now() < t_end, f"{name} still running after {max_s} s of cell time"
        cell.clock.advance(TICK)
        skill.tick_once()
    return skill.status, skill.record


def scan(cell, **params):
    status, rec = run_skill(cell, "scan_cable", {"views": 3, **params})
    assert status == Status.SUCCESS, rec.message
    return rec


def scan_and_grasp(cell):
    scan(cell)
    status, rec = run_skill(cell, "grasp")
    assert status == Status.SUCCESS, rec.message
    return rec


def through_correction(cell, **params):
    scan_and_grasp(cell)
    status, rec = run_skill(cell, "correct_tip", params)
    assert status == Status.SUCCESS, rec.message
    return rec


def through_insertion(cell):
    through_correction(cell)
    status, rec = run_skill(cell, "insert")
    assert status == Status.SUCCESS, rec.message
    return rec
