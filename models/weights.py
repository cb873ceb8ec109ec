"""Weights I/O for the cable segmenter: one `.pt` file = state dict + architecture widths + training metadata.

The shipped weights live in this package (models/weights/cable_unet.pt, package data); `load_segmenter()` with no
path loads them. Files are loaded with `weights_only=True` (plain tensors and builtins, no pickled code).
"""

from __future__ import annotations

from pathlib import Path

import torch

from models.unet import CableUNet

DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "cable_unet.pt"


def save_segmenter(model: CableUNet, path: str | Path, meta: dict | None = None) -> Path:
    """Write `model` to `path` (parents created); `meta` (JSON-like: command, seed, val IoU…) is stored alongside."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    torch.save({"format": "harnesscell.cable_unet/1", "widths": list(model.widths), "state_dict": state,
                "meta": dict(meta or {})}, path)
    return path


def load_segmenter(path: str | Path | None = None) -> tuple[CableUNet, dict]:
    """Load a segmenter (eval mode, CPU) and its metadata; `path=None` → the weights shipped with the package.

    Raises FileNotFoundError / ValueError with the path in the message when the file is missing or not ours.
    """
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no segmenter weights (train them with `cell train segmentation`)")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != "harnesscell.cable_unet/1":
        raise ValueError(f"{path}: not a harnesscell cable segmenter file")
    model = CableUNet(tuple(blob["widths"]))
    model.load_state_dict(blob["state_dict"])
    model.eval()
    return model, dict(blob.get("meta", {}))
