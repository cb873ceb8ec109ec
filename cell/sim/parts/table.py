"""The table (top surface at z = 0 of the base frame), its look, and the lights."""

from __future__ import annotations

from cell.sim.parts import Fragment, vec
from cell.sim.randomize import Lighting, TableLook

#: Collision bits: 1 cable, 2 static world (table, blocks), 4 fingers (see cell.sim.scene).
TABLE_CONTYPE, TABLE_CONAFFINITY = 2, 1


def table(look: TableLook, center=(0.3, 0.0), half=(0.7, 0.7)) -> Fragment:
    f = Fragment()
    if look.texture == "flat":
        f.asset.append(f'<material name="table_mat" rgba="{vec(look.rgb1)} 1" specular="0.1" shininess="0.1"/>')
    else:
        f.asset.append(f'<texture name="table_tex" type="2d" builtin="{look.texture}" rgb1="{vec(look.rgb1)}" '
                       f'rgb2="{vec(look.rgb2)}" width="256" height="256"/>')
        f.asset.append('<material name="table_mat" texture="table_tex" texrepeat="8 8" specular="0.1" shininess="0.1"/>')
    # A plane collides cheaper with the 1D flex than a box does; the box below it is only for looks.
    f.worldbody.append(f'<geom name="table_top" type="plane" pos="{vec(center)} 0" size="{vec(half)} 0.01" '
                       f'material="table_mat" contype="{TABLE_CONTYPE}" conaffinity="{TABLE_CONAFFINITY}" '
                       f'condim="3" friction="0.6" solref="0.004 1" solimp="0.99 0.9999 0.0005"/>')
    f.worldbody.append(f'<geom name="table_body" type="box" pos="{vec(center)} -0.021" size="{vec(half)} 0.02" '
                       f'material="table_mat" contype="0" conaffinity="0"/>')
    return f


def backdrop(y=-0.45, x_range=(0.05, 0.6), height=0.35, rgb=(0.55, 0.56, 0.58)) -> Fragment:
    """A matte panel behind the correction area, so the side camera sees the tip against a plain background."""
    f = Fragment()
    cx, hx = (x_range[0] + x_range[1]) / 2, (x_range[1] - x_range[0]) / 2
    f.worldbody.append(f'<geom name="backdrop" type="box" pos="{cx:.4f} {y:.4f} {height / 2:.4f}" '
                       f'size="{hx:.4f} 0.005 {height / 2:.4f}" rgba="{vec(rgb)} 1" '
                       'contype="0" conaffinity="0"/>')
    return f


def lights(lighting: Lighting, key_pos=(0.35, -0.1, 1.4)) -> Fragment:
    f = Fragment()
    i = lighting.intensity
    x, y, z = key_pos[0] + lighting.offset[0], key_pos[1] + lighting.offset[1], key_pos[2]
    f.worldbody.append(f'<light name="key_light" pos="{vec((x, y, z))}" dir="0 0 -1" directional="false" '
                       f'diffuse="{vec((i, i, i))}" specular="0.1 0.1 0.1" castshadow="true" cutoff="70"/>')
    f.worldbody.append(f'<light name="fill_light" pos="-0.4 0.6 1.0" dir="0.5 -0.5 -0.7" diffuse="{vec((0.3 * i,) * 3)}" '
                       'specular="0 0 0" castshadow="false"/>')
    return f
