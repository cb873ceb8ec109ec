"""Randomisation of the simulated cell: sampler objects driven by one seeded numpy Generator.

`sample_scene(settings, rng)` returns the resolved settings the scene is built from and ``sampled``, a flat
dict of every value that was drawn (recorded with each run as ``cell.truth.sampled``). Each sampler takes the
generator explicitly; the order of draws is fixed, so one seed always gives the same scene. A range with
lo == hi draws nothing random but is still recorded.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from typing import Any

import numpy as np

from cell.sim.settings import CableSettings, SimSettings


@dataclass
class TableLook:
    rgb1: tuple[float, float, float]
    rgb2: tuple[float, float, float]
    texture: str  # "flat" | "checker" | "gradient"


@dataclass
class Lighting:
    intensity: float
    offset: tuple[float, float]  # xy of the key light from its nominal place (m)


@dataclass
class SceneSample:
    """The settings a scene is built from, after sampling, and the record of what was sampled.

    ``settings.cable`` is the first wire (cable0); ``cables`` holds every wire of the warehouse."""

    settings: SimSettings
    table: TableLook
    lighting: Lighting
    camera_noise_std: float
    sampled: dict[str, Any]
    cables: list[CableSettings]

#: Colours of the further wires when cable colours are not randomised (distinct, saturated).
PALETTE = ((0.10, 0.35, 0.90), (0.95, 0.80, 0.10), (0.10, 0.75, 0.30))


def _uniform(rng: np.random.Generator, rng_range: tuple[float, float]) -> float:
    lo, hi = rng_range
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


class CableSampler:
    """Cable length, diameter, stiffness, rest-shape curvature, tip bend and colour, per wire.

    Further wires (``cable_count`` > 1) share the first wire's curvature, so their arcs run parallel and never
    overlap at the start; everything else is drawn per wire."""

    KEYS = (("cable_length", "length"), ("cable_diameter", "diameter"), ("cable_young", "young"),
            ("cable_curvature", "curvature"), ("tip_bend_deg", "tip_bend_deg"))

    def sample_one(self, s: SimSettings, rng: np.random.Generator, index: int, first: CableSettings | None):
        r = s.randomize
        cable = s.cable.model_copy()
        if index > 0 and not r.cable_rgb:
            cable.rgb = PALETTE[(index - 1) % len(PALETTE)]
        for key, attr in self.KEYS:
            rr = getattr(r, key)
            if first is not None and attr == "curvature":
                cable.curvature = first.curvature
            elif rr is not None:
                setattr(cable, attr, _uniform(rng, rr))
        if r.cable_rgb:
            hue = float(rng.uniform(0, 1))
            cable.rgb = tuple(float(c) for c in colorsys.hsv_to_rgb(hue, float(rng.uniform(0.75, 1.0)),
                                                                     float(rng.uniform(0.7, 1.0))))
        return cable

    def sample(self, s: SimSettings, rng: np.random.Generator, out: dict[str, Any]) -> list[CableSettings]:
        cables: list[CableSettings] = []
        for i in range(s.cable_count):
            cables.append(self.sample_one(s, rng, i, cables[0] if cables else None))
        c0 = cables[0]
        out.update(cable_length=c0.length, cable_diameter=c0.diameter, cable_young=c0.young,
                   cable_curvature=c0.curvature, tip_bend_deg=c0.tip_bend_deg, cable_rgb=list(c0.rgb))
        if len(cables) > 1:
            out["cables"] = [{"length": c.length, "diameter": c.diameter, "young": c.young,
                              "curvature": c.curvature, "tip_bend_deg": c.tip_bend_deg, "rgb": list(c.rgb)}
                             for c in cables]
        return cables


class TableSampler:
    """Table colour and texture (dark, so the cable stands out, as on the real bench)."""

    def sample(self, s: SimSettings, rng: np.random.Generator, out: dict[str, Any]) -> TableLook:
        rgb1 = tuple(s.table_rgb)
        if s.randomize.table_rgb:
            hue = float(rng.uniform(0, 1))
            rgb1 = tuple(float(c) for c in colorsys.hsv_to_rgb(hue, float(rng.uniform(0.0, 0.4)),
                                                                float(rng.uniform(0.12, 0.35))))
        texture = "flat"
        rgb2 = rgb1
        if s.randomize.table_texture:
            texture = ("flat", "checker", "gradient")[int(rng.integers(0, 3))]
            shade = float(rng.uniform(0.7, 1.3))
            rgb2 = tuple(float(np.clip(c * shade, 0, 1)) for c in rgb1)
        out.update(table_rgb=list(rgb1), table_rgb2=list(rgb2), table_texture=texture)
        return TableLook(rgb1=rgb1, rgb2=rgb2, texture=texture)


class LightingSampler:
    def sample(self, s: SimSettings, rng: np.random.Generator, out: dict[str, Any]) -> Lighting:
        intensity = s.light_intensity
        if s.randomize.light_intensity is not None:
            intensity *= _uniform(rng, s.randomize.light_intensity)
        offset = (0.0, 0.0)
        if s.randomize.light_offset is not None:
            offset = (_uniform(rng, s.randomize.light_offset), _uniform(rng, s.randomize.light_offset))
        out.update(light_intensity=intensity, light_offset=list(offset))
        return Lighting(intensity=intensity, offset=offset)


class CameraNoiseSampler:
    def sample(self, s: SimSettings, rng: np.random.Generator, out: dict[str, Any]) -> float:
        std = s.camera_noise_std
        if s.randomize.camera_noise_std is not None:
            std = _uniform(rng, s.randomize.camera_noise_std)
        out["camera_noise_std"] = std
        return std


def sample_scene(settings: SimSettings, rng: np.random.Generator, seed: int | None = None) -> SceneSample:
    """Draw every randomised value of the scene from ``rng`` (in a fixed order)."""
    sampled: dict[str, Any] = {} if seed is None else {"seed": int(seed)}
    cables = CableSampler().sample(settings, rng, sampled)
    resolved = settings.model_copy(update={"cable": cables[0]})
    table = TableSampler().sample(resolved, rng, sampled)
    lighting = LightingSampler().sample(resolved, rng, sampled)
    noise = CameraNoiseSampler().sample(resolved, rng, sampled)
    return SceneSample(settings=resolved, table=table, lighting=lighting, camera_noise_std=noise, sampled=sampled,
                       cables=cables)
