"""`secure`: the operator tightens the hole's clamping screw on the inserted wire (seed 001 §VI).

On the simulated cell the operator's screwdriver clamps the wire if its tip is deep enough in the hole; on a
real cell the console operator is asked and confirms. Whether the wire is really held is for `pull_test`.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from cell.errors import ConfigError
from skills.base import Skill
from skills.registry import register


@register("secure")
class Secure(Skill):
    """Ask the operator to secure the wire in ``hole`` (the screwdriver) and wait ``settle_s``.

    Measures the operator's answer (``secured``) and how long it took (``operator_s``, wall seconds). Fails
    with ``unknown_hole`` when the cell has no such hole and ``not_secured`` when the operator declines.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        hole: str = Field("terminal_1", description="hole whose screw is tightened")
        settle_s: float = Field(0.2, ge=0, description="cell seconds to wait after tightening")

    causes = ("unknown_hole", "not_secured")

    def run(self):
        import time

        t0 = time.perf_counter()
        try:
            ok = bool(self.cell.operator.secure(self.params.hole))
        except ConfigError as e:
            self.fail("unknown_hole", str(e))
        self.measure(secured=ok, operator_s=round(time.perf_counter() - t0, 3))
        if not ok:
            self.fail("not_secured", f"the operator did not secure {self.params.hole}")
        yield from self.wait_seconds(self.params.settle_s)

    def halt(self) -> None:
        pass  # nothing of the robot moves
