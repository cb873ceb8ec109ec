"""`correct_tip`: measure the grasped wire's tip in the gripper frame with two cameras (seed 001 §V).

At the correction pose the gripper camera looks along z_g at the wire sticking out of the fingers: its tip
(the endpoint with the minimum image row) gives the offsets dx, dy and the in-plane angle α (Fig. 5); the
fixed side camera looks across the wire: its tip (the minimum column) gives dz and the angle β (Fig. 6).

Each camera alone needs a depth: the gripper camera's pixel is cut with the plane z_g = dz, the side camera's
with the plane y_g = dy (the paper assumes dz = 0 and scales the side image by the grasped length; here the
side camera's pose from the cell config is used, and the two estimates are alternated a few times so that
each camera supplies the other's depth). The tip direction t_g combines the gripper camera's x–y slope with
the side camera's x–z slope; α and β are the angles of eq. 6, R_z(α) R_y(β) t_g = x_g.

What `insert` then uses (`skills.keys.TIP_CORRECTION`): the tip position (with ``position``; otherwise the
nominal tip, ``distance_from_tip`` straight ahead along x_g) and the tip direction (with ``orientation``;
otherwise x_g). The measured values are recorded either way, so a run without correction still shows what
the correction would have been (a tip it cannot see then fails nothing: the nominal tip is used).
"""

from __future__ import annotations

import time
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cell.errors import ConfigError
from cell.geometry import pose_to_T
from perception.triangulate import project_points
from skills import keys
from skills._dlo import (TipInGripper, bb_get, blackboard, correction_angles, image_tip, perceive,
                         pixel_ray, ray_plane, segmenter_for, to_gripper)
from skills.base import Skill
from skills.registry import register


@register("correct_tip")
class CorrectTip(Skill):
    """Move the grasped wire in front of the side camera and measure its tip offset (dx, dy, dz) and angles (α, β).

    ``position`` / ``orientation`` switch which part of the correction `insert` applies. Measures dx, dy, dz (m,
    gripper frame), ``alpha_deg``, ``beta_deg``, the tip in the base frame (``tip_base``, ``direction_base``),
    the disagreement of the two cameras along x_g (``x_disagreement_mm``) and the perception time. Fails with
    ``no_grasp`` (nothing grasped before) or ``tip_not_found`` (a camera does not see the wire's tip).
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        pose: str = Field("correction", description="named pose of the correction area")
        position: bool = Field(True, description="apply the position correction (dx, dy, dz)")
        orientation: bool = Field(True, description="apply the orientation correction (α, β)")
        gripper_camera: str = Field("gripper", description="eye-in-hand camera (dx, dy, α)")
        side_camera: str = Field("side", description="fixed camera of the correction area (dz, β)")
        speed: float = Field(0.25, gt=0, description="TCP speed to the correction pose, m/s")
        settle_s: float = Field(0.4, ge=0, description="cell seconds for the hanging wire to calm down")
        tip_window_m: float = Field(0.006, gt=0, description="wire length the gripper camera fits the tip "
                                                             "direction over, m")
        side_window_m: float = Field(0.012, gt=0, description="the same for the side camera (coarser pixels), m")
        search_radius_m: float = Field(0.008, gt=0, description="tip searched this close to the grasp-time model, m")
        max_angle_deg: float = Field(35.0, gt=0, description="a larger α or β is taken as a misdetection")
        method: Literal["classical", "learned"] | None = Field(
            None, description="segmentation method; default: the cell config's perception.segmenter")

    causes = ("no_grasp", "tip_not_found")

    def __init__(self, params=None, name=None):
        super().__init__(params, name)
        self.bb = blackboard(self, read=(keys.GRASP,), write=(keys.TIP_CORRECTION,))

    def run(self):
        p = self.params
        grasp = bb_get(self.bb, keys.GRASP)
        if grasp is None:
            self.fail("no_grasp", "nothing grasped: run grasp before correct_tip")
        try:
            gcam, scam = self.cell.camera(p.gripper_camera), self.cell.camera(p.side_camera)
            target = self.cell.pose(p.pose)
        except ConfigError as e:
            self.fail("tip_not_found", str(e))
        self.feedback("moving to the correction area")
        yield from self.move_and_wait(target, p.speed, 1.0)
        yield from self.wait_seconds(p.settle_s)
        T_bg = pose_to_T(self.cell.robot.tcp_pose())
        fg, fs = gcam.grab(), scam.grab()
        t0 = time.perf_counter()
        tip_g, x_pair, found, why = self._measure_tip(T_bg, fg, fs, grasp)
        perception_ms = 1000 * (time.perf_counter() - t0)
        self._save(fg, fs, found)
        nominal = TipInGripper(position=np.array([grasp["distance_from_tip"], 0.0, 0.0]),
                               direction=np.array([1.0, 0.0, 0.0]))
        self.measure(applied_position=p.position, applied_orientation=p.orientation,
                     perception_ms=round(perception_ms, 1), tip_found=tip_g is not None)
        if tip_g is None:
            if p.position or p.orientation:
                self.fail("tip_not_found", why)
            # nothing of the correction is applied: a tip not seen is only recorded
            self.bb.set(keys.TIP_CORRECTION, {"tip_g": nominal, "measured": None, "alpha": 0.0, "beta": 0.0,
                                              "position": False, "orientation": False})
            self.feedback(f"tip not measured ({why}); the nominal tip is used")
            return
        alpha, beta = correction_angles(tip_g.direction)
        used = TipInGripper(position=tip_g.position if p.position else nominal.position,
                            direction=tip_g.direction if p.orientation else nominal.direction)
        dx, dy, dz = tip_g.position
        self.measure(dx=dx, dy=dy, dz=dz, alpha_deg=float(np.degrees(alpha)), beta_deg=float(np.degrees(beta)),
                     tip_g=tip_g.position, direction_g=tip_g.direction,
                     tip_base=(T_bg @ np.r_[tip_g.position, 1.0])[:3], direction_base=T_bg[:3, :3] @ tip_g.direction,
                     x_disagreement_mm=1000 * abs(x_pair[0] - x_pair[1]))
        self.bb.set(keys.TIP_CORRECTION, {"tip_g": used, "measured": tip_g, "alpha": alpha, "beta": beta,
                                          "position": p.position, "orientation": p.orientation})

    def _measure_tip(self, T_bg, fg, fs, grasp):
        """(TipInGripper, x pair, found tips per camera, None) or (None, None, found, why it failed)."""
        p = self.params
        found = {}
        for name, frame, toward, window in (("gripper", fg, (0.0, -1.0), p.tip_window_m),
                                            ("side", fs, (-1.0, 0.0), p.side_window_m)):
            res = perceive(frame.rgb, segmenter_for(self))
            if not res.ok or not res.instances:
                return None, None, found, f"{name} camera: {res.reason or 'no wire in view'}"
            # no colour filter here: where a finger occludes the wire, the tip's piece may be joined to the
            # finger's edge in one instance; being near the expected tip is what selects it
            px_per_m = self._px_per_m(frame, T_bg)
            # where the grasp-time model puts the tip, as a pixel of this camera — at the fingers' height: the
            # scan's depth is its weak direction (~5 mm per pixel of disparity over a 4 cm baseline at 28 cm)
            # and the short stick-out hangs level
            tip_g = np.array([grasp["tip_g"][0], grasp["tip_g"][1], 0.0])
            expected = project_points((T_bg @ np.r_[tip_g, 1.0])[None, :3], frame.K, frame.T_base_cam)[0]
            tip = image_tip(res.instances, toward, px_per_m * window, near_px=expected,
                            near_radius_px=p.search_radius_m * px_per_m, mask=res.mask)
            if tip is None:
                return None, None, found, f"{name} camera: no wire tip within {p.search_radius_m * 1000:g} mm " \
                                          "of where the grasp left it"
            found[name] = tip
        tip_g, x_pair = self._estimate(T_bg, fg, found["gripper"], fs, found["side"])
        if tip_g is None:
            return None, None, found, "the two cameras' tip rays do not meet the wire's plane"
        alpha, beta = correction_angles(tip_g.direction)
        if max(abs(alpha), abs(beta)) > np.radians(p.max_angle_deg):
            return None, None, found, (f"implausible tip direction (α {np.degrees(alpha):.0f}°, β "
                                       f"{np.degrees(beta):.0f}°): the tip was likely misdetected")
        return tip_g, x_pair, found, None

    @staticmethod
    def _px_per_m(frame, T_bg) -> float:
        """Image pixels per metre at the grasped wire (about where the TCP is)."""
        depth = float(np.linalg.norm(frame.T_base_cam[:3, 3] - T_bg[:3, 3]))
        return float(frame.K[0, 0]) / max(depth, 1e-3)

    def _estimate(self, T_bg, fg, tip_gc, fs, tip_sc, rounds: int = 4):
        """Alternate the two cameras: gripper pixel ∩ plane z_g = dz, side pixel ∩ plane y_g = dy.

        Returns (TipInGripper, (x_g by the gripper camera, x_g by the side camera)) or (None, None) when a ray
        misses its plane.
        """
        z_axis, y_axis = T_bg[:3, 2], T_bg[:3, 1]
        (pg, dg, _), (ps, ds, _) = tip_gc, tip_sc
        step_g, step_s = 20.0, 20.0
        dz, dy = 0.0, 0.0
        a = b = a2 = b2 = None
        for _ in range(rounds):
            plane_z = T_bg[:3, 3] + dz * z_axis
            a = ray_plane(*pixel_ray(pg, fg.K, fg.T_base_cam), plane_z, z_axis)
            a2 = ray_plane(*pixel_ray(pg + step_g * dg, fg.K, fg.T_base_cam), plane_z, z_axis)
            if a is None or a2 is None:
                return None, None
            dy = float(to_gripper(T_bg, a)[1])
            plane_y = T_bg[:3, 3] + dy * y_axis
            b = ray_plane(*pixel_ray(ps, fs.K, fs.T_base_cam), plane_y, y_axis)
            b2 = ray_plane(*pixel_ray(ps + step_s * ds, fs.K, fs.T_base_cam), plane_y, y_axis)
            if b is None or b2 is None:
                return None, None
            dz = float(to_gripper(T_bg, b)[2])
        ag, bg = to_gripper(T_bg, a), to_gripper(T_bg, b)
        u = to_gripper(T_bg, a2) - ag  # gripper camera: direction in the x–y plane
        v = to_gripper(T_bg, b2) - bg  # side camera: direction in the x–z plane
        if abs(u[0]) < 1e-9 or abs(v[0]) < 1e-9:
            return None, None
        t = np.array([1.0, u[1] / u[0], v[2] / v[0]]) * np.sign(u[0])
        t /= np.linalg.norm(t)
        # x_g is seen by both cameras: their mean (the gripper camera's view of the end cap is foreshortened)
        position = np.array([(ag[0] + bg[0]) / 2, ag[1], bg[2]])
        return TipInGripper(position=position, direction=t), (float(ag[0]), float(bg[0]))

    def _save(self, fg, fs, found) -> None:
        imgs = []
        for name, frame in (("gripper", fg), ("side", fs)):
            img = frame.rgb.copy()
            if name in found:
                pt, d, inst = found[name]
                cv2.polylines(img, [np.rint(inst.points).astype(np.int32)], False, (255, 255, 0), 1)
                a = tuple(int(v) for v in np.rint(pt))
                b = tuple(int(v) for v in np.rint(pt + 40 * d))
                cv2.circle(img, a, 5, (0, 255, 0), 1)
                cv2.arrowedLine(img, a, b, (0, 255, 0), 1, tipLength=0.3)
            imgs.append(img)
        h = min(i.shape[0] for i in imgs)
        self.save_image("overlay", "tip.png", np.concatenate([i[:h] for i in imgs], axis=1))

    def halt(self) -> None:
        self.cell.robot.stop_l()
