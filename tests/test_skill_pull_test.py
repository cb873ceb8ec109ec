"""pull_test on the simulated cell: a secured wire resists the pull past the threshold and the force trace is
kept (CSV + PNG); an inserted wire that was never secured slides out: pull_test_failed; a hole the cell lacks
is unknown_hole."""

import cv2
import numpy as np
import pytest
from py_trees.common import Status

from dlo_sim import open_cell, run_skill, through_insertion


@pytest.fixture
def cell():
    c = open_cell()
    yield c
    c.close()


def _artifacts(rec):
    return {kind: path for kind, path in rec.artifacts}


def test_a_secured_wire_holds_the_pull_and_the_trace_is_kept(cell):
    through_insertion(cell)
    run_skill(cell, "secure")
    status, rec = run_skill(cell, "pull_test", {"force_threshold": 2.0})
    assert status == Status.SUCCESS, rec.message
    assert rec.measurements["max_force_n"] >= 2.0
    assert cell.truth.inserted_depth("terminal_1") > 0.004  # still in
    assert not cell.robot.protective_stopped()
    arts = _artifacts(rec)
    data = np.loadtxt(arts["force_trace"], delimiter=",", skiprows=1)
    assert data.shape[1] == 5 and len(data) == rec.measurements["samples"]
    assert np.all(np.diff(data[:, 0]) > 0)
    assert data[:, 4].max() == pytest.approx(rec.measurements["max_force_n"], abs=1e-4)
    img = cv2.imread(arts["force_plot"])
    assert img is not None and img.shape[0] > 100


def test_an_unsecured_wire_slides_out(cell):
    through_insertion(cell)
    status, rec = run_skill(cell, "pull_test", {"force_threshold": 2.0})
    assert status == Status.FAILURE
    assert rec.cause == "pull_test_failed", rec.message
    assert rec.measurements["max_force_n"] < 2.0
    assert rec.measurements["pulled_m"] > 0.009  # the whole pull distance, nothing resisted
    data = np.loadtxt(_artifacts(rec)["force_trace"], delimiter=",", skiprows=1)
    assert np.all(data[:, 4] < 2.0)


def test_a_hole_the_cell_lacks_is_unknown_hole_and_nothing_moves(cell):
    before = np.array(cell.robot.tcp_pose())
    status, rec = run_skill(cell, "pull_test", {"hole": "terminal_9"})
    assert status == Status.FAILURE and rec.cause == "unknown_hole" and "hole_terminal_9" in rec.message
    assert np.allclose(cell.robot.tcp_pose(), before)
