"""A cable (wire) as a MuJoCo 1D flexcomp, clamped at one end in the warehouse holder, tip free.

The rest shape is the initial vertex layout: a planar curve on the table starting at the warehouse frame's
origin along its x axis, with a constant curvature and a bend spread over the last `tip_bend_length`
(a plastic tip bend: 1D flex has no yield, so the bend is part of the rest shape; notes/mujoco_cable.md).
The first two vertices are pinned (the clamp). Vertex bodies are named ``{name}_{i}`` by MuJoCo.
"""

from __future__ import annotations

import numpy as np

from cell.sim.parts import Fragment, vec, quat_wxyz
from cell.sim.settings import CableSettings

CONTACT = 'solref="0.004 1" solimp="0.99 0.9999 0.0005"'


def rest_shape(c: CableSettings, T_base_wh: np.ndarray) -> np.ndarray:
    """(N, 3) vertex positions in the base frame, clamp → tip."""
    n = c.vertices
    seg = c.length / (n - 1)
    bend_segments = max(1, int(round(c.tip_bend_length / seg)))
    heading = 0.0
    pts = [np.zeros(2)]
    for i in range(n - 1):
        if i > 0:
            heading += c.curvature * seg
        if i >= n - 1 - bend_segments:
            heading += np.radians(c.tip_bend_deg) / bend_segments
        pts.append(pts[-1] + seg * np.array([np.cos(heading), np.sin(heading)]))
    local = np.column_stack([np.asarray(pts), np.full(n, c.diameter / 2 + 1e-4)])
    return local @ T_base_wh[:3, :3].T + T_base_wh[:3, 3]


def cable(name: str, c: CableSettings, points: np.ndarray) -> Fragment:
    f = Fragment()
    n = len(points)
    mass = c.linear_density * (c.diameter / 0.002) ** 2 * c.length
    elements = " ".join(f"{i} {i + 1}" for i in range(n - 1))
    f.worldbody.append(
        f'<flexcomp name="{name}" type="direct" dim="1" point="{vec(points)}" element="{elements}" '
        f'radius="{c.diameter / 2:.9g}" mass="{mass:.9g}" rgba="{vec(c.rgb)} 1">\n'
        '  <pin id="0 1"/>\n'
        '  <edge equality="true" solref="0.004 1" solimp="0.99 0.999 0.001"/>\n'
        f'  <elasticity young="{c.young:.6g}" poisson="0.3"/>\n'
        f'  <contact condim="3" friction="{c.friction}" {CONTACT} contype="1" conaffinity="3" selfcollide="none"/>\n'
        "</flexcomp>")
    # the holder that clamps the first vertices (drawn only: it must not fight the pinned vertices)
    d = max(c.diameter, 0.002)
    f.worldbody.append(f'<geom name="{name}_holder" type="box" pos="{vec(points[0] - [0, 0, points[0][2] - 0.006])}" '
                       f'size="{0.012:.4f} {0.012:.4f} 0.006" rgba="0.35 0.35 0.38 1" contype="0" conaffinity="0"/>'
                       if d < 0.012 else "")
    return f


def connector(name: str, cable_name: str, points: np.ndarray, size, mass: float, rgba) -> Fragment:
    """A rigid connector housing on the cable's free end, held by two `connect` equalities to the last two
    vertex bodies (position and direction exact; roll about the cable axis is left to contacts)."""
    f = Fragment()
    tip, prev = points[-1], points[-2]
    x = (tip - prev) / np.linalg.norm(tip - prev)
    z = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    R = np.column_stack([x, y, z])
    L, W, H = size
    # the housing rests on the table, the cable entering its back face low (anchors are fixed at compile time)
    centre = tip + x * (L / 2)
    centre[2] = H / 2 + 1e-4
    # inertia raised to 3e-7 kg·m² (notes: the real inertia of a 2 g housing is unstable at dt 2 ms)
    f.worldbody.append(
        f'<body name="{name}" pos="{vec(centre)}" quat="{vec(quat_wxyz(R))}">\n'
        f'  <freejoint name="{name}_free"/>\n'
        f'  <inertial pos="0 0 0" mass="{mass:.6g}" diaginertia="3e-7 3e-7 3e-7"/>\n'
        f'  <geom name="{name}_housing" type="box" size="{vec(np.asarray(size) / 2)}" rgba="{vec(rgba)}" '
        f'contype="8" conaffinity="6" condim="4" friction="1 0.005 0.0001" {CONTACT}/>\n'
        f'  <site name="{name}_mouth" pos="{L / 2:.6g} 0 0" size="0.001"/>\n'
        "</body>")
    n = len(points)
    f.equality.append(f'<connect name="{name}_c0" body1="{cable_name}_{n - 1}" body2="{name}" anchor="0 0 0" '
                      'solref="0.004 1"/>')
    f.equality.append(f'<connect name="{name}_c1" body1="{cable_name}_{n - 2}" body2="{name}" anchor="0 0 0" '
                      'solref="0.004 1"/>')
    return f
