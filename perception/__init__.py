"""Perception: pure functions from arrays to result dataclasses (no devices, no global state, models passed in).

segment.py (cable masks, learned + classical), dlo.py (instances → B-splines, crossings resolved),
triangulate.py (multi-view 3D shape, seed 001 eqs. 2–4), tip.py (tip pose and corrections, seed 001 §V),
annotate.py (overlays), types.py (results); _skeleton_graph.py (with its compiled loops, _kernels.py),
_path_joins.py and _photo_sampling.py are steps of dlo.py's instance stage, its own (perception.dlo is their
interface). A failure is a result with ok=False and a reason, never an exception.
"""
