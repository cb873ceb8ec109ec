"""`move_to`: a linear TCP move to a named pose of the cell config (``poses:``), waited for on the cell clock."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from cell.errors import ConfigError
from cell.geometry import pose_error
from skills.registry import register
from skills.base import Skill


@register("move_to")
class MoveTo(Skill):
    """Move the TCP in a straight line to a named pose of the cell config and wait until it is there.

    Measures the reached pose (``tcp_pose``, base frame) and its error against the target
    (``position_error_m``, ``rotation_error_rad``). Fails with ``unknown_pose`` when the cell has no such pose,
    ``timeout`` when the motion does not finish in ``timeout`` cell seconds, ``not_reached`` when it finished
    farther than ``tolerance`` from the target (an obstacle, a protective stop).
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        pose: str = Field(description="name of a pose under poses: in the cell config")
        speed: float = Field(0.25, gt=0, description="TCP speed, m/s")
        accel: float = Field(1.2, gt=0, description="TCP acceleration, m/s²")
        timeout: float = Field(30.0, gt=0, description="cell seconds allowed for the motion")
        tolerance: float = Field(0.005, gt=0, description="largest accepted position error at the end, m")

    causes = ("unknown_pose", "not_reached")

    def run(self):
        p = self.params
        try:
            target = self.cell.pose(p.pose)
        except ConfigError as e:
            self.fail("unknown_pose", str(e))
        robot = self.cell.robot
        self.feedback(f"moving to {p.pose}")
        robot.move_l(target, p.speed, p.accel, asynchronous=True)
        yield
        yield from self.wait_until(robot.motion_done, p.timeout, what=f"move to {p.pose} not done in {p.timeout:g} s")
        reached = robot.tcp_pose()
        pos_err, rot_err = pose_error(reached, target)
        self.measure(tcp_pose=reached, position_error_m=pos_err, rotation_error_rad=rot_err)
        if pos_err > p.tolerance:
            self.fail("not_reached", f"stopped {pos_err * 1000:.1f} mm from {p.pose} (tolerance {p.tolerance * 1000:g} mm)")
