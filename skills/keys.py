"""Blackboard key names shared between skills (one place, so sub-trees do not collide by accident)."""

CABLE = "/cable"              # perception result of scan_cable: the chosen cable's 3D shape (perception types)
GRASP = "/grasp"              # what grasp did: grasp point, approach pose, distance from the tip
TIP_CORRECTION = "/tip_correction"  # correct_tip's offsets (dx, dy, dz, alpha, beta)
LAST_FRAME = "/last_frame"    # newest captured Frame per camera name: dict[str, Frame]
