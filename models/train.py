"""Training loop of the cable segmenter: procedural scenes (models.synth) mixed with any rendered frames given.

Reproducible: the network init, the sample order and every procedural sample derive from one seed; rendered
frames (arrays passed in by the caller — e.g. simulator renders made on the cell side) are augmented with a
generator seeded from the same seed. Loss = BCE + soft Dice (Dice keeps thin cables from being drowned by the
background). The validation IoU (threshold 0.5) is computed after every epoch on a fixed held-out set; the
best epoch's weights are kept. Progress is reported through callbacks so the caller can draw a progress bar.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from models.synth import sample_for_index
from models.unet import CableUNet
from models.weights import save_segmenter


@dataclass
class TrainConfig:
    """Training budget and shape. Sizes in pixels at the segmenter's working resolution (photo / 2)."""

    seed: int = 0
    epochs: int = 10
    samples_per_epoch: int = 1600
    batch_size: int = 8
    crop: int = 192
    lr: float = 3e-3
    widths: tuple[int, ...] = (8, 16, 32, 48, 64)
    val_samples: int = 96
    render_fraction: float = 0.3  # share of each batch drawn from rendered frames, when any are given
    threads: int = 2
    time_budget_s: float | None = None  # stop after the epoch that crosses it (the best weights are kept)
    init_weights: str | None = None  # start from these weights (fine-tuning) instead of a random init


@dataclass
class EpochReport:
    epoch: int
    train_loss: float
    val_iou: float
    val_iou_renders: float | None
    seconds: float


@dataclass
class TrainResult:
    best_epoch: int
    best_val_iou: float
    weights_path: Path
    epochs: list[EpochReport] = field(default_factory=list)


def augment_frame(rng: np.random.Generator, rgb: np.ndarray, mask: np.ndarray, crop: int) -> tuple[np.ndarray, np.ndarray]:
    """Random scale/crop/flip/colour/noise of one rendered frame (RGB uint8, mask {0,1}) to crop×crop."""
    h, w = mask.shape
    s = rng.uniform(0.4, 0.7)  # full-size render → working resolution (≈0.5) with scale jitter
    nh, nw = max(crop, int(h * s)), max(crop, int(w * s))
    rgb = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
    mask = cv2.resize(mask.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST)
    y0, x0 = int(rng.integers(0, nh - crop + 1)), int(rng.integers(0, nw - crop + 1))
    rgb, mask = rgb[y0:y0 + crop, x0:x0 + crop], mask[y0:y0 + crop, x0:x0 + crop]
    if rng.random() < 0.5:
        rgb, mask = rgb[:, ::-1], mask[:, ::-1]
    k = int(rng.integers(0, 4))
    rgb, mask = np.rot90(rgb, k), np.rot90(mask, k)
    img = rgb.astype(np.float32) * rng.uniform(0.7, 1.3) * rng.uniform(0.9, 1.1, 3) + rng.uniform(-25, 25)
    img += rng.normal(0, rng.uniform(0, 8), img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), np.ascontiguousarray(mask)


def _to_tensor(rgbs: Sequence[np.ndarray], masks: Sequence[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    x = torch.from_numpy(np.stack(rgbs)).permute(0, 3, 1, 2).float().div_(255.0)
    y = torch.from_numpy(np.stack(masks)).unsqueeze(1).float()
    return x, y


def _loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = torch.sigmoid(logits)
    inter = (p * target).sum(dim=(1, 2, 3))
    dice = 1 - (2 * inter + 1) / (p.sum(dim=(1, 2, 3)) + target.sum(dim=(1, 2, 3)) + 1)
    return bce + dice.mean()


@torch.inference_mode()
def evaluate_iou(model: CableUNet, rgbs: Sequence[np.ndarray], masks: Sequence[np.ndarray], batch: int = 16) -> float:
    """Pooled foreground IoU (Σ intersection / Σ union over the set) at probability 0.5."""
    model.eval()
    inter = union = 0
    for i in range(0, len(rgbs), batch):
        x, y = _to_tensor(rgbs[i:i + batch], masks[i:i + batch])
        pred = model(x) > 0
        t = y > 0.5
        inter += int((pred & t).sum())
        union += int((pred | t).sum())
    return inter / union if union else 1.0


def train_segmenter(
    cfg: TrainConfig,
    out_dir: str | Path,
    renders: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    val_renders: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    on_step: Callable[[int, int, float], None] | None = None,
    on_epoch: Callable[[EpochReport], None] | None = None,
    meta: dict | None = None,
) -> TrainResult:
    """Train from scratch; write `out_dir/checkpoint_epochNN.pt` each epoch and `out_dir/best.pt`.

    renders / val_renders: (rgb H×W×3 uint8, mask H×W {0,1}) full-size frames with exact masks, mixed into the
    batches at `cfg.render_fraction` / evaluated separately. on_step(step, total_steps, loss) and
    on_epoch(report) are progress callbacks.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(max(1, cfg.threads))
    rng = np.random.default_rng([cfg.seed, 7])
    if cfg.init_weights:
        from models.weights import load_segmenter

        model, _ = load_segmenter(cfg.init_weights)
    else:
        model = CableUNet(cfg.widths)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=1e-4)
    steps_per_epoch = max(1, cfg.samples_per_epoch // cfg.batch_size)
    total = steps_per_epoch * cfg.epochs
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=total, pct_start=0.1)

    # Held-out procedural validation set: a different seed stream, larger images than the crops.
    val = [sample_for_index(cfg.seed + 1_000_003, i, 240, 320) for i in range(cfg.val_samples)]
    val_rgb, val_mask = [s.rgb for s in val], [s.mask for s in val]
    vr_rgb, vr_mask = [], []
    for rgb, m in val_renders:
        h, w = m.shape
        vr_rgb.append(cv2.resize(rgb, (w // 2, h // 2), interpolation=cv2.INTER_AREA))
        vr_mask.append(cv2.resize(m.astype(np.uint8), (w // 2, h // 2), interpolation=cv2.INTER_NEAREST))

    result = TrainResult(best_epoch=-1, best_val_iou=-1.0, weights_path=out_dir / "best.pt")
    t_start = time.perf_counter()
    step = 0
    for epoch in range(cfg.epochs):
        t0 = time.perf_counter()
        model.train()
        losses = []
        for b in range(steps_per_epoch):
            rgbs, masks = [], []
            for k in range(cfg.batch_size):
                if renders and rng.random() < cfg.render_fraction:
                    rgb, m = renders[int(rng.integers(0, len(renders)))]
                    r, mm = augment_frame(rng, rgb, m, cfg.crop)
                else:
                    s = sample_for_index(cfg.seed, (epoch * steps_per_epoch + b) * cfg.batch_size + k,
                                         cfg.crop, cfg.crop)
                    r, mm = s.rgb, s.mask
                rgbs.append(r)
                masks.append(mm)
            x, y = _to_tensor(rgbs, masks)
            loss = _loss(model(x), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            losses.append(float(loss.detach()))
            if on_step:
                on_step(step, total, losses[-1])
        val_iou = evaluate_iou(model, val_rgb, val_mask)
        val_r = evaluate_iou(model, vr_rgb, vr_mask) if vr_rgb else None
        rep = EpochReport(epoch + 1, float(np.mean(losses)), val_iou, val_r, time.perf_counter() - t0)
        result.epochs.append(rep)
        score = val_iou if val_r is None else 0.5 * (val_iou + val_r)
        info = {**(meta or {}), "seed": cfg.seed, "epoch": epoch + 1, "val_iou": val_iou,
                "init": cfg.init_weights,
                "val_iou_renders": val_r, "train_samples": (epoch + 1) * steps_per_epoch * cfg.batch_size,
                "renders": len(renders)}
        save_segmenter(model, out_dir / f"checkpoint_epoch{epoch + 1:02d}.pt", info)
        if score > result.best_val_iou:
            result.best_val_iou, result.best_epoch = score, epoch + 1
            save_segmenter(model, result.weights_path, info)
        if on_epoch:
            on_epoch(rep)
        if cfg.time_budget_s is not None and time.perf_counter() - t_start > cfg.time_budget_s:
            break
        if not math.isfinite(rep.train_loss):
            break
    return result
