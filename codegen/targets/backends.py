"""Each target's stages above the compiler: its firmware generator, where it has one.

A firmware generator is a module with ``supported(spec) -> str | None`` (why the tree is not
generated, or None), ``check(spec)`` (raises a SpecError naming the field) and
``render_firmware(comp) -> {path: text}``; the design rules (codegen.design.rules) turn its
``check`` into findings, and ``pecgen generate`` writes its tree under ``firmware/``. A target
without one (avr, a validation target) generates the step's sources alone.
"""
from __future__ import annotations

from types import ModuleType

from codegen.pipeline import Compiled
from codegen.targets.c28x import firmware as _c28x_firmware

# c28x_fpu and cla: the firmware is issue 38's next step (docs/float32.md)
FIRMWARE: dict[str, ModuleType | None] = {"c28x": _c28x_firmware, "c28x_fpu": None, "cla": None, "avr": None}


def firmware_for(target: str) -> ModuleType | None:
    """The firmware generator of the target called ``target``, or None."""
    return FIRMWARE.get(target)


def firmware_of(spec) -> ModuleType | None:
    """The firmware generator of the spec's target, or None."""
    return firmware_for(spec.target.name)


def generated_files(comp: Compiled) -> tuple[dict[str, str], str | None]:
    """What `pecgen generate` writes: the step (and PINN) sources, and the target's firmware
    tree under firmware/ where the spec supports it; the second item says why not otherwise."""
    fw = firmware_of(comp.spec)
    why = "the target has no firmware generator" if fw is None else fw.supported(comp.spec)
    files = dict(comp.files)
    if why is None:
        files.update(fw.render_firmware(comp))
    return files, why
