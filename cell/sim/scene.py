"""Compose the simulated cell's MJCF document from its parts (one place that assembles the task).

World frame = robot base frame (the arm itself is not drawn: its reach and joint limits are checked with
UR5e kinematics). The table top is z = 0. Collision bits: 1 cable, 2 static world (table, terminal blocks),
4 fingers, 8 connector housings — fingers never touch the table (notes/mujoco_cable.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cell.geometry import make_T, pose_to_T
from cell.sim.parts import Fragment, cable as cable_part, cameras, gripper, table, terminal
from cell.sim.randomize import SceneSample
from cell.sim.settings import SimCameraOptions

SECURE_VERTICES = 6  # tip vertices that `secure` may clamp


@dataclass
class SceneInfo:
    """Names and layout the world needs to read the scene back."""

    cables: list[str]
    rest_shapes: dict[str, np.ndarray]
    terminals: list[str]
    cameras: dict[str, SimCameraOptions]
    connectors: dict[str, str] = field(default_factory=dict)  # cable → connector body
    secure_eqs: dict[tuple[str, str], list[str]] = field(default_factory=dict)  # (terminal, cable) → eq names


def build_mjcf(sample: SceneSample, frames: dict[str, np.ndarray], T_base_tcp0: np.ndarray, gripper_width: float,
               camera_opts: dict[str, SimCameraOptions]) -> tuple[str, SceneInfo]:
    """The MJCF text and its SceneInfo.

    Args:
        sample: resolved (sampled) settings.
        frames: named cell frames (4×4, base frame): ``warehouse``, ``hole_<terminal>`` and the fixed cameras'.
        T_base_tcp0: where the gripper starts.
        gripper_width: the gripper's stroke (m).
        camera_opts: the cell's sim cameras.
    """
    s = sample.settings
    parts: list[Fragment] = [table.table(sample.table), table.backdrop(), table.lights(sample.lighting)]

    hand_children = []
    for name, opt in camera_opts.items():
        if opt.T_tcp_cam is not None:
            hand_children.append(cameras.camera_xml(name, pose_to_T(opt.T_tcp_cam), opt.fovy))
        else:
            T = frames[opt.frame]
            parts.append(Fragment(worldbody=[cameras.camera_xml(name, T, opt.fovy)]))
    parts.append(gripper.gripper(T_base_tcp0, gripper_width, hand_children))

    info = SceneInfo(cables=[], rest_shapes={}, terminals=list(s.terminals), cameras=camera_opts)
    for i, cs in enumerate(sample.cables):
        name = f"cable{i}"
        T_wh = frames["warehouse"] @ make_T(t=(0.0, i * s.cable_spacing, 0.0))  # clamps side by side
        points = cable_part.rest_shape(cs, T_wh)
        parts.append(cable_part.cable(name, cs, points))
        info.cables.append(name)
        info.rest_shapes[name] = points
        if cs.connector is not None:
            c = cs.connector
            parts.append(cable_part.connector(f"connector{i}", name, points, c.size, c.mass, c.rgba))
            info.connectors[name] = f"connector{i}"

    for tname, t in s.terminals.items():
        parts.append(terminal.terminal(tname, t, frames[f"hole_{tname}"], f"frames.hole_{tname}"))
        # constraint forces scale with the tiny mass of a flex vertex: only an impedance near 1 makes the
        # screw clamp stiff (≈1e5 N/m) instead of a soft spring of ~100 N/m
        for name in info.cables:
            n = len(info.rest_shapes[name])
            eqs = []
            for k in range(SECURE_VERTICES):
                eq = f"secure_{tname}_{name}_{k}"
                eqs.append(eq)
                parts.append(Fragment(equality=[
                    f'<connect name="{eq}" body1="{name}_{n - 1 - k}" body2="{terminal.body_name(tname)}" '
                    'anchor="0 0 0" active="false" solref="0.004 1" solimp="0.9999 0.9999 0.001"/>']))
            info.secure_eqs[(tname, name)] = eqs

    off_w = max([o.width for o in camera_opts.values()] + [640])
    off_h = max([o.height for o in camera_opts.values()] + [480])
    r = s.render
    head = r.headlight
    sections = {k: [x for p in parts for x in getattr(p, k) if x] for k in
                ("asset", "worldbody", "equality", "actuator", "sensor")}
    xml = f"""<mujoco model="harnesscell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{s.timestep}" integrator="discrete" solver="Newton" cone="elliptic" impratio="100"/>
  <statistic extent="1" center="0.3 0 0.2"/>
  <visual>
    <global offwidth="{off_w}" offheight="{off_h}"/>
    <quality shadowsize="{2048 if r.shadows else 0}" offsamples="{r.offsamples}"/>
    <headlight diffuse="{head} {head} {head}" ambient="0.25 0.25 0.25" specular="0 0 0"/>
    <map znear="0.005" zfar="6"/>
  </visual>
  <asset>
    {chr(10).join('    ' + a for a in sections['asset'])}
  </asset>
  <worldbody>
{chr(10).join(sections['worldbody'])}
  </worldbody>
  <equality>
{chr(10).join(sections['equality'])}
  </equality>
  <actuator>
{chr(10).join(sections['actuator'])}
  </actuator>
</mujoco>
"""
    return xml, info
