"""A terminal block with a square hole and a clamping screw reaching into it (seed 001's component).

Built in the hole frame (the cell frame ``hole_<name>``): origin at the centre of the hole's entry, z along
the insertion axis into the block, x up. The hole is the channel between four walls, closed at the back;
the screw comes down from the top at ``screw_depth`` and reaches ``screw_intrusion`` into the hole, so a tip
that enters high or tilted catches on the rim or the screw. Walls and screw are stiff contacts (soft ones let
the tip tunnel into the hole — a false success, notes/mujoco_cable.md).
"""

from __future__ import annotations

import numpy as np

from cell.errors import ConfigError
from cell.sim.parts import Fragment, quat_wxyz, vec
from cell.sim.settings import TerminalSettings

CONTACT = 'contype="2" conaffinity="5" condim="3" friction="0.4" solref="0.004 1" solimp="0.99 0.9999 0.0005"'


def body_name(name: str) -> str:
    return f"{name}_block"


def terminal(name: str, t: TerminalSettings, T_base_hole: np.ndarray, frame_key: str) -> Fragment:
    x_up = T_base_hole[:3, 0]
    if x_up[2] < 0.99:
        raise ConfigError(f"{frame_key}: the hole frame's x axis must point up (it is {np.round(x_up, 3).tolist()}); "
                          "z is the insertion axis, horizontal")
    height = float(T_base_hole[2, 3])  # hole centre above the table top (z = 0)
    hs, w, D = t.hole_size / 2, t.wall, t.hole_depth
    if height < hs + 0.001:
        raise ConfigError(f"{frame_key}: the hole centre is {height:.4f} m above the table; it must be above "
                          f"{hs + 0.001:.4f} m")
    top = hs + w

    def box(geom: str, x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> str:
        c = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
        s = ((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2)
        return f'<geom name="{name}_{geom}" type="box" pos="{vec(c)}" size="{vec(s)}" material="{name}_mat" {CONTACT}/>'

    f = Fragment()
    f.asset.append(f'<material name="{name}_mat" rgba="{vec(t.rgb)} 1" specular="0.3"/>')
    f.asset.append(f'<material name="{name}_metal" rgba="0.75 0.75 0.72 1" specular="0.8" shininess="0.8"/>')
    parts = [
        box("bottom", -height, -hs, -top, top, 0.0, D + w),
        box("top", hs, top, -top, top, 0.0, D + w),
        box("left", -hs, hs, hs, top, 0.0, D + w),
        box("right", -hs, hs, -top, -hs, 0.0, D + w),
        box("back", -hs, hs, -hs, hs, D, D + w),
        f'<geom name="{name}_screw" type="cylinder" fromto="{vec((hs - t.screw_intrusion, 0, t.screw_depth))} '
        f'{vec((top + 0.002, 0, t.screw_depth))}" size="{t.screw_radius:.6g}" material="{name}_metal" {CONTACT}/>',
        f'<geom name="{name}_screw_head" type="cylinder" fromto="{vec((top, 0, t.screw_depth))} '
        f'{vec((top + 0.003, 0, t.screw_depth))}" size="{min(0.0035, w / 2 + 0.002):.6g}" material="{name}_metal" '
        'contype="0" conaffinity="0"/>',
        f'<site name="{name}_entry" pos="0 0 0" size="0.0008" rgba="0 1 0 0"/>',
    ]
    f.worldbody.append(f'<body name="{body_name(name)}" pos="{vec(T_base_hole[:3, 3])}" '
                       f'quat="{vec(quat_wxyz(T_base_hole[:3, :3]))}">\n  ' + "\n  ".join(parts) + "\n</body>")
    return f
