"""`insert`: put the grasped wire's tip into a hole along the hole axis, watching the wrist force (seed 001 §V).

The target frame comes from the hole frame ``hole_<hole>`` of the cell config (z into the hole) and the tip
in the gripper frame left by `correct_tip` (`skills.keys.TIP_CORRECTION`): eq. 5 puts the tip on the hole
axis, eq. 6 (when the orientation correction is on) turns the gripper about the tip by R_z(α) R_y(β) so the
tip points along it. Without a correction the tip is assumed straight ahead of the fingers at the grasp
distance (`skills.keys.GRASP`). The gripper goes to a stand-off ``standoff`` before the entry, the force
sensor is zeroed, and the tip is driven ``depth`` into the hole at ``speed``; a push-back along the axis above
``block_force`` (the tip caught on the rim or the screw) stops the motion: ``insertion_blocked``.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cell.geometry import T_to_pose
from skills import keys
from skills._dlo import TipInGripper, bb_get, blackboard, hole_frame, insertion_gripper_T
from skills.base import Skill
from skills.registry import register


@register("insert")
class Insert(Skill):
    """Drive the wire's tip ``depth`` into hole ``hole`` along its axis; stop and fail if the force says blocked.

    Measures the commanded target (``target_pose``), the push-back force along the hole axis (``max_push_n``,
    N), how far the tip travelled past the entry before it stopped (``travel_m``) and the gripper rotation
    applied (``rotation_deg``). Fails with ``no_grasp`` (nothing grasped), ``unknown_hole`` (no such frame) or
    ``insertion_blocked``.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        hole: str = Field("terminal_1", description="hole name; its frame is hole_<hole> (z into the hole)")
        standoff: float = Field(0.015, gt=0, description="tip distance before the entry at the start, m")
        depth: float = Field(0.009, gt=0, description="tip depth into the hole at the end, m")
        speed: float = Field(0.015, gt=0, description="insertion speed along the hole axis, m/s")
        approach_speed: float = Field(0.3, gt=0, description="TCP speed to the stand-off, m/s")
        block_force: float = Field(1.2, gt=0, description="push-back along the axis that means blocked, N")

    causes = ("no_grasp", "unknown_hole", "insertion_blocked")

    def __init__(self, params=None, name=None):
        super().__init__(params, name)
        self.bb = blackboard(self, read=(keys.TIP_CORRECTION, keys.GRASP))

    def _tip(self) -> TipInGripper:
        corr = bb_get(self.bb, keys.TIP_CORRECTION)
        if corr is not None:
            return corr["tip_g"]
        grasp = bb_get(self.bb, keys.GRASP)
        if grasp is None:
            self.fail("no_grasp", "nothing grasped: run grasp (and correct_tip) before insert")
        return TipInGripper(position=np.array([grasp["distance_from_tip"], 0.0, 0.0]),
                            direction=np.array([1.0, 0.0, 0.0]))

    def run(self):
        p = self.params
        tip = self._tip()
        T_hole = hole_frame(self, p.hole)
        corr = bb_get(self.bb, keys.TIP_CORRECTION)
        rotate = bool(corr["orientation"]) if corr is not None else False
        T_start = insertion_gripper_T(T_hole, tip, -p.standoff, rotate)
        T_end = insertion_gripper_T(T_hole, tip, p.depth, rotate)
        R_nom = insertion_gripper_T(T_hole, tip, 0.0, False)[:3, :3]
        rot = float(np.degrees(np.arccos(np.clip((np.trace(R_nom.T @ T_end[:3, :3]) - 1) / 2, -1, 1))))
        self.measure(target_pose=T_to_pose(T_end), rotation_deg=rot)
        robot = self.cell.robot
        self.feedback("to the stand-off")
        above = T_start.copy()
        above[2, 3] += 0.03
        yield from self.move_and_wait(T_to_pose(above), p.approach_speed, 1.0)
        yield from self.move_and_wait(T_to_pose(T_start), p.approach_speed / 2, 1.0)
        yield from self.wait_seconds(0.2)
        robot.zero_ft_sensor()
        axis = T_hole[:3, 2]
        p0 = robot.tcp_pose()[:3]
        self.feedback("inserting")
        robot.move_l(T_to_pose(T_end), p.speed, 0.5)
        yield
        max_push = 0.0
        t_end = self.cell.clock.now() + 5.0 + (p.standoff + p.depth) / p.speed
        while not robot.motion_done():
            push = float(-robot.tcp_force()[:3] @ axis)
            max_push = max(max_push, push)
            if push > p.block_force:
                robot.stop_l()
                travel = float((robot.tcp_pose()[:3] - p0) @ axis) - p.standoff
                self.measure(max_push_n=max_push, travel_m=travel)
                yield from self.wait_until(robot.motion_done, 2.0)
                self.fail("insertion_blocked", f"{push:.1f} N push-back {travel * 1000:.1f} mm from the entry")
            if self.cell.clock.now() > t_end:
                self.fail("timeout", "insertion did not finish")
            yield
        yield from self.wait_seconds(0.1)
        push = float(-robot.tcp_force()[:3] @ axis)
        max_push = max(max_push, push)
        travel = float((robot.tcp_pose()[:3] - p0) @ axis) - p.standoff
        self.measure(max_push_n=max_push, travel_m=travel)
        if push > p.block_force:
            self.fail("insertion_blocked", f"{push:.1f} N push-back at the end of the insertion")
