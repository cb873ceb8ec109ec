"""Device factories: a cell config → an open `Cell`.

A config whose robot is ``type: sim`` opens the whole simulated cell (robot, gripper, cameras, operator and
clock share one MuJoCo world, `cell.devices.sim`). Otherwise each device is built by the module named by its
type, imported only here and only when used, so a sim run never needs depthai or a robot:

    ur → cell.devices.ur · robotiq → cell.devices.robotiq · oak → cell.devices.oak · replay → cell.devices.replay

Each such module exposes ``build(spec: DeviceSpec, config: CellConfig, ...)``.
"""

from __future__ import annotations

import importlib

from cell.config import CellConfig, DeviceSpec
from cell.devices.base import Camera, Cell, Clock, Frame, Gripper, Operator, Robot
from cell.errors import ConfigError

__all__ = ["Camera", "Cell", "Clock", "Frame", "Gripper", "Operator", "Robot", "open_cell"]

_REAL_MODULES = {"ur": "cell.devices.ur", "robotiq": "cell.devices.robotiq", "oak": "cell.devices.oak",
                 "replay": "cell.devices.replay", "console": "cell.devices.console"}


def _module(spec: DeviceSpec, key: str, config: CellConfig):
    name = _REAL_MODULES.get(spec.type)
    if name is None:
        raise ConfigError(f"{config.path or config.name}: {key}.type: unknown device type {spec.type!r}; "
                          f"use one of: sim, {', '.join(_REAL_MODULES)}")
    return importlib.import_module(name)


def open_cell(config: CellConfig, seed: int = 0) -> Cell:
    """Open every device of ``config`` (connected, ready). A sim cell's world is seeded with ``seed``."""
    if config.is_sim:
        from cell.devices import sim

        return sim.open_sim_cell(config, seed)
    from cell.devices.realtime import RealClock

    robot = _module(config.robot, "robot", config).build(config.robot, config)
    gripper = _module(config.gripper, "gripper", config).build(config.gripper, config, robot=robot)
    cameras = {name: _module(spec, f"cameras.{name}", config).build(spec, config, name=name, robot=robot)
               for name, spec in config.cameras.items()}
    operator = _module(config.operator, "operator", config).build(config.operator, config)
    return Cell(config=config, robot=robot, gripper=gripper, cameras=cameras, operator=operator,
                clock=RealClock())
