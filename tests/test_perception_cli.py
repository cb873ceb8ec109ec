"""`cell perceive dlo` output contract and `cell train segmentation` through click's CliRunner."""

from __future__ import annotations

import json

import cv2
import numpy as np
from click.testing import CliRunner

from cell.cli import cli
from photos import table_scene, thick_scene


def _photo(path, bg=(225, 225, 220)):
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = bg
    t = np.linspace(0, 1, 200)
    for k, col in enumerate(((30, 40, 200), (40, 160, 40))):
        pts = np.stack([30 + 260 * t, 70 + 100 * k + 30 * np.sin(2 * np.pi * t + k)], axis=1)
        cv2.polylines(rgb, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], False, col, 7, cv2.LINE_AA)
    cv2.imwrite(str(path), rgb)
    return path


def test_perceive_dlo_writes_mask_and_json(tmp_path):
    img = _photo(tmp_path / "cables.png")
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(img), "--out", str(out), "--overlay", "--json",
                                 "--segmenter", "classical"])
    assert r.exit_code == 0, r.output
    mask = cv2.imread(str(out / "cables_mask.png"), cv2.IMREAD_UNCHANGED)
    assert mask.shape == (240, 320) and mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 255}
    doc = json.loads((out / "cables.json").read_text())
    assert {"width", "height", "instances", "mask", "elapsed_ms"} <= doc.keys()
    assert (doc["width"], doc["height"]) == (320, 240) and doc["mask"] == "cables_mask.png"
    assert set(doc["elapsed_ms"]) == {"segment", "instances", "total"}
    assert len(doc["instances"]) == 2
    for inst in doc["instances"]:
        assert {"points", "radius_px", "endpoints"} <= inst.keys()
        pts = np.array(inst["points"])
        assert pts.ndim == 2 and pts.shape[1] == 2 and len(pts) > 10
        assert np.allclose(inst["endpoints"], [pts[0], pts[-1]])
        assert 2.0 < inst["radius_px"] < 6.0
        assert (pts[:, 0] >= 0).all() and (pts[:, 0] < 320).all()
    assert (out / "cables_overlay.png").is_file()
    printed = json.loads(r.output.strip().splitlines()[-1])
    assert printed[0]["instances"] == doc["instances"]


def test_an_overlay_is_drawn_for_the_image_as_a_640_view_shows_it():
    # The same cables drawn on a 640×480 image and on a 1920×1440 one: the big overlay, viewed at 640×480, has
    # about as much drawn on it (the lines, dots and labels 3× as wide), not a third of it.
    from perception.annotate import draw_instances
    from perception.types import CableInstance

    t = np.linspace(0, 1, 200)[:, None]
    shares = []
    for k in (1, 3):
        rgb = np.full((480 * k, 640 * k, 3), 128, np.uint8)
        inst = [CableInstance(points=np.hstack([60 + 520 * t, 120 + 240 * t ** 2]) * k, radius_px=3.0 * k,
                              length_px=600.0 * k)]
        diff = np.abs(draw_instances(rgb, inst).astype(int) - rgb).max(axis=2)
        shares.append(float((diff > 64).mean()))  # at least half drawn (anti-aliased edges are a px either way)
    # measured 0.81: an anti-aliased edge is a px wide at either size, a third of one in the big image viewed
    # at 640×480; with the 640 view's sizes everywhere (the release before) 0.32
    assert 0.7 < shares[1] / shares[0] < 1.25


def test_perceive_dlo_with_the_learned_segmenter_and_a_blank_image(tmp_path):
    img = _photo(tmp_path / "a.png")
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((120, 160, 3), 255, np.uint8))
    out = tmp_path / "o"
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(img), str(blank), "--out", str(out), "--segmenter", "learned"])
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "blank.json").read_text())
    assert doc["instances"] == [] and doc["ok"] is False and "blank" in doc["reason"]
    m = cv2.imread(str(out / "blank_mask.png"), cv2.IMREAD_UNCHANGED)
    assert m.shape == (120, 160) and m.max() == 0
    assert json.loads((out / "a.json").read_text())["ok"] is True


def test_perceive_dlo_unreadable_image_is_one_line(tmp_path):
    bad = tmp_path / "notes.png"
    bad.write_text("not an image")
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(bad), "--out", str(tmp_path / "o"),
                                 "--segmenter", "classical"])
    assert r.exit_code == 1
    assert "notes.png" in r.output and "Traceback" not in r.output


def test_train_segmentation_rejects_bad_numbers_and_missing_renders(tmp_path):
    r = CliRunner().invoke(cli, ["train", "segmentation", "--epochs", "0", "--out", str(tmp_path)])
    assert r.exit_code != 0 and "--epochs" in r.output


def test_perceive_dlo_segmenter_default_is_auto_and_weights_imply_learned(tmp_path):
    from models.weights import DEFAULT_WEIGHTS

    img = _photo(tmp_path / "a.png")
    cv2.imwrite(str(tmp_path / "grain.png"), cv2.cvtColor(table_scene(150), cv2.COLOR_RGB2BGR))
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(img), str(tmp_path / "grain.png"), "--out", str(tmp_path / "d")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "d" / "a.json").read_text())["segmenter"] == "classical"  # a plain surface
    assert json.loads((tmp_path / "d" / "grain.json").read_text())["segmenter"] == "learned"
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(img), "--out", str(tmp_path / "w"),
                                 "--weights", str(DEFAULT_WEIGHTS)])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "w" / "a.json").read_text())["segmenter"] == "learned"
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(img), "--out", str(tmp_path / "x"),
                                 "--weights", str(DEFAULT_WEIGHTS), "--segmenter", "classical"])
    assert r.exit_code == 1 and "--weights" in r.output and "Traceback" not in r.output


def test_perceive_dlo_reads_thick_cables_at_the_width_given(tmp_path):
    rgb, _ = thick_scene(36)
    cv2.imwrite(str(tmp_path / "thick.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(tmp_path / "thick.png"), "--out", str(tmp_path / "o"),
                                 "--segmenter", "classical", "--cable-width", "36"])
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "o" / "thick.json").read_text())
    assert len(doc["instances"]) == 2 and all(abs(i["radius_px"] - 18) < 3.5 for i in doc["instances"])
    assert cv2.imread(str(tmp_path / "o" / "thick_mask.png"), cv2.IMREAD_UNCHANGED).shape == (480, 640)
    r = CliRunner().invoke(cli, ["perceive", "dlo", str(tmp_path / "thick.png"), "--out", str(tmp_path / "o"),
                                 "--cable-width", "0"])
    assert r.exit_code == 2 and "--cable-width" in r.output and "Traceback" not in r.output


def test_perceive_tip_reads_the_grasped_wire_and_its_tip(tmp_path):
    # A wire leaving the fingers at (150, 200), 10° below the image's x axis, its end at a known px.
    a = np.radians(10.0)
    centre = np.array([150.0, 200.0]) + np.arange(0.0, 161.0)[:, None] * np.array([np.cos(a), np.sin(a)])
    rgb = np.full((480, 640, 3), (185, 180, 175), np.uint8)
    cv2.polylines(rgb, [np.round(centre * 16).astype(np.int32).reshape(-1, 1, 2)], False, (40, 60, 150), 9,
                  cv2.LINE_AA, 4)
    img = tmp_path / "grip.png"
    cv2.imwrite(str(img), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["perceive", "tip", str(img), "--grasp", "150,200", "--out", str(out), "--overlay",
                                 "--segmenter", "classical"])
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "grip_tip.json").read_text())
    assert doc["ok"] and (doc["width"], doc["height"]) == (640, 480)
    cut_end = centre[-1] + 4.5 * np.array([np.cos(a), np.sin(a)])  # the 9 px line's round cap reaches 4.5 px on
    assert np.linalg.norm(np.array(doc["tip"]) - cut_end) < 1.5
    assert np.degrees(np.arccos(np.clip(np.dot(doc["direction"], [np.cos(a), np.sin(a)]), -1, 1))) < 1.5
    assert {"segment", "instances", "tip", "total"} == set(doc["elapsed_ms"])
    assert (out / "grip_tip.png").is_file() and "tip (" in r.output
    # Nothing leaves a grasp on the bare surface: a result that says so, not an error.
    r = CliRunner().invoke(cli, ["perceive", "tip", str(img), "--grasp", "400,400", "--out", str(out), "--json",
                                 "--segmenter", "classical"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output.strip().splitlines()[-1])[0]
    assert not doc["ok"] and "no wire leaves the grasp (400, 400)" in doc["reason"] and doc["tip"] is None
    # Bad options: one line naming the option.
    r = CliRunner().invoke(cli, ["perceive", "tip", str(img), "--grasp", "700,10", "--out", str(out)])
    assert r.exit_code != 0 and "--grasp 700,10: outside" in r.output
    r = CliRunner().invoke(cli, ["perceive", "tip", str(img), "--grasp", "150", "--out", str(out)])
    assert r.exit_code != 0 and "--grasp" in r.output and "X,Y" in r.output
    r = CliRunner().invoke(cli, ["perceive", "tip", str(img), "--grasp", "150,200", "--toward", "0,0", "--out",
                                 str(out)])
    assert r.exit_code != 0 and "--toward" in r.output
