"""Validation of a real device's options (the keys of its cell-config entry besides ``type``).

Each real device module declares a pydantic model with ``extra="forbid"``; `parse_options` validates an
entry against it and turns every problem into one line naming the config file and the key
(``recipes/cells/x.yaml: robot.host: …``), joined into one `ConfigError`. Placeholders — values written
as ``<…>`` in a shipped config, such as ``host: "<robot IP>"`` — are refused with a line saying what to set.
"""

from __future__ import annotations

import re
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from cell.config import CellConfig, DeviceSpec
from cell.errors import ConfigError, validation_lines

M = TypeVar("M", bound=BaseModel)
_PLACEHOLDER = re.compile(r"^<.*>$")


def is_placeholder(value: Any) -> bool:
    return isinstance(value, str) and bool(_PLACEHOLDER.match(value.strip()))


def _placeholders(value: Any, path: str) -> list[tuple[str, str]]:
    if is_placeholder(value):
        return [(path, value)]
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _placeholders(v, f"{path}.{k}")]
    if isinstance(value, (list, tuple)):
        return [p for i, v in enumerate(value) for p in _placeholders(v, f"{path}.{i}")]
    return []


def where(config: CellConfig) -> str:
    return str(config.path) if config.path else f"cell {config.name!r}"


def parse_options(model: type[M], spec: DeviceSpec, config: CellConfig, key: str) -> M:
    """The device entry ``key`` of ``config`` validated by ``model``; ConfigError with one line per problem."""
    data = {"type": spec.type, **spec.options()}
    holes = _placeholders(data, key)
    if holes:
        raise ConfigError("\n".join(
            f"{where(config)}: {k}: {v} is a placeholder; set it for your cell (see docs/hardware.md)"
            for k, v in holes))
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError("\n".join(validation_lines(e, where(config), key, model, f"a {spec.type!r} device"))) from None
