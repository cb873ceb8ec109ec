"""Shared fixtures: every test gets its own $CELL_HOME; rendering is headless."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_collection_finish(session):
    """Once MuJoCo has made an EGL context, a later ``import triton`` (torch.optim pulls it in through
    torch._dynamo) segfaults the process. Tests render in-process and later tests train models, so when the
    collected tests use torch, load its compiler now, before any test renders."""
    import sys

    if "torch" in sys.modules:
        import torch._dynamo  # noqa: F401


@pytest.fixture(autouse=True)
def cell_home(tmp_path, monkeypatch):
    """Point $CELL_HOME (data dir: cell.db, artifacts) at a fresh temporary directory."""
    home = tmp_path / "cell_home"
    monkeypatch.setenv("CELL_HOME", str(home))
    return home
