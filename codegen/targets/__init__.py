"""The targets: one folder each (c28x, c28x_fpu, cla, avr; TEMPLATE says what a new one provides), and the
registry the rest of the compiler asks (:func:`get`, :func:`names`). A target's firmware
renderer and its own design-rule checks are in :mod:`codegen.targets.backends`."""
from __future__ import annotations

from codegen.errors import SpecError
from codegen.targets.avr import TARGET as _AVR
from codegen.targets.c28x import TARGET as _C28X
from codegen.targets.c28x_fpu import TARGET as _C28X_FPU
from codegen.targets.cla import TARGET as _CLA
from codegen.targets.target import Adc, Cost, CostModel, Target

REGISTRY: dict[str, Target] = {t.name: t for t in (_C28X, _C28X_FPU, _CLA, _AVR)}
DEFAULT = _C28X.name          # a spec without target: name:

__all__ = ["Adc", "Cost", "CostModel", "Target", "REGISTRY", "DEFAULT", "get", "names", "deployable"]


def names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def deployable() -> tuple[str, ...]:
    """The targets a spec may name (the others are validation targets of the audit)."""
    return tuple(n for n, t in REGISTRY.items() if t.deployable)


def get(name: str, field: str = "--target") -> Target:
    """The target called ``name``; an unknown name is a SpecError on ``field``."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise SpecError(field, f"unknown target {name!r}", f"use one of: {', '.join(REGISTRY)}") from None
