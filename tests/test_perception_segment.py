"""perception.segment: bad images give reasons; both segmenters find a drawn cable."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from models.synth import sample_for_index
from models.unet import CableUNet
from perception.segment import LearnedSegmenter, check_image, is_grey, segment, segment_classical
from photos import thick_scene, thin_wire_scene


def _scene(bg=(235, 235, 230), colour=(200, 40, 30), width=9):
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = bg
    rng = np.random.default_rng(0)
    rgb = np.clip(rgb.astype(int) + rng.normal(0, 3, rgb.shape), 0, 255).astype(np.uint8)
    t = np.linspace(0, 1, 200)
    pts = np.stack([30 + 260 * t, 120 + 60 * np.sin(2 * np.pi * t)], axis=1)
    gt = np.zeros((240, 320), np.uint8)
    poly = np.round(pts).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(rgb, [poly], False, colour, width, cv2.LINE_AA)
    cv2.polylines(gt, [poly], False, 1, width)
    return rgb, gt.astype(bool)


def _iou(mask, gt):
    m = mask > 0
    return (m & gt).sum() / (m | gt).sum()


@pytest.mark.parametrize(
    "image, words",
    [
        (None, "no image"),
        (np.zeros((0, 0, 3), np.uint8), "empty"),
        (np.full((240, 320, 3), 255, np.uint8), "blank"),
        (np.zeros((240, 320, 3), np.float32), "dtype"),
        (np.full((240, 320, 3), np.nan, np.float32), "NaN"),
        (np.zeros((240, 320), np.uint8), "shape"),
        ("image.png", "numpy array"),
    ],
)
def test_bad_images_give_failures_with_reasons(image, words):
    assert words in check_image(image)
    for method in ("classical", "learned"):
        seg = LearnedSegmenter(CableUNet((4, 8))) if method == "learned" else None
        res = segment(image, method=method, segmenter=seg)
        assert not res.ok and words in res.reason and res.mask is None


def test_unknown_method_is_a_failure():
    res = segment(_scene()[0], method="magic")
    assert not res.ok and "magic" in res.reason


def test_classical_segmenter_on_a_plain_background():
    for bg, colour in (((235, 235, 230), (200, 40, 30)), ((60, 60, 70), (240, 220, 40)), ((180, 140, 90), (20, 20, 120))):
        rgb, gt = _scene(bg, colour)
        res = segment_classical(rgb)
        assert res.ok and res.mask.shape == gt.shape and res.mask.dtype == np.uint8
        assert set(np.unique(res.mask)) <= {0, 255}
        assert _iou(res.mask, gt) > 0.7


def test_learned_segmenter_with_the_shipped_weights():
    seg = LearnedSegmenter()
    assert seg.meta.get("val_iou", 0) > 0.4  # trained weights record their validation IoU (random: ≈ 0.05)
    rgb, gt = _scene(width=5)  # 5 px at the working resolution: a 640×480 photo's 10 px cable
    res = seg(rgb)
    assert res.ok and res.mask.shape == gt.shape and set(np.unique(res.mask)) <= {0, 255}
    assert _iou(res.mask, gt) > 0.7  # measured 0.87
    # A close-up's 9 px flat cable needs the coarser second pass (measured 0.90; the single pass finds its rim).
    rgb9, gt9 = _scene(width=9)
    assert _iou(LearnedSegmenter(scales=(1.0, 0.5))(rgb9).mask, gt9) > 0.7
    assert res.probability.shape == gt.shape and 0 <= res.probability.min() <= res.probability.max() <= 1
    # A held-out procedural scene at the working scale (upsampled ×2 as a photo would be).
    s = sample_for_index(12345, 7, 240, 320)
    big = cv2.resize(s.rgb, (640, 480), interpolation=cv2.INTER_LINEAR)
    gt2 = cv2.resize(s.mask, (640, 480), interpolation=cv2.INTER_NEAREST).astype(bool)
    res2 = seg(big)
    assert res2.ok and res2.mask.shape == (480, 640)
    if gt2.any():
        assert _iou(res2.mask, gt2) > 0.4


def test_a_scene_without_cables_gives_an_empty_mask_not_an_error():
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = (200, 200, 200)
    rgb[100:140, 100:200] = (40, 40, 160)  # a blob, not a cable
    res = segment_classical(rgb)
    assert res.ok and res.mask.max() == 0


def test_remove_thick_cuts_a_blob_off_a_cable():
    from perception.segment import remove_thick

    m = np.zeros((200, 300), np.uint8)
    cv2.line(m, (10, 100), (290, 100), 255, 7)  # a cable, 7 px wide
    cv2.rectangle(m, (120, 70), (180, 130), 255, -1)  # a 60 px gripper on top of it
    out = remove_thick(m, max_width_px=20)
    assert out[70:131, 120:181].max() == 0  # the blob is gone
    assert out[100, 20] == 255 and out[100, 280] == 255  # the cable on both sides stays
    assert np.array_equal(remove_thick(out, 20), out)  # nothing thick left: unchanged


def test_a_cables_drop_shadow_is_not_foreground():
    """A red cable 9 px wide with a soft shadow 5 px beside it: the mask keeps the cable, not the shadow."""
    bg = np.array([225, 228, 222], np.float32)
    rgb = np.broadcast_to(bg, (240, 320, 3)).copy()
    t = np.linspace(0, 1, 200)
    pts = np.stack([30 + 260 * t, 120 + 60 * np.sin(2 * np.pi * t)], axis=1)
    shade = np.zeros((240, 320), np.float32)
    cv2.polylines(shade, [np.round(pts + [0, 6]).astype(np.int32).reshape(-1, 1, 2)], False, 1.0, 9, cv2.LINE_AA)
    shade = cv2.GaussianBlur(shade, (0, 0), 2.0)
    rgb *= (1 - 0.35 * shade)[..., None]  # the surface in shadow: the same colour, darker
    rgb = np.clip(rgb + np.random.default_rng(1).normal(0, 2, rgb.shape), 0, 255).astype(np.uint8)
    gt = np.zeros((240, 320), np.uint8)
    poly = np.round(pts).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(rgb, [poly], False, (200, 40, 30), 9, cv2.LINE_AA)
    cv2.polylines(gt, [poly], False, 1, 9)
    with_shadow = segment_classical(rgb, shadow_residual=0.0).mask > 0
    without = segment_classical(rgb).mask > 0
    gt = gt.astype(bool)
    shadow_only = (shade > 0.3) & ~cv2.dilate(gt.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (with_shadow & shadow_only).sum() > 0.3 * shadow_only.sum()  # the shadow alone would be found …
    assert (without & shadow_only).sum() < 0.05 * shadow_only.sum()  # … and is cut away
    assert _iou(without, gt) > 0.8 > _iou(with_shadow, gt)


def test_in_a_grey_photo_a_grey_cable_is_kept_and_its_shadow_is_not():
    """A mono camera's photo: a grey cable at 0.6 of the board's brightness, its soft shadow at 0.75 or more.
    Without colour both are darker copies of the board; the cable is darker than a contact shadow gets."""
    board = np.full((240, 320), 200.0, np.float32)
    t = np.linspace(0, 1, 200)
    pts = np.stack([30 + 260 * t, 120 + 60 * np.sin(2 * np.pi * t)], axis=1)
    shade = np.zeros((240, 320), np.float32)
    cv2.polylines(shade, [np.round(pts + [0, 6]).astype(np.int32).reshape(-1, 1, 2)], False, 1.0, 9, cv2.LINE_AA)
    shade = cv2.GaussianBlur(shade, (0, 0), 2.0)
    board *= 1 - 0.25 * shade
    grey = np.clip(board + np.random.default_rng(1).normal(0, 2, board.shape), 0, 255).astype(np.uint8)
    poly = np.round(pts).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(grey, [poly], False, 120, 9, cv2.LINE_AA)
    gt = np.zeros((240, 320), np.uint8)
    cv2.polylines(gt, [poly], False, 1, 9)
    rgb = np.repeat(grey[..., None], 3, axis=2)
    assert is_grey(rgb) and not is_grey(_scene(bg=(225, 225, 220), colour=(25, 25, 25))[0])
    mask = segment_classical(rgb).mask > 0
    gt = gt.astype(bool)
    shadow_only = (shade > 0.3) & ~cv2.dilate(gt.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (mask & gt).sum() > 0.8 * gt.sum()  # the cable (the colour photo's rule took it for shadow) …
    assert (mask & shadow_only).sum() < 0.05 * shadow_only.sum()  # … and not its shadow
    colour_rule = segment_classical(rgb, grey_shadow_min_gain=0.5).mask > 0  # the gains a colour photo is read with
    assert (colour_rule & gt).sum() < 0.2 * gt.sum()


def test_a_black_cable_is_not_taken_for_a_shadow():
    rgb, gt = _scene(bg=(225, 225, 220), colour=(25, 25, 25))
    assert _iou(segment_classical(rgb).mask, gt) > 0.7


def test_a_wire_stub_entering_from_the_frame_is_kept_a_blob_of_its_shape_inside_is_not():
    """A wire sticking 50 px into a gripper camera's view from the bottom edge is 5× longer than wide; the same
    shape in the middle of the image is a compact blob (a screw, a label) and is dropped."""
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = (50, 48, 38)
    rgb[190:240, 150:160] = (230, 30, 20)  # from the bottom edge
    rgb[60:110, 60:70] = (230, 30, 20)  # the same bar, inside
    mask = segment_classical(rgb).mask > 0
    assert mask[195:240, 152:158].mean() > 0.9
    assert mask[60:110, 60:70].sum() == 0


def _fixed_probability(prob):
    """Stands in for the network: a module returning the logits of a fixed probability map whatever the input
    (the map is at the working resolution, 320×240 for a 640×480 image)."""
    import torch

    class Fixed(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("logits", torch.logit(torch.from_numpy(np.clip(prob, 1e-4, 1 - 1e-4)))[None, None])

        def forward(self, x):
            assert tuple(x.shape[2:]) == tuple(self.logits.shape[2:])
            return self.logits

    return Fixed()


def test_hysteresis_keeps_a_faint_stretch_of_a_cable_and_drops_a_faint_line_on_its_own():
    from perception.segment import LearnedSegmenter

    prob = np.zeros((240, 320), np.float32)
    prob[60:63, 20:300] = 0.9
    prob[60:63, 120:200] = 0.4  # a pale stretch of the same cable
    prob[150:153, 20:300] = 0.4  # a faint line touching nothing strong (texture, a seam)
    rgb = np.full((480, 640, 3), 200, np.uint8)
    rgb[::7] = 90  # not blank: check_image would refuse a constant image
    # (one pass: a fixed map is not a network reading the image, and its mirror would move the map)
    one_threshold = LearnedSegmenter(model=_fixed_probability(prob), low_threshold=0.5, mirrors=())(rgb)
    hysteresis = LearnedSegmenter(model=_fixed_probability(prob), low_threshold=0.3, mirrors=())(rgb)
    assert one_threshold.ok and hysteresis.ok
    n_one, _ = cv2.connectedComponents(one_threshold.mask, connectivity=8)
    n_hys, _ = cv2.connectedComponents(hysteresis.mask, connectivity=8)
    assert n_one - 1 == 2  # the cable in two pieces
    assert n_hys - 1 == 1  # one cable
    assert hysteresis.mask[122, 320] == 255  # the pale stretch (row 61, column 160 at the working scale)
    assert not hysteresis.mask[290:320].any()  # the faint line alone is not foreground



class _RedIsCable(torch.nn.Module):
    """A network that reads every pixel on its own (red → cable): an image's mirror gives the mirrored logits."""

    def forward(self, x):
        return 40.0 * (x[:, :1] - x[:, 1:2] - 0.3)


class _TopHalfIsCable(torch.nn.Module):
    """A network that does not read the image at all: the top half of any input is cable, the bottom half not."""

    def forward(self, x):
        logits = torch.full_like(x[:, :1], -4.0)
        logits[..., : x.shape[-2] // 2, :] = 4.0
        return logits


def test_mirrored_passes_are_mirrored_back_before_they_are_averaged():
    rgb = np.full((480, 640, 3), 90, np.uint8)
    cv2.line(rgb, (40, 60), (600, 400), (230, 40, 40), 9)  # a red cable from top left to bottom right
    cv2.line(rgb, (100, 420), (300, 420), (40, 200, 40), 9)  # a green one: not cable for this network
    one = LearnedSegmenter(model=_RedIsCable(), mirrors=())(rgb)
    for mirrors in (("v",), ("h",), ("h", "v")):
        both = LearnedSegmenter(model=_RedIsCable(), mirrors=mirrors)(rgb)
        # The red cable where it is, not also where its mirror image would be (a pass left mirrored would put
        # half its logit on the other diagonal).
        assert _iou(both.mask, one.mask > 0) > 0.98, mirrors
        assert both.mask[420, 500] == 0 and both.mask[60, 600] == 0
    # A mirror top to bottom meets the other half of the view; one left to right the same half.
    top = np.zeros((480, 640), bool)
    top[:240] = True
    assert _iou(LearnedSegmenter(model=_TopHalfIsCable(), mirrors=("h",))(rgb).mask, top) > 0.95
    assert not LearnedSegmenter(model=_TopHalfIsCable(), mirrors=("v",))(rgb).mask.any()  # +4 and −4: 0.5, not above


def test_a_mirror_that_is_not_h_or_v_is_refused():
    with pytest.raises(ValueError, match="'d' is not a mirror"):
        LearnedSegmenter(model=_RedIsCable(), mirrors=("d",))

def test_the_classical_segmenter_draws_a_thin_wires_borders_at_the_photos_resolution():
    # A 3 px wire is 1.5 px wide on the half-size copy the classical segmenter reads; enlarged back, its mask is a
    # coarse px too wide or off on either side. fine_mask tests the px beside that mask again at full size.
    rgb, truth, _ = thin_wire_scene(3.0)
    res = segment_classical(rgb)
    near = cv2.dilate(res.mask, np.ones((5, 5), np.uint8)) > 0
    assert res.fine_mask.shape == truth.shape and not (res.fine_mask.astype(bool) & ~near).any()
    coarse, fine = _iou(res.mask, truth), _iou(res.fine_mask, truth)
    assert fine > 0.85 and fine > coarse + 0.1  # measured: 0.91 against 0.74
    small = cv2.resize(rgb, (320, 240), interpolation=cv2.INTER_AREA)  # read at its own size: nothing to redraw
    assert segment_classical(small).fine_mask is None


def test_the_classical_segmenter_sees_the_same_view_at_any_resolution():
    # The plain-background scene as a 640×480 view and at 1920×1440: the cable is 14 px and then 42 px wide,
    # and at the bigger size wider than the 24 px limit taken as it stands (the scene would lose its cable);
    # the sizes are px of a 640-px view and scale up with a bigger image, so both give the same mask.
    rgb, gt = _scene(width=7)
    views = {side: cv2.resize(rgb, (side, side * 3 // 4), interpolation=cv2.INTER_CUBIC) for side in (640, 1920)}
    for side, view in views.items():
        mask = segment_classical(view).mask
        assert mask.shape == view.shape[:2]
        assert _iou(cv2.resize(mask, (320, 240), interpolation=cv2.INTER_AREA) > 127, gt) > 0.85
    assert _iou(segment_classical(views[1920], reference_side_px=0).mask[::6, ::6], gt) < 0.1


def test_the_learned_segmenter_reads_a_crop_at_the_reference_views_scale():
    # 36 px cables shrunk to 10 px in a 178×133 image: as a coarser view of a scene it is enlarged to the
    # working side and the cables are 18 px wide there, beyond what the network learned; as a cut from a
    # 640×480 view it is read at half its size, the cables 5 px wide, as in a photo.
    from perception.segment import default_segmenter

    rgb, curves = thick_scene(36)
    small = cv2.resize(rgb, (178, 133), interpolation=cv2.INTER_AREA)
    truth = np.zeros((133, 178), np.uint8)
    for c in curves:
        cv2.polylines(truth, [np.round(c * 178 / 640).astype(np.int32).reshape(-1, 1, 2)], False, 255, 10)
    seg = default_segmenter()
    as_view, as_crop = seg(small).mask > 0, seg(small, as_crop=True).mask > 0
    assert as_crop.shape == truth.shape
    assert (as_crop & (truth > 0)).sum() > 0.7 * (truth > 0).sum()
    assert (as_crop & (truth == 0)).sum() < 0.15 * as_crop.sum()
    assert (as_view & (truth > 0)).sum() < 0.3 * (truth > 0).sum()
