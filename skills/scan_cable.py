"""`scan_cable`: the 3D shape of the target wire from several gripper-camera views (seed 001 §IV).

The eye-in-hand camera takes ``views`` images along a baseline over the warehouse (a normal stereo setup: the
TCP moves along its y axis, across a wire that lies along x); each image is segmented and its cable instances
turned into 2D splines (`perception.dlo`); the target cable's splines are triangulated point-wise (eqs. 2–3)
and a 3D B-spline fitted (eq. 4, `perception.triangulate.triangulate_cable`). The result, ordered from the
clamped end to the free tip, goes on the blackboard under `skills.keys.CABLE` as a `skills._dlo.CableModel`.
"""

from __future__ import annotations

import time
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cell.errors import ConfigError
from cell.geometry import pose_to_T, T_to_pose
from perception.dlo import centre_on_image, trim_at_frame
from perception.triangulate import View, cable_diameter_m, match_views, project_points, triangulate_cable
from skills import keys
from skills._dlo import (CableModel, blackboard, instance_colour, orient_to_tip, perceive, pick_by_colour,
                         segmenter_for)
from skills.base import Skill
from skills.registry import register


@register("scan_cable")
class ScanCable(Skill):
    """Find the target wire in the warehouse and estimate its 3D shape from several gripper-camera views.

    The target is chosen by ``rule``: ``colour`` (the longest instance whose colour is nearest ``colour``),
    ``nearest`` (the instance with an endpoint nearest to where ``expected_tip``, base-frame metres, projects) or
    ``agreed`` (where neither is known: of each view's four longest instances, the ones that all views show as
    one 3D curve, `perception.triangulate.match_views` — a wire among clutter and edges that no second view
    sees in the same place; of two wires, either; a view whose segmentation missed the wire that two others
    agree on takes it off its photo).
    Each view's cable is re-centred on the photo (``centre_on_image``) and cut by ``frame_trim_px`` where it ends
    at the image frame (there the view stops, not the wire) before the views are triangulated.
    A shape shorter than ``min_length_m``, higher than ``max_height_m`` above the anchor frame (the table) or
    lower than ``max_depth_m`` below it is not believed.
    Measures the views that saw it (``views_found``; ``views_on_photo`` of them only on the photo, rule agreed),
    the visible length (``length_m``), the tip position and
    direction (base frame), the median triangulation residual (``residual_mm``), the wire's diameter from its
    width in the views and their depth (``diameter_mm``, `perception.triangulate.cable_diameter_m`) and the
    perception time (``perception_ms``). Fails with ``cable_not_found`` when fewer than two views see a matching cable and with
    ``shape_not_found`` when the views do not triangulate into one consistent, plausible shape.
    """

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

        pose: str = Field("above_warehouse", description="named pose the views are centred on")
        camera: str = Field("gripper", description="the eye-in-hand camera")
        views: int = Field(5, ge=2, le=15, description="number of images")
        baseline: float = Field(0.04, gt=0, le=0.3, description="span of the views along the TCP y axis, m")
        rule: Literal["colour", "nearest", "agreed"] = Field("colour", description="how the target cable is chosen")
        colour: tuple[float, float, float] = Field((0.85, 0.12, 0.08), description="target RGB (0–1), rule colour")
        max_colour_distance: float = Field(0.15, gt=0, description="chromaticity distance accepted as the colour")
        expected_tip: tuple[float, float, float] | None = Field(None, description="base-frame point, rule nearest")
        anchor_frame: str = Field("warehouse", description="frame at the clamped end: the tip is the far end")
        method: Literal["classical", "learned"] | None = Field(
            None, description="segmentation method; default: the cell config's perception.segmenter")
        speed: float = Field(0.25, gt=0, description="TCP speed between views, m/s")
        settle_s: float = Field(0.1, ge=0, description="cell seconds to wait before each image")
        min_length_m: float = Field(0.05, gt=0, description="a shorter 3D shape is not believed, m")
        max_height_m: float = Field(0.05, gt=0, description="the wire lies at most this high above the anchor, m")
        max_depth_m: float = Field(0.05, gt=0, description="the wire lies at most this far below the anchor, m")
        max_fit_m: float = Field(0.005, gt=0, description="the eq. 4 spline may depart this far (RMS) from its "
                                                           "triangulated samples, m")
        centre_on_image: bool = Field(True, description="re-centre each view's cable on the photo, to a fraction "
                                                        "of a pixel, before triangulating (perception.dlo."
                                                        "centre_on_image)")
        frame_trim_px: float = Field(8.0, ge=0, description="px cut off a view's cable where it ends at the image "
                                                            "frame, before triangulating (perception.dlo."
                                                            "trim_at_frame; 0 keeps them)")

    causes = ("cable_not_found", "shape_not_found")

    def __init__(self, params=None, name=None):
        super().__init__(params, name)
        self.bb = blackboard(self, write=(keys.CABLE,))

    def run(self):
        p = self.params
        try:
            camera = self.cell.camera(p.camera)
            centre = pose_to_T(self.cell.pose(p.pose))
        except ConfigError as e:
            self.fail("cable_not_found", str(e))
        try:
            anchor = self.cell.frame(p.anchor_frame)[:3, 3]
        except ConfigError:
            anchor = None
        # Per view: its candidates (one, but for rule agreed; none where it saw no target), photo and camera.
        options: list[list[View]] = []
        photos, cameras = [], []
        colours: dict[int, tuple] = {}  # each candidate's colour on its photo, by id of its View
        t_perception = 0.0
        first_image = None
        for i, off in enumerate(np.linspace(-p.baseline / 2, p.baseline / 2, p.views)):
            T = centre.copy()
            T[:3, 3] = centre[:3, 3] + off * centre[:3, 1]
            self.feedback(f"view {i + 1}/{p.views}")
            yield from self.move_and_wait(T_to_pose(T), p.speed, 1.0)
            yield from self.wait_seconds(p.settle_s)
            frame = camera.grab()
            t0 = time.perf_counter()
            res = perceive(frame.rgb, segmenter_for(self))
            t_perception += time.perf_counter() - t0
            if first_image is None:
                first_image = (frame, res)
            found = res.instances if res.ok else []
            if p.rule == "agreed":  # the cable is chosen across the views, below
                found = sorted(found, key=lambda c: -c.length_px)[:4]
            elif found:
                idx = self._choose(found, frame)
                found = [] if idx is None else [found[idx]]
            cands = []
            for inst in found:
                if p.centre_on_image:
                    inst = centre_on_image(inst, frame.rgb)
                inst = trim_at_frame(inst, frame.rgb.shape, p.frame_trim_px)
                cands.append(View(instance=inst, K=frame.K, T_base_cam=frame.T_base_cam, dist=frame.dist))
                colours[id(cands[-1])] = instance_colour(inst, frame.rgb)
            options.append(cands)
            photos.append(frame.rgb)
            cameras.append((frame.K, frame.T_base_cam))
        # Rule agreed: a view with no candidate may still show the wire the others agree on, on its photo.
        views = (match_views(options, photos=photos, cameras=cameras) if p.rule == "agreed"
                 else [o[0] for o in options if o])
        self._save_overlay(first_image, views[:1])
        # views_on_photo: of those, the ones whose segmentation missed the wire and whose photo showed it where the
        # others put it (rule agreed, `match_views`; they hold no candidate of this skill's)
        self.measure(views_found=len(views), views_on_photo=sum(id(v) not in colours for v in views),
                     perception_ms=round(1000 * t_perception, 1))
        if len(views) < 2:
            why = first_image[1].reason if first_image and not first_image[1].ok else "no matching cable"
            self.fail("cable_not_found", f"{len(views)} of {p.views} views saw the target cable ({why})")
        # The stored wire runs out of the warehouse views, so the matched samples have gaps the eq. 4 spline
        # bridges: its fit check is looser here than triangulate_cable's default (2 mm); the reprojection check
        # into every view still guards the result.
        shape = triangulate_cable(views, max_fit_m=p.max_fit_m)
        if not shape.ok:
            self.fail("shape_not_found", shape.reason or "triangulation failed")
        points = orient_to_tip(shape.evaluate(300), anchor)
        diameter = cable_diameter_m(views, points)
        # The colour of the views that hold an instance (a view match_views confirmed on its photo holds none).
        colour = tuple(np.median([colours[id(v)] for v in views if id(v) in colours], axis=0).tolist())
        model = CableModel(points=points, shape=shape, colour=colour, diameter_m=diameter)
        z = points[:, 2] - (anchor[2] if anchor is not None else 0.0)
        height, depth = float(np.max(z)), float(np.max(-z))
        self.measure(length_m=model.length_m, max_height_m=height, max_depth_m=depth)
        if model.length_m < p.min_length_m or height > p.max_height_m or depth > p.max_depth_m:
            # near-parallel rays (too short a baseline) put the wire anywhere along them, and so do views whose
            # baseline runs along the wire (every point matches anywhere along it)
            self.fail("shape_not_found", f"implausible 3D shape: {model.length_m * 1000:.0f} mm long, at "
                                         f"{-depth * 1000:+.0f} to {height * 1000:+.0f} mm in height from the "
                                         f"{p.anchor_frame if anchor is not None else 'base frame'} (allowed {-p.max_depth_m * 1000:+.0f} to "
                                         f"{p.max_height_m * 1000:+.0f} mm; baseline too short, or along the wire?)")
        d = model.tip_direction()
        self.measure(length_m=model.length_m, tip=model.tip, tip_direction=d,
                     residual_mm=float(np.median(shape.residual_m)) * 1000,
                     diameter_mm=None if diameter is None else round(diameter * 1000, 3))
        self.bb.set(keys.CABLE, model)

    def _choose(self, instances, frame) -> int | None:
        p = self.params
        if p.rule == "colour":
            return pick_by_colour(instances, frame.rgb, p.colour, p.max_colour_distance)
        if p.expected_tip is None:
            return max(range(len(instances)), key=lambda i: instances[i].length_px)
        px = project_points(np.array([p.expected_tip]), frame.K, frame.T_base_cam)[0]
        dists = [float(np.min(np.linalg.norm(inst.endpoints - px, axis=1))) for inst in instances]
        return int(np.argmin(dists))

    def _save_overlay(self, first, chosen: list[View]) -> None:
        if first is None:
            return
        frame, res = first
        img = frame.rgb.copy()
        for inst in res.instances if res.ok else []:
            cv2.polylines(img, [np.rint(inst.points).astype(np.int32)], False, (255, 255, 0), 1)
        for v in chosen:
            cv2.polylines(img, [np.rint(v.instance.points).astype(np.int32)], False, (0, 255, 0), 2)
        self.save_image("overlay", "scan.png", img)

    def halt(self) -> None:
        self.cell.robot.stop_l()
