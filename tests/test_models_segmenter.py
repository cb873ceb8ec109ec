"""models: procedural data is reproducible and exact, the U-Net's shapes, weights I/O, a 1-step training smoke."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from models.synth import motion_blur_kernel, sample_for_index
from models.train import TrainConfig, augment_frame, evaluate_iou, train_segmenter
from models.unet import CableUNet
from models.weights import load_segmenter, save_segmenter


def test_procedural_samples_are_reproducible_and_masks_are_binary():
    a = sample_for_index(3, 11, 96, 128)
    b = sample_for_index(3, 11, 96, 128)
    c = sample_for_index(3, 12, 96, 128)
    assert a.rgb.shape == (96, 128, 3) and a.rgb.dtype == np.uint8
    assert a.mask.shape == (96, 128) and set(np.unique(a.mask)) <= {0, 1}
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.mask, b.mask)
    assert not np.array_equal(a.rgb, c.rgb)


def test_masks_mark_the_drawn_cables():
    # Over many samples, mask pixels lie near the recorded centrelines (within the widest cable's half-width).
    near = total = 0
    for i in range(20):
        s = sample_for_index(0, i, 96, 96)
        ys, xs = np.nonzero(s.mask)
        if not len(ys) or not s.centrelines:
            continue
        pts = np.concatenate(s.centrelines)
        d = np.sqrt(((np.stack([xs, ys], 1)[:, None, :] - pts[None]) ** 2).sum(-1)).min(1)
        near += int((d <= 6.0).sum())
        total += len(d)
    assert total > 0 and near / total > 0.99


def test_unet_keeps_the_input_size():
    net = CableUNet((4, 8, 8))
    for h, w in ((64, 64), (50, 77)):
        assert net(torch.rand(2, 3, h, w)).shape == (2, 1, h, w)


def test_weights_round_trip(tmp_path):
    net = CableUNet((4, 8))
    path = save_segmenter(net, tmp_path / "w.pt", {"val_iou": 0.5})
    net2, meta = load_segmenter(path)
    x = torch.rand(1, 3, 32, 32)
    net.eval()
    assert torch.allclose(net(x), net2(x))
    assert meta["val_iou"] == 0.5
    with pytest.raises(FileNotFoundError, match="no segmenter weights"):
        load_segmenter(tmp_path / "missing.pt")
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a harnesscell"):
        load_segmenter(tmp_path / "other.pt")


def test_training_loop_smoke(tmp_path):
    cfg = TrainConfig(seed=1, epochs=1, samples_per_epoch=2, batch_size=2, crop=32, widths=(4, 8), val_samples=2,
                      threads=1)
    rng = np.random.default_rng(0)
    frame = (rng.integers(0, 255, (80, 100, 3), dtype=np.uint8), (rng.random((80, 100)) > 0.9).astype(np.uint8))
    steps, epochs = [], []
    res = train_segmenter(cfg, tmp_path, renders=[frame], val_renders=[frame],
                          on_step=lambda s, t, l: steps.append((s, t, l)), on_epoch=epochs.append)
    assert steps == [(1, 1, pytest.approx(steps[0][2]))] and np.isfinite(steps[0][2])
    assert len(epochs) == 1 and 0.0 <= epochs[0].val_iou <= 1.0 and epochs[0].val_iou_renders is not None
    assert (tmp_path / "checkpoint_epoch01.pt").is_file() and res.weights_path.is_file()
    _, meta = load_segmenter(res.weights_path)
    assert meta["epoch"] == 1 and meta["seed"] == 1
    # Fine-tuning starts from the given weights (same architecture, recorded in the metadata).
    cfg2 = TrainConfig(seed=2, epochs=1, samples_per_epoch=2, batch_size=2, crop=32, widths=(16, 16), val_samples=2,
                       threads=1, init_weights=str(res.weights_path))
    res2 = train_segmenter(cfg2, tmp_path / "ft")
    net2, meta2 = load_segmenter(res2.weights_path)
    assert net2.widths == (4, 8) and meta2["init"] == str(res.weights_path)


def test_augment_frame_and_iou():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    mask = np.zeros((120, 160), np.uint8)
    mask[50:60] = 1
    r, m = augment_frame(rng, rgb, mask, 48)
    assert r.shape == (48, 48, 3) and m.shape == (48, 48) and set(np.unique(m)) <= {0, 1}

    class Const(torch.nn.Module):
        def __init__(self, target):
            super().__init__()
            self.t = torch.from_numpy(target).float()[None, None] * 2 - 1

        def forward(self, x):
            return self.t.expand(x.shape[0], 1, -1, -1)

    assert evaluate_iou(Const(mask), [rgb], [mask]) == 1.0
    half = mask.copy()
    half[55:60] = 0
    assert evaluate_iou(Const(half), [rgb], [mask]) == pytest.approx(0.5)


def test_the_inference_copy_gives_the_trained_models_logits():
    from models.unet import for_inference

    torch.manual_seed(0)
    model = CableUNet((4, 8, 12))
    # Non-trivial BatchNorm statistics, as after training (a fresh BN is the identity and would hide a bad fold).
    for bn in (m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)):
        bn.running_mean.uniform_(-0.5, 0.5)
        bn.running_var.uniform_(0.5, 2.0)
        bn.weight.data.uniform_(0.5, 1.5)
        bn.bias.data.uniform_(-0.2, 0.2)
    model.eval()
    fast = for_inference(model)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fast.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())  # the original is left alone
    x = torch.rand(2, 3, 37, 50)
    with torch.inference_mode():
        ref = model(x)
        out = fast(x.contiguous(memory_format=torch.channels_last))
    assert torch.allclose(ref, out, atol=1e-4)


@pytest.mark.parametrize("length", [3, 4, 5, 6])
@pytest.mark.parametrize("angle", [0.0, 33.0, 90.0, 151.0])
def test_motion_blur_smears_a_photo_without_moving_it(length, angle):
    import cv2

    img = np.zeros((41, 41), np.float32)
    img[20, 20] = 1.0
    out = cv2.filter2D(img, -1, motion_blur_kernel(length, angle))
    yy, xx = np.mgrid[0:41, 0:41]
    assert out.sum() == pytest.approx(1.0, abs=1e-5)
    assert (out * xx).sum() == pytest.approx(20.0, abs=1e-4) and (out * yy).sum() == pytest.approx(20.0, abs=1e-4)
    # … and it smears along the angle: the spread along the line grows with the length, across it stays small
    a = np.radians(angle)
    along = (xx - 20) * np.cos(a) - (yy - 20) * np.sin(a)  # OpenCV's angle turns counter-clockwise on screen
    across = (xx - 20) * np.sin(a) + (yy - 20) * np.cos(a)
    assert np.sqrt((out * along**2).sum()) > 0.25 * length > np.sqrt((out * across**2).sum())
