"""Registry of the named physical effects a twin can switch on by name (see ``base`` for hooks).

Every module in this package that defines an ``Effect`` subclass decorated with ``@register``
is imported here, so adding an effect means adding a module; nothing else changes.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import asdict, dataclass, field
from typing import Any

from sim_plant.effects.base import Effect, EffectError, EffectParams, Reading, param

__all__ = [
    "REGISTRY",
    "Effect",
    "EffectError",
    "EffectInfo",
    "EffectParams",
    "ParamInfo",
    "Reading",
    "effect_class",
    "make_effect",
    "param",
    "parse_effect_arg",
    "register",
    "registry_as_dict",
]


@dataclass(frozen=True)
class ParamInfo:
    """One effect parameter: unit, default and the closed valid range."""

    unit: str
    default: float
    min: float | None
    max: float | None
    description: str


@dataclass(frozen=True)
class EffectInfo:
    """What an effect models and how to switch it on."""

    name: str
    models: str
    params: dict[str, ParamInfo]
    per_muscle: bool
    twins: tuple[str, ...]
    recompiles: bool
    hooks: tuple[str, ...] = field(default_factory=tuple)


REGISTRY: dict[str, EffectInfo] = {}
_CLASSES: dict[str, type[Effect]] = {}
_HOOKS = ("on_spec", "on_model", "on_reset", "before_step", "on_reading")


def _param_info(name: str, f: Any) -> ParamInfo:
    lo = hi = None
    for m in f.metadata:
        lo = getattr(m, "ge", lo)
        hi = getattr(m, "le", hi)
    extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
    return ParamInfo(str(extra.get("unit", "")), f.default, lo, hi, f.description or name)


def register(cls: type[Effect]) -> type[Effect]:
    """Class decorator adding an effect to ``REGISTRY``."""
    if not cls.name or cls.name in _CLASSES:
        raise EffectError(f"effect class {cls.__name__}: empty or duplicate name {cls.name!r}")
    params = {n: _param_info(n, f) for n, f in cls.Params.model_fields.items()}
    hooks = tuple(h for h in _HOOKS if getattr(cls, h) is not getattr(Effect, h))
    REGISTRY[cls.name] = EffectInfo(
        cls.name, cls.summary, params, cls.per_muscle, cls.twins, cls.recompiles(), hooks
    )
    _CLASSES[cls.name] = cls
    return cls


def effect_class(name: str) -> type[Effect]:
    try:
        return _CLASSES[name]
    except KeyError:
        raise EffectError(f"unknown effect {name!r}; known: {sorted(_CLASSES)}") from None


def make_effect(name: str, **params: Any) -> Effect:
    """An effect instance; ``muscle=N`` selects one muscle of a per-muscle effect."""
    muscle = params.pop("muscle", None)
    return effect_class(name)(muscle=muscle, **params)


def registry_as_dict() -> dict[str, Any]:
    """The registry as plain JSON-able data (``rmae sim effects``)."""
    return {n: asdict(REGISTRY[n]) for n in sorted(REGISTRY)}


def _number(text: str, where: str) -> float | int:
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        raise EffectError(f"effect argument {where!r}: {text!r} is not a number") from None


def parse_effect_arg(arg: str) -> tuple[str, dict[str, Any]]:
    """Parse ``NAME`` or ``NAME:PARAM=VALUE,...`` into (name, params); validates the name."""
    name, _, rest = arg.strip().partition(":")
    effect_class(name)
    params: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise EffectError(f"effect argument {arg!r}: expected PARAM=VALUE, got {item!r}")
        params[key.strip()] = _number(value.strip(), arg)
    return name, params


def _import_all() -> None:
    for info in pkgutil.iter_modules(__path__):
        if info.name != "base" and not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


_import_all()
