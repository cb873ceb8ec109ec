"""`grasp`: pick the scanned wire at a set distance from its tip, aligned with its local tangent (seed 001 §III).

Reads the 3D cable model of `scan_cable` (`skills.keys.CABLE`), puts the TCP on the point ``distance_from_tip``
back along the spline with the gripper's x axis along the local tangent (towards the tip), closes, lifts and
checks the wire is held: the fingers stopped on an object (width, object_detected) both after closing and after
the lift, and a re-look with the gripper camera finds a wire as wide as a held one where its tip should be.
Writes `skills.keys.GRASP`: the grasp pose and where the model put the tip in the gripper frame.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cell.geometry import pose_to_T
from skills import keys
from skills._dlo import bb_get, blackboard, down_pose, perceive, pick_by_colour, segmenter_for, to_gripper
from skills.base import Skill
from skills.registry import register


@register("grasp")
class Grasp(Skill):
    """Grasp the scanned wire ``distance_from_tip`` from its tip, lift it and check it is held.

    Measures the grasp point and heading (base frame), the finger width after closing and after the lift
    (``width_closed_m``, ``width_lifted_m``) and the re-look (``relook_found``, ``relook_radius_px``).
    Fails with ``no_cable_model`` (no scan before), ``grasp_missed`` (the fingers closed on nothing) or
    ``grasp_slipped`` (the wire was lost during the lift, or the re-look does not see it held).
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        distance_from_tip: float = Field(0.03, gt=0.005, le=0.2, description="arc length from the tip, m")
        approach_height: float = Field(0.04, gt=0, description="approach from this far above, m")
        lift: float = Field(0.06, gt=0, description="lift after closing, m")
        open_width: float = Field(0.02, gt=0, description="finger opening before the approach, m")
        force: float = Field(10.0, gt=0, description="grip force, N")
        min_width: float = Field(0.0008, ge=0, description="an opening below this holds nothing, m")
        speed: float = Field(0.3, gt=0, description="TCP speed of the approach, m/s")
        slow_speed: float = Field(0.08, gt=0, description="TCP speed of the last approach and the lift, m/s")
        relook: bool = Field(True, description="check with the gripper camera after the lift")
        camera: str = Field("gripper", description="the eye-in-hand camera of the re-look")
        relook_tolerance_px: float = Field(80.0, gt=0, description="tip found this close to where expected, px")

    causes = ("no_cable_model", "grasp_missed", "grasp_slipped")

    def __init__(self, params=None, name=None):
        super().__init__(params, name)
        self.bb = blackboard(self, read=(keys.CABLE,), write=(keys.GRASP,))

    def run(self):
        p = self.params
        model = bb_get(self.bb, keys.CABLE)
        if model is None:
            self.fail("no_cable_model", "no cable model on the blackboard: run scan_cable first")
        robot, gripper = self.cell.robot, self.cell.gripper
        point = model.point_at(min(p.distance_from_tip, model.length_m * 0.9))
        tangent = model.tangent_at(p.distance_from_tip)
        heading = float(np.arctan2(tangent[1], tangent[0]))
        grasp_pose = down_pose(point, heading)
        above = grasp_pose.copy()
        above[2] += p.approach_height
        self.measure(grasp_point=point, heading_rad=heading)

        gripper.move(p.open_width, 0.1, p.force)
        self.feedback("approaching the wire")
        yield from self.move_and_wait(above, p.speed, 1.0)
        yield from self.wait_until(gripper.motion_done, 3.0, what="gripper did not open")
        yield from self.move_and_wait(grasp_pose, p.slow_speed, 0.5)
        gripper.move(0.0, 0.05, p.force)
        yield
        yield from self.wait_until(gripper.motion_done, 3.0, what="gripper did not stop closing")
        yield from self.wait_seconds(0.1)
        width_closed = float(gripper.width())
        self.measure(width_closed_m=width_closed, object_detected=bool(gripper.object_detected()))
        T_grasp = pose_to_T(robot.tcp_pose())
        if width_closed < p.min_width or not gripper.object_detected():
            gripper.move(p.open_width, 0.1, p.force)
            yield from self.move_and_wait(above, p.slow_speed, 0.5)
            self.fail("grasp_missed", f"fingers closed to {width_closed * 1000:.2f} mm: no wire between them")

        tip_g = to_gripper(T_grasp, model.tip)
        tip_dir_g = T_grasp[:3, :3].T @ model.tip_direction()
        lifted = grasp_pose.copy()
        lifted[2] += p.lift
        self.feedback("lifting")
        yield from self.move_and_wait(lifted, p.slow_speed, 0.5)
        yield from self.wait_seconds(0.2)
        width_lifted = float(gripper.width())
        self.measure(width_lifted_m=width_lifted)
        if width_lifted < p.min_width:
            self.fail("grasp_slipped", f"the wire slipped out during the lift (width {width_lifted * 1000:.2f} mm)")
        if p.relook:
            found, radius = self._relook(tip_g, getattr(model, "colour", None), getattr(model, "diameter_m", None))
            self.measure(relook_found=found, relook_radius_px=radius)
            if not found:
                self.fail("grasp_slipped", "the re-look does not see the wire held between the fingers")
        self.bb.set(keys.GRASP, {"distance_from_tip": p.distance_from_tip, "T_base_grasp": T_grasp,
                                 "tip_g": tip_g, "tip_direction_g": tip_dir_g, "width_m": width_lifted})
        self.measure(model_tip_g=tip_g)

    def _relook(self, tip_g: np.ndarray, colour, diameter_m: float | None) -> tuple[bool, float]:
        """Is a wire seen where its tip should be (±tolerance px) and at least half as wide as the scanned one
        (`diameter_m`; a 2 mm wire where the scan could not read it) at the fingers' depth?"""
        frame = self.cell.camera(self.params.camera).grab()
        res = perceive(frame.rgb, segmenter_for(self))
        if not res.ok or not res.instances:
            return False, 0.0
        T_base_tcp = pose_to_T(self.cell.robot.tcp_pose())
        T_tcp_cam = np.linalg.inv(T_base_tcp) @ frame.T_base_cam
        p_cam = np.linalg.inv(T_tcp_cam) @ np.r_[tip_g, 1.0]
        if p_cam[2] <= 0:
            return False, 0.0
        expect_px = (frame.K @ (p_cam[:3] / p_cam[2]))[:2]
        expect_radius = frame.K[0, 0] * 0.5 * (diameter_m or 0.002) / p_cam[2]  # at the fingers' depth
        candidates = range(len(res.instances))
        if colour is not None:
            idx = pick_by_colour(res.instances, frame.rgb, colour, 0.2)
            candidates = [] if idx is None else [idx]
        for i in candidates:
            inst = res.instances[i]
            near = float(np.min(np.linalg.norm(inst.points - expect_px, axis=1)))
            if near <= self.params.relook_tolerance_px and inst.radius_px >= 0.5 * expect_radius:
                return True, float(inst.radius_px)
        return False, float(max(i.radius_px for i in res.instances))
