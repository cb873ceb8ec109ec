"""A Hand-E-like two-finger parallel gripper: a free body welded to a mocap target.

The hand body's frame is the TCP: z points out between the fingertips, the fingers open along ±y, and a
grasped cable lies along x. The hand is a free body held by a weld to the mocap body ``gripper_target``
(the commanded pose): fingers on the mocap body itself would squeeze the cable but, having no velocity,
produce no friction (notes/mujoco_cable.md). Gravity compensation keeps the weld from sagging.
Grip force: one position actuator on the left finger (the right one is coupled by a joint equality) whose
force range is set to twice the commanded force at run time (the coupled pair shares it), so blocked fingers
squeeze the object with exactly that force, as Hand-E's grip force is specified.
"""

from __future__ import annotations

import numpy as np

from cell.sim.parts import Fragment, quat_wxyz, vec

PREFIX = "gripper_"
KP = 1000.0  # N/m of the finger position actuator
FLANGE_DEPTH = 0.15  # m from the flange to the TCP, as the default tcp_offset
FINGER_GEOMS = (PREFIX + "pad_l", PREFIX + "pad_r")
#: Geoms whose contacts the wrist feels (fingers, palm, coupling).
HAND_GEOMS = (*FINGER_GEOMS, PREFIX + "palm", PREFIX + "coupling")
#: The palm and coupling hit the table and the blocks (not the wire: it only meets the fingers).
BODY = 'contype="4" conaffinity="2" condim="3" solref="0.004 1" solimp="0.99 0.9999 0.0005"'
PAD = "condim=\"4\" friction=\"1 0.005 0.0001\" solref=\"0.004 1\" solimp=\"0.99 0.9999 0.0005\""


def gripper(T_base_tcp: np.ndarray, max_width: float, children: list[str] | None = None) -> Fragment:
    """The gripper at TCP pose ``T_base_tcp``; ``children`` are extra MJCF elements of the hand (a camera)."""
    f = Fragment()
    pos, quat = vec(T_base_tcp[:3, 3]), vec(quat_wxyz(T_base_tcp[:3, :3]))
    half = max_width / 2
    f.worldbody.append(f'<body name="{PREFIX}target" mocap="true" pos="{pos}" quat="{quat}"/>')
    finger = ('<geom name="{name}" type="box" size="0.005 0.002 0.0215" pos="0 {y} -0.0185" mass="0.02" '
              f'rgba="0.55 0.56 0.58 1" contype="4" conaffinity="1" {PAD}/>')
    body = [
        f'<body name="{PREFIX}hand" pos="{pos}" quat="{quat}" gravcomp="1">',
        '  <freejoint name="gripper_free"/>',
        f'  <geom name="{PREFIX}palm" type="box" size="0.03 0.045 0.035" pos="0 0 -0.075" mass="0.5" '
        f'rgba="0.12 0.12 0.14 1" {BODY}/>',
        f'  <geom name="{PREFIX}coupling" type="cylinder" size="0.032 0.02" pos="0 0 -0.13" mass="0.2" '
        f'rgba="0.6 0.6 0.62 1" {BODY}/>',
        f'  <site name="{PREFIX}tcp" pos="0 0 0" size="0.002" rgba="1 0 0 0"/>',
        f'  <body name="{PREFIX}finger_l" gravcomp="1">',
        f'    <joint name="{PREFIX}jl" type="slide" axis="0 1 0" range="0 {half:.6f}" damping="1" armature="0.01"/>',
        "    " + finger.format(name=FINGER_GEOMS[0], y="0.002"),
        "  </body>",
        f'  <body name="{PREFIX}finger_r" gravcomp="1">',
        f'    <joint name="{PREFIX}jr" type="slide" axis="0 -1 0" range="0 {half:.6f}" damping="1" armature="0.01"/>',
        "    " + finger.format(name=FINGER_GEOMS[1], y="-0.002"),
        "  </body>",
        *("  " + c for c in (children or [])),
        "</body>",
    ]
    f.worldbody.append("\n".join(body))
    f.equality.append(f'<weld name="{PREFIX}weld" body1="{PREFIX}target" body2="{PREFIX}hand" solref="0.005 1"/>')
    f.equality.append(f'<joint name="{PREFIX}couple" joint1="{PREFIX}jr" joint2="{PREFIX}jl" polycoef="0 1 0 0 0" solref="0.004 1" solimp="0.99 0.9999 0.0005"/>')
    f.actuator.append(f'<position name="{PREFIX}act" joint="{PREFIX}jl" kp="{KP}" kv="2" forcelimited="true" '
                      f'forcerange="-20 20" ctrlrange="-0.05 {half + 0.01:.6f}"/>')
    return f
