"""`wait`: let cell time pass (the simulated world keeps stepping; a real cell sleeps)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from skills.base import Skill
from skills.registry import register


@register("wait")
class Wait(Skill):
    """Wait ``seconds`` of cell-clock time (a cable settling, an operator step). Measures ``waited_s``."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        seconds: float = Field(ge=0, description="cell-clock seconds to wait")

    def run(self):
        t0 = self.cell.clock.now()
        self.feedback(f"waiting {self.params.seconds:g} s")
        yield from self.wait_seconds(self.params.seconds)
        self.measure(waited_s=self.cell.clock.now() - t0)

    def halt(self) -> None:
        pass  # nothing was started
