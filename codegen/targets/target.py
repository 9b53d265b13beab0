"""What a target provides (docs/architecture.md, "What a target provides").

A target is one folder under ``codegen/targets/``. Its ``__init__.py`` defines ``TARGET``, a
:class:`Target`: the chip, its clocks, the number formats it computes in, its ADC front end
(or none) and its cost model (``cost.yaml`` beside it: cycles and code words per cost class,
the ISR's fixed costs, the ADC latency, where each generated function runs and the memory
blocks it may use). Stages that need only these facts (the spec parser, the audit, the
estimators) ask the registry (:func:`codegen.targets.get`); none of them tests a target's
name. A target that has firmware gives its generator in ``firmware.py`` (its ``check`` also
feeds the design rules), and a target whose cycles can be measured gives ``measure.py``;
both sit above the compiler, and ``backends.py`` registers the firmware generators.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from typing import Callable

import yaml


@dataclass(frozen=True)
class Cost:
    """One cost class: cycles on the worst path and code words, with where the figure comes from."""
    cycles: float
    words: float
    basis: str
    source: str
    sequence: str
    by_param: dict[int, float] = field(default_factory=dict)   # e.g. cycles per shift count (AVR)
    per_16_bits: bool = False                                  # a shift: one instruction per 16 bits (C28x)
    per_param: float = 0.0                                     # a dot: cycles per operand (RPT || QMACL)

    def cycles_at(self, param: int | None) -> float:
        if self.per_param and param is not None:
            return self.cycles + self.per_param * param
        if self.by_param and param is not None:
            if param in self.by_param:
                return self.by_param[param]
            return self.by_param[min(self.by_param, key=lambda k: (abs(k - param), k))]
        if self.per_16_bits and param:
            return self.cycles * math.ceil(abs(param) / 16)
        return self.cycles


@dataclass(frozen=True)
class CostModel:
    """A target's ``cost.yaml``, read."""
    name: str
    chip: str
    clock_hz: float
    ops: dict[str, Cost]
    isr: dict[str, dict]
    adc_latency: float
    placement: dict[str, dict]
    memory: dict
    sources: dict[str, str]


def read_cost_model(text: str) -> CostModel:
    """A cost.yaml, read. ``inherits: <package>`` takes that target's model first: its ops,
    ISR items, placement, memory and sources, each overridden entry by entry by this file's
    (the float targets price CPU2's fixed-point functions with c28x's figures)."""
    d = yaml.safe_load(text)
    if d.get("inherits"):
        base = yaml.safe_load((resources.files(d["inherits"]) / "cost.yaml").read_text(encoding="utf-8"))
        own_isr = d.get("isr") or {}
        for key in ("ops", "sources", "placement", "memory"):
            d[key] = {**(base.get(key) or {}), **(d.get(key) or {})}
        # ISR items: the base's, overridden by this file's; 'isr_own: true' takes only its own
        # (the CLA's task is not the C28x's ISR)
        d["isr"] = own_isr if d.get("isr_own") else {**(base.get("isr") or {}), **own_isr}
        d.setdefault("adc_latency", base.get("adc_latency"))
    costs = {k: Cost(float(v["cycles"]), float(v.get("words", 0)), v.get("basis", "modelled"), v.get("source", ""),
                     v.get("sequence", ""), {int(p): float(c) for p, c in (v.get("by_param") or {}).items()},
                     bool(v.get("per_16_bits", False)), float(v.get("per_param", 0.0))) for k, v in d["ops"].items()}
    return CostModel(d["target"], d["chip"], float(d["clock_hz"]), costs, d.get("isr", {}),
                     float(d.get("adc_latency", {}).get("cycles", 0)), d.get("placement", {}), d.get("memory", {}),
                     d.get("sources", {}))


@dataclass(frozen=True)
class Adc:
    """A target's ADC, as the spec's ``sensors:`` section and the audit need it."""
    chip: str                                     # as the spec's errors name it
    modules: tuple[str, ...]                      # ADC modules, each converting one pin at a time
    inputs: dict[str, tuple[int, ...]]            # module -> the inputs bonded out
    pin_help: str                                 # the valid pins, for an error's fix
    # (sensors, SYSCLK Hz) -> (the sensor whose sample and conversion end last, seconds)
    slowest: Callable
    # (source impedance ohm, SYSCLK Hz) -> sampling instant to end of conversion, seconds
    latency: Callable

    def is_pin(self, pin: str) -> bool:
        return bool(pin) and pin[0] in self.modules and pin[1:].isdigit() and int(pin[1:]) in self.inputs[pin[0]]


@dataclass(frozen=True)
class Target:
    """One target: a build setting (``target: name:`` in the spec, ``--target`` of the audit)."""
    name: str
    chip: str
    summary: str                                  # one line for `pecgen targets`
    package: str                                  # the folder's package, where cost.yaml lies
    clock_hz: float                               # SYSCLK, the cost model's cycles
    pwm_clock_hz: float | None                    # the PWM's time base (None: no PWM)
    number_formats: tuple[str, ...]               # the formats it computes in (codegen.core.numformat)
    deployable: bool                              # a spec may name it; False: an audit-only validation target
    word_bits: int                                # its char (C28x: 16-bit char and int)
    adc: Adc | None = None                        # None: no ADC model (the audit uses cost.yaml's figure)
    # pecgen new (codegen.design.new): one decision per switching period up to the first rate, and
    # above it a control rate of at most the second, where its designs' step fits this target (None:
    # pecgen new does not design for it); and the comment its spec writes beside target.name
    design_rates: tuple[float, float] | None = None
    spec_note: str = ""

    @functools.cached_property
    def cost_model(self) -> CostModel:
        return read_cost_model((resources.files(self.package) / "cost.yaml").read_text(encoding="utf-8"))

    def sensed_adc_latency(self, sensors, clock_hz: float) -> float | None:
        """Sampling instant to the last end of conversion, in seconds, from each sensor's front
        end; None where the target has no ADC model."""
        if self.adc is None or sensors is None:
            return None
        return self.adc.slowest(sensors, clock_hz)[1]
