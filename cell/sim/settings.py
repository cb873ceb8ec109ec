"""The ``sim:`` block of a cell config and the ``type: sim`` device options, as validated pydantic models.

Nominal values live here; `cell.sim.randomize` replaces some of them by samples drawn from the ranges of
``sim.randomize`` (a range ``[lo, hi]`` with lo == hi pins a value). Units: metres, kilograms, seconds,
pascals, degrees only where the key says ``_deg``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cell.errors import ConfigError, validation_lines

Range = tuple[float, float]
RGB = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ConnectorSettings(_Strict):
    """A rigid connector housing on the cable's free end (used by the connector skills)."""

    size: tuple[float, float, float] = (0.015, 0.010, 0.008)  # length along the cable, width, height (m)
    mass: float = Field(0.002, gt=0)
    rgba: tuple[float, float, float, float] = (0.95, 0.95, 0.9, 1.0)


class CableSettings(_Strict):
    length: float = Field(0.4, gt=0.05, le=1.0, description="m")
    diameter: float = Field(0.002, gt=0.0002, le=0.01, description="m")
    vertices: int = Field(41, ge=5, le=101, description="flex vertices along the cable (first two pinned)")
    linear_density: float = Field(0.0125, gt=0, description="kg/m for a 2 mm wire; scales with diameter²")
    young: float = Field(1e9, gt=0, description="Pa; bending stiffness ∝ young · diameter⁴")
    friction: float = Field(0.6, ge=0)
    rgb: RGB = (0.85, 0.12, 0.08)
    curvature: float = Field(0.0, description="in-plane curvature of the rest shape on the table (1/m)")
    tip_bend_deg: float = Field(0.0, ge=-120, le=120, description="plastic in-plane bend at the tip (degrees)")
    tip_bend_length: float = Field(0.02, gt=0, description="length over which the tip bend is spread (m)")
    connector: ConnectorSettings | None = None


class TerminalSettings(_Strict):
    """A terminal block whose hole entry is the cell frame ``hole_<name>`` (z into the hole, x up)."""

    hole_size: float = Field(0.005, gt=0.001, description="square hole side (m)")
    hole_depth: float = Field(0.015, gt=0.002, description="m")
    wall: float = Field(0.008, gt=0.001, description="wall thickness around the hole (m)")
    screw_radius: float = Field(0.0015, gt=0)
    screw_depth: float = Field(0.008, gt=0, description="screw axis distance from the entry face (m)")
    screw_intrusion: float = Field(0.001, ge=0, description="how far the screw tip reaches into the hole (m)")
    secure_depth: float = Field(0.005, gt=0, description="tip depth needed for `secure` to clamp the wire (m)")
    rgb: RGB = (0.15, 0.35, 0.75)


class RandomizeSettings(_Strict):
    """Sampling ranges ([lo, hi], uniform). A key left out keeps the nominal value."""

    cable_length: Range | None = None
    cable_diameter: Range | None = None
    cable_young: Range | None = None
    cable_curvature: Range | None = None
    tip_bend_deg: Range | None = None
    cable_rgb: bool = False  # a random saturated colour
    table_rgb: bool = False  # a random dark table colour
    table_texture: bool = False  # a random checker / gradient texture instead of a flat colour
    light_intensity: Range | None = None  # multiplies the nominal light
    light_offset: Range | None = None  # m, xy displacement of the key light
    camera_noise_std: Range | None = None  # grey levels (0–255) of Gaussian pixel noise

    @model_validator(mode="after")
    def _ordered(self) -> "RandomizeSettings":
        for name, value in self:
            if isinstance(value, tuple) and value[0] > value[1]:
                raise ValueError(f"randomize.{name}: low end {value[0]} is above the high end {value[1]}")
        return self


class RenderSettings(_Strict):
    shadows: bool = False
    offsamples: int = Field(0, ge=0, le=16, description="multisampling of offscreen renders")
    headlight: float = Field(0.25, ge=0, le=1, description="headlight diffuse intensity")


class SimSettings(_Strict):
    timestep: float = Field(0.002, gt=0, le=0.01, description="physics step (s)")
    realtime: bool = Field(False, description="pace the clock to wall time (for watching)")
    table_rgb: RGB = (0.22, 0.24, 0.27)
    light_intensity: float = Field(0.7, gt=0)
    camera_noise_std: float = Field(0.0, ge=0, description="grey levels")
    cable: CableSettings = Field(default_factory=CableSettings)
    cable_count: int = Field(1, ge=1, le=4, description="wires in the warehouse, side by side (cable0, cable1, …)")
    cable_spacing: float = Field(0.04, gt=0.005, description="m between neighbouring clamps, along warehouse y")
    terminals: dict[str, TerminalSettings] = Field(default_factory=lambda: {"terminal_1": TerminalSettings()})
    randomize: RandomizeSettings = Field(default_factory=RandomizeSettings)
    render: RenderSettings = Field(default_factory=RenderSettings)
    settle_time: float = Field(0.3, ge=0, description="physics seconds run at open so the cable rests")


class SimRobotOptions(_Strict):
    type: Literal["sim"] = "sim"
    tcp_offset: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.15, 0.0, 0.0, 0.0)
    q_start: tuple[float, float, float, float, float, float] | None = None
    start_pose: str = Field("home", description="named pose the TCP starts at")
    protective_stop_force: float = Field(80.0, gt=0, description="N at the TCP that trigger a protective stop")
    path_check_samples: int = Field(25, ge=2, description="IK checks along a move_l path")


class SimGripperOptions(_Strict):
    type: Literal["sim"] = "sim"
    max_width: float = Field(0.05, gt=0, le=0.1, description="stroke (m)")
    start_width: float | None = None


class SimCameraOptions(_Strict):
    type: Literal["sim"] = "sim"
    width: int = Field(640, ge=16, le=1920)
    height: int = Field(480, ge=16, le=1440)
    fovy: float = Field(60.0, gt=5, lt=170, description="vertical field of view (degrees)")
    frame: str | None = Field(None, description="named cell frame giving T_base_cam (fixed cameras)")
    T_tcp_cam: tuple[float, float, float, float, float, float] | None = Field(
        None, description="hand-eye transform of an eye-in-hand camera (UR pose vector, OpenCV camera axes)")
    depth: bool = True

    @model_validator(mode="after")
    def _mount(self) -> "SimCameraOptions":
        if (self.frame is None) == (self.T_tcp_cam is None):
            raise ValueError("a sim camera needs exactly one of `frame:` (fixed) or `T_tcp_cam:` (eye-in-hand)")
        return self


def parse(model: type[BaseModel], data: dict[str, Any], where: str, key: str) -> Any:
    """Validate ``data``, the config's ``key``, into ``model``; every problem as a one-line
    ``where: key.path: message`` in a ConfigError."""
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError("\n".join(validation_lines(e, where, key, model))) from None
