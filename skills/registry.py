"""Skill registry: name → skill class (with its params model and docstring).

Skills register themselves with ``@register("name")`` when their module is imported; `load_builtin_skills`
imports every module of the ``skills`` package, so a recipe can name any of them.
"""

from __future__ import annotations

import importlib
import pkgutil

from skills.base import Skill

_REGISTRY: dict[str, type[Skill]] = {}
_NOT_SKILL_MODULES = {"base", "registry", "builder", "keys"}


def register(name: str):
    """Class decorator: register a `Skill` subclass under ``name`` (unique)."""

    def deco(cls: type[Skill]) -> type[Skill]:
        if not issubclass(cls, Skill):
            raise TypeError(f"{cls.__name__} is not a Skill")
        if not hasattr(cls, "Params"):
            raise TypeError(f"skill {name!r} ({cls.__name__}) declares no Params model")
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"skill name {name!r} is already registered by {_REGISTRY[name].__qualname__}")
        cls.skill_name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def load_builtin_skills() -> None:
    """Import every skill module in the ``skills`` package (idempotent)."""
    import skills

    for mod in pkgutil.iter_modules(skills.__path__):
        if mod.name not in _NOT_SKILL_MODULES and not mod.name.startswith("_"):
            importlib.import_module(f"skills.{mod.name}")


def get(name: str) -> type[Skill]:
    """The skill class registered as ``name`` (KeyError if none)."""
    load_builtin_skills()
    return _REGISTRY[name]


def all_skills() -> dict[str, type[Skill]]:
    """Every registered skill, by name, sorted."""
    load_builtin_skills()
    return dict(sorted(_REGISTRY.items()))
