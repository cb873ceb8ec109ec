"""`release`: open the fingers and let go of the wire."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from skills.base import Skill
from skills.registry import register


@register("release")
class Release(Skill):
    """Open the gripper to ``width`` and wait until the fingers stop.

    Measures the finger opening (``width_m``) and whether something still blocks them (``object_detected``).
    Fails with ``timeout`` when the fingers do not stop in time.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        width: float = Field(0.02, gt=0, description="finger opening, m")
        speed: float = Field(0.05, gt=0, description="finger speed, m/s")
        timeout: float = Field(3.0, gt=0, description="cell seconds allowed")

    def run(self):
        g = self.cell.gripper
        g.move(self.params.width, self.params.speed, 20.0)
        yield
        yield from self.wait_until(g.motion_done, self.params.timeout, what="the fingers did not open")
        self.measure(width_m=float(g.width()), object_detected=bool(g.object_detected()))

    def halt(self) -> None:
        pass
