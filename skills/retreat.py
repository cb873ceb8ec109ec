"""`retreat`: move the gripper away — straight up, then optionally to a named pose."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from cell.errors import ConfigError
from skills.base import Skill
from skills.registry import register


@register("retreat")
class Retreat(Skill):
    """Lift the TCP ``lift`` metres along base +z, then go to ``pose`` (a named pose) if given.

    Measures the TCP pose reached (``tcp_pose``). Fails with ``unknown_pose`` for a pose the cell lacks,
    ``unreachable`` / ``timeout`` as any motion.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        lift: float = Field(0.05, ge=0, description="straight-up distance, m")
        pose: str | None = Field(None, description="named pose to end at (optional)")
        speed: float = Field(0.2, gt=0, description="TCP speed, m/s")

    causes = ("unknown_pose",)

    def run(self):
        p = self.params
        robot = self.cell.robot
        target = None
        if p.pose is not None:
            try:
                target = self.cell.pose(p.pose)
            except ConfigError as e:
                self.fail("unknown_pose", str(e))
        if p.lift > 0:
            up = robot.tcp_pose().copy()
            up[2] += p.lift
            yield from self.move_and_wait(up, p.speed, 1.0)
        if target is not None:
            yield from self.move_and_wait(target, p.speed, 1.0)
        self.measure(tcp_pose=robot.tcp_pose())
