"""Benchmarks of DLO perception: accuracy on real photos and on renders with ground truth, and speed.

    .venv/bin/python bench/bench_perception.py                 # everything
    .venv/bin/python bench/bench_perception.py --part real     # real dev photos only (also: resolution, sim, …)

Parts:
- real: ../shared/data/cables_real_dev (60 real photos with per-cable masks and centrelines): mask IoU, instance
  count accuracy, instance F1, mean centreline error (perception.metrics defines them), for the learned and the
  classical segmenter, auto (perceive_dlo's choice between them per image), and for the ground-truth mask (the
  instance stage alone); where the count is lost (strays); the classical instances' centreline error as they
  are and centred on the photo. `--segmenters` picks the rows of every 2D part.
- resolution: the real photos resized to 160×120 … 1920×1440 and scored in the 640×480 frame: the same view at
  another resolution should give the same cables (and cost about the same).
- perturbed: the real photos darker, overexposed, under gamma, a colour cast, uneven light, noise and defocus.
- orientation: the real photos turned to portrait and mirrored, their annotation with them.
- sim: frames of the MuJoCo cell (held-out seeds) with ground-truth masks and the stretches of the wire each camera
  sees: the same figures; and the classical instances' radius against the wire's projected one.
- procedural: 60 held-out procedural scenes (textured, cluttered backgrounds; models.synth) at 640×480: the same,
  against each cable's visible stretches (`visible_parts`), and the instance stage alone on the exact masks.
- thick: cables wider than the segmenters are made for (procedural scenes of 20–40 px cables, the dev photos'
  centres enlarged ×3), with and without perceive_dlo's `cable_width_px`.
- shape3d: a cable (random smooth 3D curve, 2 mm thick) rendered by an exact pinhole model into 3–5 gripper-camera
  views at 0.25–0.35 m; RGB → segmentation → instance (→ centred on the photo) → `triangulate_cable`; RMS 3D
  error vs the true curve.
- tip: a grasped cable's stick-out rendered in the gripper camera (fixed depth) and the side camera (unknown
  scale): `select_tip` + both corrections of seed 001 §V; tip position error and direction error.
- scan: the scan_cable skill on randomised simulated cells (the cell's own segmenter and cameras): the 3D
  model's distance to the true centreline, its tip error, its tangent where grasp takes the wire and the
  wire's measured diameter, with the views centred on the photo (the skill's default) and without.
- speed: per 640×480 photo, the instance + spline stage and the full pipeline with the learned segmenter,
  under the allocator settings that the `cell` process applies (cell/runtime.py; every part runs so);
  `--malloc-defaults` times them under glibc's own.
Simulator/render ground truth is used here only, never by perception itself.
"""

from __future__ import annotations

import argparse
import collections
import copy
import glob
import os
import sys
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.progress import track
from rich.table import Table

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

from cell.runtime import keep_arrays_on_heap  # noqa: E402
from models.synth import _background, _clutter, _degrade  # noqa: E402  (procedural backgrounds for renders)
from perception.curves import point_to_polyline, resample_polyline  # noqa: E402
from perception.dlo import DloParams, at_frame, centre_on_image, extract_instances, perceive_dlo  # noqa: E402
from perception.metrics import mask_iou, score_instances, visible_parts  # noqa: E402
from perception.segment import LearnedSegmenter  # noqa: E402
from perception.tip import gripper_camera_correction, grasped_wire, select_tip, side_camera_correction  # noqa: E402
from perception.triangulate import View, match_views, project_points, triangulate_cable  # noqa: E402

DEV = ROOT.parent / "shared" / "data" / "cables_real_dev"
console = Console(width=150)


# --- accuracy against 2D ground truth ---------------------------------------------------------------

class Tally:
    """Pools the 2D figures over a set of images."""

    def __init__(self):
        self.inter = self.union = 0
        self.ious, self.count_ok, self.tp, self.n_pred, self.n_gt = [], [], 0, 0, 0
        self.errors: list[float] = []
        self.failures = 0
        self.strays = self.frame_strays = 0  # predictions on no annotated cable; those with an end at the frame
        self.count_ok_but_frame: list[bool] = []  # the count right once the strays at the frame are left out

    def add(self, mask, gt_mask, pred_lines, gt_lines):
        if mask is not None:
            i, u = mask_iou(mask, gt_mask)
            self.inter += i
            self.union += u
            self.ious.append(i / u if u else 1.0)
        s = score_instances(pred_lines, gt_lines)
        self.count_ok.append(len(pred_lines) == len(gt_lines))
        at_frame = _ends_at_frame([pred_lines[k] for k in s.strays], gt_mask.shape)
        self.strays += len(s.strays)
        self.frame_strays += at_frame
        self.count_ok_but_frame.append(len(pred_lines) - at_frame == len(gt_lines))
        self.tp += s.tp
        self.n_pred += s.n_pred
        self.n_gt += s.n_gt
        self.errors += s.centreline_errors

    def row(self, name):
        iou = f"{self.inter / self.union:.3f}" if self.union else "—"
        miou = f"{np.mean(self.ious):.3f}" if self.ious else "—"
        f1 = 2 * self.tp / (self.n_pred + self.n_gt) if self.n_pred + self.n_gt else 1.0
        err = f"{np.mean(self.errors):.2f}" if self.errors else "—"
        return [name, iou, miou, f"{np.mean(self.count_ok):.3f}", f"{f1:.3f}", err, str(self.failures)]


def _ends_at_frame(lines, shape):
    """How many of `lines` (px polylines) have an end at the image frame (`perception.dlo.at_frame`, the margin a
    loose end is measured against)."""
    return sum(bool(at_frame(np.array([ln[0], ln[-1]], float), shape).any()) for ln in lines)


def _table(title):
    t = Table(title=title)
    for c in ("segmenter", "IoU (pooled)", "IoU (mean)", "count acc", "instance F1", "centreline err px", "failures"):
        t.add_column(c)
    return t


def _tally(seg_name, seg, frames, label, factor=1.0, cable_width=None):
    """Each frame (rgb, ground-truth mask, centrelines) through `perceive_dlo`, pooled: (Tally, total ms per frame,
    how often each segmenter ran). `factor` resizes the image, and the result is mapped back to the frame's own
    pixels before scoring; `cable_width` is perceive_dlo's `cable_width_px`.
    An image without a result counts with an empty mask (its cable pixels are missed, not left out)."""
    t, ms, used = Tally(), [], collections.Counter()
    for rgb, gt, lines in track(frames, description=f"{label}/{seg_name}", console=console):
        view = rgb
        if factor != 1.0:
            size = (int(round(rgb.shape[1] * factor)), int(round(rgb.shape[0] * factor)))
            view = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_CUBIC)
        r = perceive_dlo(view, segmenter=seg, method=seg_name, cable_width_px=cable_width)
        ms.append(r.elapsed_ms["total"])
        used[r.segmenter] += 1
        t.failures += not r.ok
        mask = np.zeros_like(gt)
        if r.mask is not None:
            mask = r.mask if factor == 1.0 else np.where(
                cv2.resize(r.mask, gt.shape[::-1], interpolation=cv2.INTER_AREA) > 127, 255, 0)
        pred = [i.points if factor == 1.0 else (i.points + 0.5) / factor - 0.5 for i in r.instances]
        t.add(mask, gt, pred, lines)
    return t, ms, used


def _instances_on_truth(frames):
    """The instance stage alone (`extract_instances`, no image) on each frame's ground-truth mask, pooled."""
    t = Tally()
    for _, gt, lines in frames:
        r = extract_instances(gt)
        t.failures += not r.ok
        t.add(None, gt, [i.points for i in r.instances], lines)
    return t


def _score_segmenters(table, segmenters, frames, label):
    """A row per segmenter (`_tally`); the auto row is named with how many images it gave to the learned one.
    Returns the tallies by segmenter."""
    tallies = {}
    for seg_name, seg in segmenters.items():
        t, _, used = _tally(seg_name, seg, frames, label)
        name = f"auto ({used['learned']}/{len(frames)} learned)" if seg_name == "auto" else seg_name
        table.add_row(*t.row(name))
        tallies[seg_name] = t
    return tallies


def load_dev(limit=None):
    jpgs = sorted(glob.glob(str(DEV / "*.jpg")))[:limit]
    if not jpgs:
        sys.exit(f"error: no real dev photos (*.jpg) in {DEV}: the shared data folder sits beside the checkout")
    items = []
    for jpg in jpgs:
        stem = jpg[:-4]
        rgb = cv2.cvtColor(cv2.imread(jpg), cv2.COLOR_BGR2RGB)
        gt_mask = cv2.imread(stem + "_mask_all.png", cv2.IMREAD_GRAYSCALE)
        lines = []
        for row in Path(stem + ".txt").read_text().split("\n"):
            v = row.split()
            if not v:
                continue
            n = int(v[0])
            lines.append(np.array(v[1:1 + 2 * n], float).reshape(n, 2))
        # The README's known flaw: one image has one mask more than centreline rows; the rows are the truth.
        items.append((Path(jpg).name, rgb, gt_mask, lines))
    return items


def bench_real(segmenters, limit=None):
    items = load_dev(limit)
    table = _table(f"real photos: {DEV.name} ({len(items)} images, 640×480)")
    frames = [(rgb, gt_mask, lines) for _, rgb, gt_mask, lines in items]
    tallies = _score_segmenters(table, segmenters, frames, "real")
    table.add_row(*_instances_on_truth(frames).row("ground-truth mask"))
    console.print(table)
    console.print(_annotation_against_itself(items))
    # Where the count is lost: predictions on no annotated cable, and how many of them end at the frame (where
    # the annotation leaves out many short cable ends). A diagnostic, not a figure to hold against the aim.
    strays = Table(title="count acc, where it is lost (strays: instances on no annotated cable)")
    for c in ("segmenter", "photos with a wrong count", "… right without the strays at the frame", "strays",
              "… with an end at the frame", "count acc without them"):
        strays.add_column(c)
    for seg_name, t in tallies.items():
        wrong = [not ok for ok in t.count_ok]
        fixed = sum(w and ok for w, ok in zip(wrong, t.count_ok_but_frame))
        strays.add_row(seg_name, str(sum(wrong)), str(fixed), str(t.strays), str(t.frame_strays),
                       f"{np.mean(t.count_ok_but_frame):.3f}")
    console.print(strays)
    # The photo-based centring that scan_cable applies before 3D (centre_on_image) on the real photos: the
    # classical pipeline's instances as they are and centred, against the annotated centrelines.
    errs = {"as the pipeline gives them": [], "centred on the photo": []}
    for _, rgb, _, lines in items:
        r = perceive_dlo(rgb, segmenter=None, method="classical")
        if not r.ok:
            continue
        for label, pts in (("as the pipeline gives them", [i.points for i in r.instances]),
                           ("centred on the photo", [centre_on_image(i, rgb).points for i in r.instances])):
            errs[label] += score_instances(pts, lines).centreline_errors
    centred = Table(title="centreline error of the classical pipeline's true instances, px")
    for c in ("instances", "true instances", "mean", "median"):
        centred.add_column(c)
    for label, e in errs.items():
        centred.add_row(label, str(len(e)), f"{np.mean(e):.3f}", f"{np.median(e):.3f}")
    console.print(centred)


def _annotation_against_itself(items, widths=range(2, 11)) -> str:
    """What the IoU aim stands against: the annotation's own centrelines drawn as strokes of each width, scored
    against its own masks (pooled IoU); the best width's figure is the most any mask drawn along those
    centrelines reaches."""
    ious = {}
    for w in widths:
        inter = union = 0
        for _, _, gt, lines in items:
            drawn = np.zeros_like(gt)
            for ln in lines:  # 4 bits of sub-pixel position
                poly = np.round(ln * 16).astype(np.int32).reshape(-1, 1, 2)
                cv2.polylines(drawn, [poly], False, 255, w, cv2.LINE_8, 4)
            i, u = mask_iou(drawn, gt)
            inter, union = inter + i, union + u
        ious[w] = inter / union
    best = max(ious, key=ious.get)
    return (f"the annotation against itself: its centrelines drawn as {best} px strokes reach IoU {ious[best]:.3f} "
            f"against its masks (the best of {min(widths)}–{max(widths)} px)")


def bench_resolution(segmenters, factors=(0.25, 0.5, 1.0, 2.0, 3.0), limit=None):
    """The real dev photos resized (160×120 … 1920×1440): the same view at another resolution should give the
    same cables. Predicted centrelines are mapped back to the 640×480 frame and scored there (masks too), so
    every row is comparable with the ×1 one; time is the whole pipeline's median per photo."""
    frames = [(rgb, gt, lines) for _, rgb, gt, lines in load_dev(limit)]
    t = Table(title=f"real photos resized ({len(frames)} images): figures in the 640×480 frame")
    for c in ("segmenter", "size", "IoU (pooled)", "count acc", "instance F1", "centreline err px", "median ms"):
        t.add_column(c)
    for seg_name, seg in segmenters.items():
        for f in factors:
            tally, ms, _ = _tally(seg_name, seg, frames, f"resolution/×{f:g}", factor=f)
            row = tally.row(seg_name)
            size = f"{int(round(640 * f))}×{int(round(480 * f))}"
            t.add_row(seg_name, size, row[1], row[3], row[4], row[5], f"{np.median(ms):.1f}")
    console.print(t)


def _perturbations():
    """Lighting and camera changes a cell sees (name → RGB → RGB), deterministic: an unseen photo is as likely
    darker, overexposed, warmer, noisier or softer than the dev photos as it is to show another cable."""
    rng = np.random.default_rng(0)

    def scaled(gain):
        return lambda x: np.clip(x.astype(np.float32) * np.asarray(gain, np.float32), 0, 255).astype(np.uint8)

    return {
        "as taken": lambda x: x,
        "dark (×0.45)": scaled(0.45),
        "overexposed (×1.4, clipped)": scaled(1.4),
        "gamma 1.8": lambda x: (255 * (x / 255.0) ** 1.8).astype(np.uint8),
        "warm cast (R×1.15, B×0.75)": scaled([1.15, 1.0, 0.75]),
        "light falloff (×0.45 → ×1.15 across)": lambda x: scaled(np.linspace(0.45, 1.15, x.shape[1])[None, :, None])(x),
        "sensor noise (σ 8)": lambda x: np.clip(x + rng.normal(0, 8, x.shape), 0, 255).astype(np.uint8),
        "defocus (Gaussian σ 1.5 px)": lambda x: cv2.GaussianBlur(x, (0, 0), 1.5),
        "grey (a mono camera)": lambda x: np.repeat(cv2.cvtColor(x, cv2.COLOR_RGB2GRAY)[..., None], 3, axis=2),
    }


def _variants_table(title, column, segmenters, frames, variants, label):
    """A row per segmenter and variant of the frames: `variants` maps a name to a change of a frame (rgb,
    ground-truth mask, centrelines) → frame, None for the frames as they are."""
    t = Table(title=title)
    for c in ("segmenter", column, "IoU (pooled)", "count acc", "instance F1", "centreline err px"):
        t.add_column(c)
    rows = {}
    for name, change in variants.items():  # each variant made once: every segmenter reads the same frames
        fr = frames if change is None else [change(*f) for f in frames]
        for seg_name, seg in segmenters.items():
            rows[seg_name, name] = _tally(seg_name, seg, fr, f"{label}/{name}")[0].row(seg_name)
    for seg_name in segmenters:
        for name in variants:
            row = rows[seg_name, name]
            t.add_row(seg_name, name, row[1], row[3], row[4], row[5])
    console.print(t)


def bench_perturbed(segmenters, limit=None):
    """The real dev photos under lighting and camera changes (`_perturbations`), end to end: how much of each
    figure survives conditions the photos were not taken in."""
    frames = [(rgb, gt, lines) for _, rgb, gt, lines in load_dev(limit)]
    variants = {cond: (lambda rgb, gt, lines, change=change: (change(rgb), gt, lines))
                for cond, change in _perturbations().items()}
    _variants_table(f"real photos under other lighting and optics ({len(frames)} images, 640×480)", "condition",
                    segmenters, frames, variants, "perturbed")


def bench_orientation(segmenters, limit=None):
    """The real dev photos turned a quarter (480×640, portrait) and mirrored, ground truth turned with them:
    nothing in the pipeline should prefer one orientation of a view."""
    def turned(rgb, gt, lines):
        h = rgb.shape[0]
        return (np.ascontiguousarray(np.rot90(rgb, -1)), np.ascontiguousarray(np.rot90(gt, -1)),
                [np.stack([h - 1 - ln[:, 1], ln[:, 0]], 1) for ln in lines])

    def mirrored(rgb, gt, lines):
        w = rgb.shape[1]
        return (np.ascontiguousarray(rgb[:, ::-1]), np.ascontiguousarray(gt[:, ::-1]),
                [np.stack([w - 1 - ln[:, 0], ln[:, 1]], 1) for ln in lines])

    frames = [(rgb, gt, lines) for _, rgb, gt, lines in load_dev(limit)]
    _variants_table(f"real photos turned and mirrored ({len(frames)} images)", "view", segmenters, frames,
                    {"as taken": None, "turned 90° (portrait)": turned, "mirrored": mirrored}, "orientation")


def bench_sim(segmenters, n_cells=8):
    from cell.config import load_cell_config
    from cell.devices.sim import dataset_views, open_sim_cell

    cfg = load_cell_config(str(ROOT / "recipes" / "cells" / "sim.yaml"))
    frames = []
    wires = []  # per frame, (the wire's projected centreline px, its projected radius px there)
    rng = np.random.default_rng(2024)
    for k in track(range(n_cells), description="sim frames", console=console):
        cell = open_sim_cell(cfg, seed=7_000_000 + k)  # seeds disjoint from training (seed·100003 + k)
        try:
            for cam, f in dataset_views(cell, rng):
                masks = cell.truth.masks(cam)
                gt = np.zeros(f.rgb.shape[:2], np.uint8)
                lines, seen = [], []
                for key, m in masks.items():
                    if key.startswith("cable") and m.sum() >= 50:
                        gt |= (m > 0).astype(np.uint8) * 255
                        # the stretches of the wire this camera sees (not behind the gripper, not out of view)
                        pts = cell.truth.centreline(key)
                        px = project_points(pts, f.K, f.T_base_cam)
                        lines += visible_parts(px, m, DloParams().min_length_px)
                        dense = resample_polyline(pts, 0.0002)
                        depth = (dense - f.T_base_cam[:3, 3]) @ f.T_base_cam[:3, 2]
                        seen.append((project_points(dense, f.K, f.T_base_cam),
                                     f.K[0, 0] * 0.5 * cell.truth.sampled["cable_diameter"] / depth))
                frames.append((cam, f.rgb, gt, lines))
                wires.append(seen)
        finally:
            for close in cell.closers:
                close()
    table = _table(f"sim renders: {len(frames)} frames from {n_cells} randomised cells (640×480)")
    _score_segmenters(table, segmenters, [(rgb, gt, lines) for _, rgb, gt, lines in frames], "sim")
    console.print(table)
    _radius_table([rgb for _, rgb, _, _ in frames], wires)


def _radius_table(images, wires):
    """The classical pipeline's radius against the wire's projected one (its diameter × focal length / depth,
    at the true centreline points within 3 px of each instance), per instance on a wire: as reported (between
    the fine mask's edges) and the distance transform's (the same stage without the sub-pixel centring)."""
    from scipy.spatial import cKDTree

    from perception.segment import segment_classical

    rows = {"as reported (between the mask's edges)": DloParams(),
            "distance transform (no sub-pixel centring)": DloParams(subpixel=False)}
    errors = {k: [] for k in rows}
    truths = []
    for rgb, seen in zip(images, wires):
        seg = segment_classical(rgb)
        trees = [(cKDTree(px), r_true) for px, r_true in seen]
        for row, (label, params) in enumerate(rows.items()):
            res = extract_instances(seg.mask, rgb, params, seg.fine_mask)
            for inst in res.instances if res.ok else []:
                for tree, r_true in trees:
                    d, j = tree.query(inst.points)
                    if np.mean(d <= 3.0) >= 0.7:
                        true = float(np.median(r_true[j[d <= 3.0]]))
                        errors[label].append(inst.radius_px - true)
                        if row == 0:
                            truths.append(true)
    t = Table(title=f"radius of the sim wire (classical masks; {len(truths)} instances, true radius "
                    f"{np.min(truths):.2f}–{np.max(truths):.2f} px)")
    for c in ("radius", "mean error px", "mean |error| px", "instances"):
        t.add_column(c)
    for label, e in errors.items():
        t.add_row(label, f"{np.mean(e):+.2f}", f"{np.mean(np.abs(e)):.2f}", str(len(e)))
    console.print(t)


def bench_procedural(segmenters, n=60, seed=9_000_001):
    """Held-out procedural scenes (models.synth, a seed no training run uses), drawn at the segmenter's working
    resolution and enlarged ×2 to 640×480: textured and cluttered backgrounds that real dev photos lack."""
    table = _table(f"procedural scenes: {n} held out (seed {seed}, 640×480)")
    frames = procedural_scenes(n, seed)
    _score_segmenters(table, segmenters, frames, "procedural")
    table.add_row(*_instances_on_truth(frames).row("ground-truth mask"))
    console.print(table)


def bench_thick(segmenters, n=30):
    """Cables wider than the segmenters are made for, with and without `cable_width_px`: procedural scenes whose
    cables are 20–40 px wide, and the dev photos' centres enlarged ×3 (their 8–10 px wires 24–30 px wide)."""
    sets = {"procedural, cables 20–40 px": (procedural_scenes(n, 9_000_001, (10.0, 20.0)), 28.0),
            "dev photos' centres ×3": (close_ups(3.0), 27.0)}
    t = _table("thick cables and close-ups (640×480)")
    t.add_column("cable_width_px")
    for label, (frames, width) in sets.items():
        for seg_name, seg in segmenters.items():
            for w in (None, width):
                tally, _, _ = _tally(seg_name, seg, frames, f"thick/{seg_name}", cable_width=w)
                t.add_row(*tally.row(f"{seg_name} ({label})"), "—" if w is None else f"{w:g}")
    console.print(t)


def close_ups(zoom, limit=None):
    """(rgb, ground-truth mask, centrelines) of the dev photos' centres enlarged `zoom` times to 640×480 (bicubic;
    the annotated strokes with them): a closer view of the same wires. A centreline keeps its runs inside the
    view that are longer than 60 px."""
    out = []
    for _, rgb, gt, lines in load_dev(limit):
        h, w = rgb.shape[:2]
        ch, cw = int(h / zoom), int(w / zoom)
        y0, x0 = (h - ch) // 2, (w - cw) // 2
        view = cv2.resize(rgb[y0:y0 + ch, x0:x0 + cw], (w, h), interpolation=cv2.INTER_CUBIC)
        g = cv2.resize(gt[y0:y0 + ch, x0:x0 + cw], (w, h), interpolation=cv2.INTER_NEAREST)
        kept = []
        for line in lines:
            p = (line - [x0, y0] + 0.5) * zoom - 0.5
            inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
            cuts = np.flatnonzero(np.diff(inside.astype(int))) + 1
            for run, ok in zip(np.split(p, cuts), np.split(inside, cuts)):
                if ok[0] and len(run) >= 2 and np.linalg.norm(np.diff(run, axis=0), axis=1).sum() > 60:
                    kept.append(run)
        out.append((view, g, kept))
    return out


def procedural_scenes(n=60, seed=9_000_001, widths=(1.5, 10.0)):
    """(rgb, ground-truth mask, centrelines) of `n` procedural scenes at 640×480 (see `bench_procedural`); cable
    widths in `widths` px at the drawing's 320×240, twice that in the scene."""
    from models.synth import sample_for_index

    scenes = []
    for i in range(n):
        s = sample_for_index(seed, i, 240, 320, widths)
        rgb = cv2.resize(s.rgb, (640, 480), interpolation=cv2.INTER_LINEAR)
        gt = cv2.resize(s.mask * np.uint8(255), (640, 480), interpolation=cv2.INTER_NEAREST)
        # The visible stretches of each cable, in photo pixels: a cable under an occluder or out of the frame and
        # back is two pieces, one hidden whole none; the shortest is the instance stage's 60 px (30 as drawn).
        lines = [part * 2 + 0.5 for line in s.centrelines
                 for part in visible_parts(line, s.mask, DloParams().min_length_px / 2)]
        scenes.append((rgb, gt, lines))
    return scenes


# --- 3D shape from exact pinhole renders ------------------------------------------------------------

K640 = np.array([[580.0, 0, 319.5], [0, 580.0, 239.5], [0, 0, 1]])


def _look_down(x, y, z, yaw=0.0, tilt=(0.0, 0.0)):
    """T_base_cam of a camera at (x, y, z) looking down −z_base (OpenCV axes), yawed, slightly tilted."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    ax, ay = tilt
    Rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    Ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    T = np.eye(4)
    T[:3, :3] = R @ Rx @ Ry
    T[:3, 3] = [x, y, z]
    return T


def random_cable_3d(rng, length=None, n=400):
    """A smooth cable lying near a table at z ≈ 0: a planar random-curvature walk + a gentle lift (m)."""
    length = length or rng.uniform(0.10, 0.16)  # fits the footprint of every view (0.21 m × 0.28 m at 0.25 m)
    s = np.linspace(0, length, n)
    k = np.convolve(rng.normal(0, 12, n), np.ones(60) / 60, mode="same") + rng.normal(0, 4)
    heading = rng.uniform(0, 2 * np.pi) + np.cumsum(k) * (s[1] - s[0])
    xy = np.cumsum(np.stack([np.cos(heading), np.sin(heading)], 1), axis=0) * (s[1] - s[0])
    xy -= xy.mean(axis=0)
    z = 0.001 + rng.uniform(0, 0.02) * np.sin(np.pi * s / length) ** 2
    return np.concatenate([xy, z[:, None]], axis=1)


def tube_polygon(px, width_px):
    """Outline (int32, ×16 sub-pixel) of a flat-ended band of `width_px` around a polyline — a cut wire's shape."""
    d = np.gradient(px, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    outline = np.concatenate([px + n * width_px / 2, (px - n * width_px / 2)[::-1]])
    return np.round(outline * 16).astype(np.int32).reshape(-1, 1, 2)


def render_view(curve, T_base_cam, K, rng, diameter=0.002, size=(480, 640)):
    """RGB (procedural background) of a tube of `diameter` m along `curve`, drawn with its projected width."""
    h, w = size
    bg = _background(rng, h, w)
    _clutter(rng, bg)
    px = project_points(curve, K, T_base_cam)
    T_cam_base = np.linalg.inv(T_base_cam)
    depth = (curve @ T_cam_base[:3, :3].T + T_cam_base[:3, 3])[:, 2]
    width_px = float(np.median(K[0, 0] * diameter / depth))
    colour = rng.uniform(30, 230, 3)
    alpha = np.zeros((h, w), np.float32)
    cv2.fillPoly(alpha, [tube_polygon(px, width_px)], 1.0, cv2.LINE_AA, 4)
    img = bg * (1 - alpha[..., None]) + colour * alpha[..., None]
    rgb = _degrade(np.random.default_rng(rng.integers(1 << 30)), img)
    render_view.last_mask = (alpha > 0.5).astype(np.uint8) * 255  # the exact mask, for the "truth" rows
    return rgb, px


def _perceive(rgb, segmenter, truth_mask=None):
    """The pipeline under test: the learned/classical segmenter, or (segmenter == "truth") the exact mask."""
    if isinstance(segmenter, str) and segmenter == "truth":
        return extract_instances(truth_mask, rgb)
    return perceive_dlo(rgb, segmenter=segmenter, method="learned" if segmenter is not None else "classical")


def bench_shape3d(segmenter, trials=20, seed=5, baseline=0.03, photo_check=True):
    """The ways of combining the views on the same renders: the paper's eqs. 2–4 (arc-length/epipolar
    matching, ray intersection, eq. 4 fit: `refine=False`), with the n-view reprojection refinement, and with
    each view's cable re-centred on the photo first (`centre_on_image`, as scan_cable does). Each view's cable is
    the one of its four longest instances that the other views agree on (`match_views`)."""
    rng = np.random.default_rng(seed)
    rows = []
    # (name, n-view refinement, each view's cable centred on the photo first: perception.dlo.centre_on_image)
    methods = (("eqs. 2–4 + matching", False, False), ("+ n-view refinement", True, False),
               ("+ centred on the photo", True, True))
    for n_views in (3, 5):
        res = {m: ([], 0, []) for m, _, _ in methods}
        for _ in track(range(trials), description=f"shape3d/{n_views} views", console=console):
            curve = random_cable_3d(rng)
            height = rng.uniform(0.25, 0.35)
            views, centred, photos, cameras = [], [], [], []
            for v in range(n_views):
                off = rng.uniform(-baseline, baseline, 2) if v else np.zeros(2)
                T = _look_down(off[0], off[1], height + rng.uniform(-0.02, 0.02), yaw=rng.uniform(-0.2, 0.2),
                               tilt=tuple(rng.uniform(-0.08, 0.08, 2)))
                rgb, _ = render_view(curve, T, K640, rng)
                r = _perceive(rgb, segmenter, render_view.last_mask)
                found = r.instances[:4] if r.ok else []  # the longest few: `match_views` finds the cable among them
                views.append([View(inst, K640, T) for inst in found])
                centred.append([View(centre_on_image(inst, rgb), K640, T) for inst in found])
                photos.append(rgb if photo_check else None)
                cameras.append((K640, T))
            views = match_views(views, photos=photos, cameras=cameras)
            centred = match_views(centred, photos=photos, cameras=cameras)
            for m, refine, on_photo in methods:
                errs, fails, ends = res[m]
                vs = centred if on_photo else views
                shape = triangulate_cable(vs, refine=refine) if len(vs) >= 2 else None
                if shape is None or not shape.ok:
                    res[m] = (errs, fails + 1, ends)
                    continue
                est = shape.evaluate(400)
                d = np.linalg.norm(est[:, None] - curve[None], axis=2).min(axis=1)
                errs.append(float(np.sqrt((d**2).mean())))
                e = [np.linalg.norm(est[[0, -1]] - curve[[0, -1]], axis=1).max(),
                     np.linalg.norm(est[[0, -1]] - curve[[-1, 0]], axis=1).max()]
                ends.append(min(e))
        for m, _, _ in methods:
            rows.append((n_views, m, *res[m]))
    name = segmenter if isinstance(segmenter, str) else ("learned" if segmenter is not None else "classical")
    t = Table(title=f"3D shape from gripper-camera views at 0.25–0.35 m, baselines up to ±{baseline * 100:.0f} cm "
                    f"({trials} random cables each, {name} mask)")
    for c in ("views", "method", "RMS error mm (mean)", "RMS error mm (median)", "endpoint error mm (median)",
              "failures", "within 1 mm RMS"):
        t.add_column(c)
    for n_views, m, errs, fails, ends in rows:
        t.add_row(str(n_views), m, f"{np.mean(errs) * 1e3:.2f}" if errs else "—",
                  f"{np.median(errs) * 1e3:.2f}" if errs else "—", f"{np.median(ends) * 1e3:.2f}" if ends else "—",
                  f"{fails}/{trials}", f"{sum(e <= 1e-3 for e in errs)}/{trials}")
    console.print(t)


# --- tip corrections (seed 001 §V) -----------------------------------------------------------------

def bench_tip(segmenter, trials=30, seed=9):
    """A grasped wire's stick-out (30–45 mm, slightly bent, drooping) seen by both cameras; seed 001 §V.

    Gripper frame g as in the paper's eq. (6): the wire leaves the fingers along +x_g, so the gripper camera
    corrects the yaw α about z_g and the side camera the pitch β about y_g. The gripper camera sits 0.12 m
    behind the wire plane along z_g (axes aligned with g: image right = +x_g). The side camera looks along
    +y_g (image right = +x_g, image down = −z_g) with a scale the method does not know (it uses the grasped
    length instead).
    """
    rng = np.random.default_rng(seed)
    depth = 0.12
    T_grip_cam = np.eye(4)
    T_grip_cam[:3, 3] = [0.0, 0.0, -depth]
    err = {k: [] for k in ("pos", "xy", "xy_fixed", "z", "dir", "dir_spline")}
    fails = 0
    method = segmenter if isinstance(segmenter, str) else ("learned" if segmenter is not None else "classical")
    for _ in track(range(trials), description="tip", console=console):
        length = rng.uniform(0.03, 0.045)
        yaw = rng.uniform(-0.25, 0.25)  # heading of the wire in the x–y plane
        droop = rng.uniform(-0.12, 0.12)  # pitch at the tip
        start = np.array([0.004, rng.uniform(-0.003, 0.003), rng.uniform(-0.001, 0.001)])
        s = np.linspace(0, length, 300)
        heading = yaw + rng.uniform(-3, 3) * s  # slight in-plane curvature (1/m)
        pitch = droop * s / length  # droop grows toward the tip
        step = np.stack([np.cos(heading) * np.cos(pitch), np.sin(heading) * np.cos(pitch), -np.sin(pitch)], 1)
        curve_g = start + np.cumsum(step, 0) * (s[1] - s[0])
        tip_true = curve_g[-1]
        d_true = (curve_g[-1] - curve_g[-8]) / np.linalg.norm(curve_g[-1] - curve_g[-8])

        # Gripper camera: pinhole render of the part outside the fingers (the first 4 mm are hidden).
        visible = curve_g[s > 0.004]
        rgb, _ = render_view(visible, T_grip_cam, K640, rng, diameter=0.002)
        r = _perceive(rgb, segmenter, render_view.last_mask)
        # The grasped wire leaves the fingers at a fixed pixel of the gripper camera, along its x axis: the
        # instance that does, or where the segmenter lost it there, the wire read off the photo from there.
        fingers_px = project_points(start[None] + [0.004, 0, 0], K640, T_grip_cam)[0]
        wire = grasped_wire(r.instances if r.ok else [], rgb, fingers_px, (1.0, 0.0))
        # The tip's point and direction fitted to the mask's pixels; the paper's spline tangent alongside.
        photo = None if method == "truth" else rgb  # the truth rows: the exact mask's geometry alone
        tip = (select_tip([wire], toward=(1.0, 0.0), mask=r.mask, rgb=photo, grasp_px=fingers_px)
               if wire is not None else None)
        tip_sp = select_tip([wire], toward=(1.0, 0.0), grasp_px=fingers_px) if wire is not None else None
        # Side camera: a scaled orthographic view of the x–z plane, 3–5 px per mm.
        spx = rng.uniform(3.0, 5.0) * 1000
        side_px = np.array([100.0, 240.0]) + np.stack([curve_g[:, 0], -curve_g[:, 2]], 1) * spx
        side = _background(rng, 480, 640)
        cv2.fillPoly(side, [tube_polygon(side_px, 0.002 * spx)], tuple(float(v) for v in rng.uniform(30, 230, 3)),
                     cv2.LINE_AA, 4)
        side_mask = np.zeros((480, 640), np.uint8)
        cv2.fillPoly(side_mask, [tube_polygon(side_px, 0.002 * spx)], 255, cv2.LINE_8, 4)
        side_rgb = _degrade(np.random.default_rng(rng.integers(1 << 30)), side)
        rs = _perceive(side_rgb, segmenter, side_mask)
        inst = grasped_wire(rs.instances if rs.ok else [], side_rgb, side_px[0], (1.0, 0.0))
        photo = None if method == "truth" else side_rgb
        stip = (select_tip([inst], toward=(1.0, 0.0), mask=rs.mask, rgb=photo, grasp_px=side_px[0])
                if inst is not None else None)
        stip_sp = select_tip([inst], toward=(1.0, 0.0), grasp_px=side_px[0]) if inst is not None else None
        if not (tip and tip.ok and stip and stip.ok):
            fails += 1
            continue
        at_start = np.linalg.norm(inst.points[0] - stip.point_px) < np.linalg.norm(inst.points[-1] - stip.point_px)
        grasp_px = inst.points[-1] if at_start else inst.points[0]
        grasped_length = float(np.linalg.norm(np.diff(curve_g, axis=0), axis=1).sum())  # from the 3D model
        sc = side_camera_correction(stip, grasp_px, grasped_length, image_path_px=inst.length_px,
                                    wanted_dir_g=(1.0, 0.0, 0.0))
        if not sc.ok:
            fails += 1
            continue
        # z of the tip = z of the grasp point (known from the grasp) + the side camera's dz; that z also
        # replaces the gripper camera's fixed-depth assumption (the paper's version is reported alongside).
        z_tip = start[2] + sc.dz
        g = gripper_camera_correction(tip, K640, T_grip_cam, depth + z_tip, wanted_dir_g=(1.0, 0.0, 0.0))
        g_fixed = gripper_camera_correction(tip, K640, T_grip_cam, depth, wanted_dir_g=(1.0, 0.0, 0.0))
        est = np.array([g.dx, g.dy, z_tip])
        err["pos"].append(float(np.linalg.norm(est - tip_true)))
        err["xy"].append(float(np.linalg.norm(est[:2] - tip_true[:2])))
        err["xy_fixed"].append(float(np.hypot(g_fixed.dx - tip_true[0], g_fixed.dy - tip_true[1])))
        err["z"].append(float(abs(z_tip - tip_true[2])))
        # Observed tip direction from the two correction angles: R_z(α) and R_y(β) each turn it onto +x_g, so
        # its x–y slope is −tan α and its x–z slope is tan β.
        d_est = np.array([1.0, -np.tan(g.alpha), np.tan(sc.beta)])
        d_est /= np.linalg.norm(d_est)
        err["dir"].append(float(np.degrees(np.arccos(np.clip(d_est @ d_true, -1, 1)))))
        # The same with the paper's direction: the spline's end tangent in both images (same points otherwise).
        a_sp = gripper_camera_correction(tip_sp, K640, T_grip_cam, depth + z_tip, wanted_dir_g=(1.0, 0.0, 0.0)).alpha
        b_sp = side_camera_correction(stip_sp, grasp_px, grasped_length, image_path_px=inst.length_px,
                                      wanted_dir_g=(1.0, 0.0, 0.0)).beta
        d_sp = np.array([1.0, -np.tan(a_sp), np.tan(b_sp)])
        err["dir_spline"].append(float(np.degrees(np.arccos(np.clip(d_sp / np.linalg.norm(d_sp) @ d_true, -1, 1)))))
        if os.environ.get("BENCH_DEBUG"):
            print("yaw true/est", np.degrees(np.arctan2(d_true[1], d_true[0])), np.degrees(-g.alpha),
                  "pitch true/est", np.degrees(np.arctan2(d_true[2], d_true[0])), np.degrees(sc.beta))
    t = Table(title=f"tip after the gripper- and side-camera corrections ({trials} grasps, {method} mask)")
    for c in ("error", "mean", "median", "95th pct"):
        t.add_column(c)
    rows = (("tip position (x, y, z) mm", "pos", 1e3), ("x–y, depth from the side camera, mm", "xy", 1e3),
            ("x–y, fixed depth (as in the paper), mm", "xy_fixed", 1e3), ("z (side camera) mm", "z", 1e3),
            ("tip direction ° (fitted to the mask)", "dir", 1.0),
            ("tip direction ° (spline tangent, as in the paper)", "dir_spline", 1.0))
    if err["pos"]:
        for label, key, unit in rows:
            t.add_row(label, f"{np.mean(err[key]) * unit:.2f}", f"{np.median(err[key]) * unit:.2f}",
                      f"{np.percentile(err[key], 95) * unit:.2f}")
    console.print(t)
    console.print(f"tip failures (no tip found in a view): {fails}/{trials}")
    within = sum(pe <= 1e-3 and de <= 2.0 for pe, de in zip(err["pos"], err["dir"]))
    console.print(f"grasps within both aims (tip ≤ 1 mm, direction ≤ 2°; a failure is not): {within}/{trials}")


# --- speed -----------------------------------------------------------------------------------------

def bench_speed(segmenter, allocator, limit=30):
    import torch

    items = load_dev(limit)
    rows = []
    # Each row reads the stage's own clock (elapsed_ms), as perceive_dlo reports it: the first call in the
    # process loads the compiled loops (perception._kernels) before that clock starts.
    inst_gt_ms = [extract_instances(gt_mask).elapsed_ms["instances"] for _, _, gt_mask, _ in items]
    rows.append(("instances + splines (ground-truth mask)", "—", inst_gt_ms))
    plain = DloParams(subpixel=False)  # the same stage without the sub-pixel centring, as a baseline in this run
    plain_ms = [extract_instances(gt_mask, params=plain).elapsed_ms["instances"] for _, _, gt_mask, _ in items]
    rows.append(("  … without the sub-pixel centring", "—", plain_ms))

    def pipeline_rows(name, threads, **kwargs):  # each photo through perceive_dlo once: its three timings
        ms = [perceive_dlo(rgb, **kwargs).elapsed_ms for _, rgb, _, _ in items]
        return [(f"instances + splines ({name} mask)", threads, [e["instances"] for e in ms]),
                (f"{name} segmenter", threads, [e["segment"] for e in ms]),
                (f"full pipeline ({name})", threads, [e["total"] for e in ms])]

    # The CLI's default first, before any torch call: the network's idle OpenMP threads keep spinning for a
    # while after one and slow the numpy work down.
    rows += pipeline_rows("classical", "—", method="classical")
    # The learned segmenter as given (the shipped configuration reads each photo and its mirror) and, where it
    # has mirrors, in one pass too (the same loaded network, mirrors off), each at 1 and 2 torch threads.
    variants = [("learned", segmenter)]
    if segmenter.mirrors:
        one_pass = copy.copy(segmenter)
        one_pass.mirrors = ()
        variants.append(("one-pass learned", one_pass))
    for name, seg in variants:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for _ in range(2):  # warm-up
                perceive_dlo(items[0][1], segmenter=seg)
            rows += pipeline_rows(name, threads, segmenter=seg)
    torch.set_num_threads(1)
    # auto (the CLI's default): classical alone where its cables explain its foreground (most dev photos);
    # elsewhere both segmenters run and both are paid (most procedural scenes)
    for label, frames in (("dev photos", [rgb for _, rgb, _, _ in items]),
                          ("procedural scenes", [rgb for rgb, _, _ in procedural_scenes(limit)])):
        results = [perceive_dlo(rgb, segmenter=segmenter, method="auto") for rgb in frames]
        rows.append((f"full pipeline (auto, {label})", 1, [r.elapsed_ms["total"] for r in results]))
    load = os.getloadavg()[0]
    t = Table(title=f"speed per 640×480 photo ({len(items)} photos, {os.cpu_count()} CPU cores, "
                    f"load average {load:.1f} at the end of the run; {allocator}; the learned segmenter's "
                    f"mirrors: {''.join(segmenter.mirrors) or 'none'})")
    for c in ("stage", "torch threads", "median ms", "mean ms", "95th pct ms"):
        t.add_column(c)
    for label, threads, v in rows:
        t.add_row(label, str(threads), f"{np.median(v):.1f}", f"{np.mean(v):.1f}", f"{np.percentile(v, 95):.1f}")
    console.print(t)


def _scan_once(seed, params, overrides=None):
    """scan_cable on the sim cell of `seed` (`overrides` deep-merged into its config): (its CableModel or None
    when it failed, the true centreline, the true points 3.5 and 2.5 cm from the tip, its measured diameter mm
    or None, the true diameter mm)."""
    import py_trees
    from py_trees.common import Status

    from cell.config import load_cell_config
    from cell.devices.sim import open_sim_cell
    from skills import keys
    from skills.base import _NullSink
    from skills.registry import get

    py_trees.blackboard.Blackboard.storage.clear()
    cell = open_sim_cell(load_cell_config("sim"), seed=seed, overrides=overrides)
    try:
        skill = get("scan_cable")(params)
        skill.setup(cell=cell, sink=_NullSink())
        skill.tick_once()
        while skill.status == Status.RUNNING:
            cell.clock.advance(1 / 50)
            skill.tick_once()
        model = py_trees.blackboard.Blackboard.storage[keys.CABLE] if skill.status == Status.SUCCESS else None
        return (model, cell.truth.centreline(), cell.truth.point_from_tip(0.035), cell.truth.point_from_tip(0.025),
                skill.record.measurements.get("diameter_mm"), cell.truth.sampled["cable_diameter"] * 1e3)
    finally:
        cell.close()


def bench_scan(worlds=12, views=3, first_seed=100, diameters=(1.2, 1.6, 2.5, 3.2, 4.0)):
    """scan_cable end to end on `worlds` randomised sim cells (seeds first_seed…): 3D model vs the true wire,
    with each view's cable re-centred on the photo (the skill's default) and without (the mask's centring
    alone), on the same cells; then the diameter it measures on wires of other `diameters` (mm)."""
    labels = ("median distance to the true wire, mm", "RMS distance to the true wire, mm", "tip error, mm",
              "tangent 3 cm from the tip, °", "diameter error (measured − true), mm")
    t = Table(title=f"scan_cable on {worlds} randomised sim cells ({views} views, seeds {first_seed}…): "
                    "mean / median / max")
    t.add_column("figure")
    t.add_column("centred on the photo")
    t.add_column("centred on the mask only")
    cols = []
    for centring in (True, False):
        rows, fails = [], 0
        for seed in track(range(first_seed, first_seed + worlds), description="scan", console=console):
            model, truth, a, b, measured, true_mm = _scan_once(seed, {"views": views, "centre_on_image": centring})
            if model is None:
                fails += 1
                continue
            # Distance to the true wire's polyline (its points lie several mm apart: the distance to the
            # nearest of them would measure their spacing).
            d = point_to_polyline(model.points, truth)[0]
            tan = (b - a) / np.linalg.norm(b - a)
            ang = np.degrees(np.arccos(min(1.0, float(model.tangent_at(0.03) @ tan))))
            rows.append((np.median(d) * 1e3, np.sqrt(np.mean(d**2)) * 1e3,
                         np.linalg.norm(model.tip - truth[-1]) * 1e3, ang,
                         np.nan if measured is None else measured - true_mm))
        r = np.array(rows).reshape(-1, 5)
        col = [f"{r[:, k].mean():.2f} / {np.median(r[:, k]):.2f} / {r[:, k].max():.2f}" if len(r) else "—"
               for k in range(4)]
        e = r[:, 4][np.isfinite(r[:, 4])]
        col.append(f"{e.mean():+.2f} / {np.median(e):+.2f} / {e[np.argmax(np.abs(e))]:+.2f}" if len(e) else "—")
        cols.append(col + [f"{fails}/{worlds}"])
    for k, label in enumerate(labels + ("scan failures",)):
        t.add_row(label, cols[0][k], cols[1][k])
    console.print(t)
    # The wire's diameter on wires of other gauges (the skill's defaults, centred on the photo).
    t = Table(title=f"scan_cable's diameter_mm on wires of other diameters (seed {first_seed}, {views} views)")
    for c in ("true diameter mm", "measured mm", "error mm"):
        t.add_column(c)
    for dia in track(diameters, description="diameters", console=console):
        model, _, _, _, measured, true_mm = _scan_once(
            first_seed, {"views": views}, {"sim": {"cable": {"diameter": dia / 1000}}})
        t.add_row(f"{true_mm:.2f}", "scan failed" if model is None else f"{measured:.2f}",
                  "—" if model is None else f"{measured - true_mm:+.2f}")
    console.print(t)


def write_overlays(segmenter, out_dir, names=("00012.jpg", "00040.jpg", "00022.jpg")):
    """Overlays for the docs: real dev photos through both pipelines (mask tinted, splines, endpoints), as
    perception_<stem>_<segmenter>.png."""
    from perception.annotate import draw_instances

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        bgr = cv2.imread(str(DEV / name))
        if bgr is None:
            continue
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        for seg_name, method in (("classical", "classical"), ("learned", "learned")):
            r = perceive_dlo(rgb, segmenter=segmenter if method == "learned" else None, method=method)
            ov = draw_instances(rgb, r.instances, r.mask)
            path = out / f"perception_{Path(name).stem}_{seg_name}.png"
            cv2.imwrite(str(path), cv2.cvtColor(ov, cv2.COLOR_RGB2BGR))
            console.print(f"wrote {path} ({len(r.instances)} cables)")
    path = out / "annotation_offset_00012.png"
    cv2.imwrite(str(path), annotation_offset("00012.jpg", (slice(190, 250), slice(240, 360))))
    console.print(f"wrote {path}")


def annotation_offset(name, crop, zoom=5):
    """A crop of a dev photo (top) and, below it, the classical pipeline's mask against the annotated one:
    green both, red ours only, blue the annotation's only (BGR, enlarged `zoom`× without smoothing)."""
    bgr = cv2.imread(str(DEV / name))
    gt = cv2.imread(str(DEV / name.replace(".jpg", "_mask_all.png")), cv2.IMREAD_GRAYSCALE) > 0
    ours = perceive_dlo(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), method="classical").mask > 0
    both = bgr.copy()
    both[ours & gt], both[ours & ~gt], both[~ours & gt] = (0, 200, 0), (0, 0, 255), (255, 0, 0)
    panels = [cv2.resize(img[crop], None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST) for img in (bgr, both)]
    return np.concatenate(panels, axis=0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=["all", "real", "resolution", "perturbed", "orientation", "sim", "procedural", "thick", "shape3d", "tip",
                                           "scan", "speed"], default="all")
    ap.add_argument("--weights", default=None, help="segmenter weights (default: the shipped ones)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N real photos")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads for the accuracy parts")
    ap.add_argument("--baseline", type=float, default=0.03, help="shape3d: views offset up to ± this (m)")
    ap.add_argument("--no-photo-check", action="store_true",
                    help="shape3d: match_views on the instances alone, without confirming on the photos")
    ap.add_argument("--segmenters", default="learned,classical,auto",
                    help="which segmenters the 2D parts compare (auto: perceive_dlo's choice per image)")
    ap.add_argument("--geometry-mask", choices=["learned", "classical", "truth", "all"], default="all",
                    help="masks for the shape3d and tip parts (truth = the exact rendered mask: geometry alone)")
    ap.add_argument("--overlays", default=None, help="also write overlay PNGs of a few real photos to this folder")
    ap.add_argument("--mirrors", default=None,
                    help="the mirrors the learned segmenter also reads each image in: h, v, hv, or none for one pass "
                         "(LearnedSegmenter(mirrors=…); default: the segmenter's own)")
    ap.add_argument("--malloc-defaults", action="store_true",
                    help="time under glibc's own allocator settings, not the ones `cell` applies (cell/runtime.py)")
    args = ap.parse_args()
    if not args.malloc_defaults:
        keep_arrays_on_heap()  # what the `cell` process runs under: its timings are the ones measured
    import torch

    # One thread unless asked: on a shared, oversubscribed CPU, OpenMP's spinning threads make 2 threads
    # several times slower than 1 (the speed part reports both).
    torch.set_num_threads(args.threads)
    from models.weights import load_segmenter

    model, meta = load_segmenter(args.weights)
    try:
        learned = (LearnedSegmenter(model) if args.mirrors is None
                   else LearnedSegmenter(model, mirrors=() if args.mirrors == "none" else tuple(args.mirrors)))
    except ValueError as e:
        sys.exit(f"error: --mirrors {args.mirrors}: {e}")
    console.print(f"segmenter weights: epoch {meta.get('epoch')}, val IoU {meta.get('val_iou')}, "
                  f"command: {meta.get('command')}")
    # name → the segmenter object perceive_dlo gets; the name is its method (auto: classical, else learned)
    segs = {k: v for k, v in {"learned": learned, "classical": None, "auto": learned}.items()
            if k in args.segmenters.split(",")}
    if args.part in ("all", "real"):
        bench_real(segs, args.limit)
    if args.part in ("all", "resolution"):
        bench_resolution(segs, limit=args.limit)
    if args.part in ("all", "perturbed"):
        bench_perturbed(segs, limit=args.limit)
    if args.part in ("all", "orientation"):
        bench_orientation(segs, limit=args.limit)
    if args.part in ("all", "sim"):
        bench_sim(segs)
    if args.part in ("all", "procedural"):
        bench_procedural(segs)
    if args.part in ("all", "thick"):
        bench_thick(segs)
    geo = {"learned": learned, "classical": None, "truth": "truth"}
    geo_names = ["truth", "learned", "classical"] if args.geometry_mask == "all" else [args.geometry_mask]
    if args.part in ("all", "shape3d"):
        for g in geo_names:
            bench_shape3d(geo[g], trials=args.trials, baseline=args.baseline, photo_check=not args.no_photo_check)
    if args.part in ("all", "tip"):
        for g in geo_names:
            bench_tip(geo[g], trials=args.trials)
    if args.part in ("all", "scan"):
        bench_scan()
    if args.part in ("all", "speed"):
        bench_speed(learned, "glibc's allocator defaults" if args.malloc_defaults else "cell's allocator settings")
    if args.overlays:
        write_overlays(learned, args.overlays)


if __name__ == "__main__":
    main()
