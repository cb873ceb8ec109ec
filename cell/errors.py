"""Typed exceptions of the cell. Only `cell.cli` and `cell.ui` turn them into user text.

Each error's ``str()`` is one line that names the file, key or device and says what to do.
"""

from __future__ import annotations

from typing import Any


class CellError(Exception):
    """Base of every error harnesscell raises on purpose."""


class ConfigError(CellError):
    """A cell config (cells/*.yaml) is missing, malformed or incomplete."""


class RecipeError(CellError):
    """A recipe failed validation. ``errors`` holds every ``FILE:LINE: key.path: what`` line."""

    def __init__(self, errors: list[str]):
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


class DeviceError(CellError):
    """A device failed (connection lost, fault reported, no answer). Puts the cell in `faulted`."""

    def __init__(self, device: str, message: str):
        self.device = device
        super().__init__(f"{device}: {message}")


class DeviceTimeout(DeviceError):
    """A device did not answer within its deadline."""


class SafetyError(CellError):
    """A command was refused by `cell.safety` (outside the workspace, too fast, too strong)."""


class UnreachableError(SafetyError):
    """A pose has no inverse-kinematics solution within the joint limits."""


class EmergencyStop(CellError):
    """The cell was e-stopped; it must be reset before anything moves again."""


class LifecycleError(CellError):
    """An illegal cell state transition (e.g. start while estopped)."""


def validation_lines(error: Any, where: str, key: str = "", model: Any = None, kind: str = "") -> list[str]:
    """One ``where: key.path: what`` line per problem of a pydantic ``ValidationError``.

    ``key`` is the path of the validated data in its file (its problems' paths follow it); pydantic's "Value
    error, " prefix goes, and an unknown top-level key is answered with the keys ``model`` allows (``kind``
    names what the data is, e.g. "a 'robotiq' device")."""
    lines = []
    for err in error.errors():
        loc = [str(x) for x in err["loc"]]
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden" and model is not None and len(loc) == 1:
            msg = f"unknown key{' for ' + kind if kind else ''}; allowed: {', '.join(model.model_fields)}"
        path = ".".join([key, *loc] if key else loc)
        lines.append(f"{where}: {path}: {msg}" if path else f"{where}: {msg}")
    return lines
