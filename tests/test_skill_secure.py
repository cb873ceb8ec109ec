"""secure on the simulated cell: the operator's screwdriver clamps an inserted wire (truth: secured); a hole
the cell lacks is unknown_hole; an operator who declines is not_secured."""

import pytest
from py_trees.common import Status

from cell.devices.base import Operator
from dlo_sim import open_cell, run_skill, through_insertion


class DecliningOperator(Operator):
    """An operator at the console who answers no (the wire looks wrong to them)."""

    def __init__(self):
        self.asked = []

    def secure(self, hole: str) -> bool:
        self.asked.append(hole)
        return False


@pytest.fixture
def cell():
    c = open_cell()
    yield c
    c.close()


def test_secure_clamps_the_inserted_wire(cell):
    through_insertion(cell)
    assert not cell.truth.is_secured("terminal_1")
    status, rec = run_skill(cell, "secure", {"hole": "terminal_1"})
    assert status == Status.SUCCESS, rec.message
    assert rec.measurements["secured"] is True
    assert cell.truth.is_secured("terminal_1")


def test_unknown_hole_and_a_declining_operator(cell):
    status, rec = run_skill(cell, "secure", {"hole": "terminal_9"})
    assert status == Status.FAILURE and rec.cause == "unknown_hole"
    assert "terminal_9" in rec.message
    cell.operator = DecliningOperator()
    status, rec = run_skill(cell, "secure", {"hole": "terminal_1"})
    assert status == Status.FAILURE and rec.cause == "not_secured"
    assert cell.operator.asked == ["terminal_1"]
