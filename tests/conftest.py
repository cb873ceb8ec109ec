"""Shared fixtures: every test gets its own $CELL_HOME; rendering is headless."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True)
def cell_home(tmp_path, monkeypatch):
    """Point $CELL_HOME (data dir: cell.db, artifacts) at a fresh temporary directory."""
    home = tmp_path / "cell_home"
    monkeypatch.setenv("CELL_HOME", str(home))
    return home
