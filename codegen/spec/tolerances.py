"""``tolerances:``: how each uncertain quantity of the board spreads, for `pecgen sweep` (issue 40).

Every quantity the plant, its sensors or its supply has can be given: its nominal (default: the
spec's own value), a distribution and its bounds. Bounds and sigma are written either in the
quantity's unit (``bounds: [10 V, 14 V]``) or relative to the nominal in percent
(``bounds: [-20 %, 10 %]``)::

    tolerances:
      L:   {bounds: [-20 %, 20 %]}                         # uniform between the bounds
      C:   {bounds: [-20 %, 10 %]}
      gain_i_L: {distribution: normal, sigma: 0.33 %, bounds: [-1 %, 1 %]}   # normal, truncated
      V_in: {bounds: [10 V, 14 V]}

A quantity the section leaves out keeps its default (:data:`DEFAULTS`: datasheet practice and
the spec's envelope, docs/sweep.md cites each); ``fixed: true`` pins one at its nominal. The
controller is built for the spec's nominal values whatever the tolerances say: the plant varies,
the firmware does not.
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass

from codegen.errors import SpecError
from codegen.spec.units import parse_quantity

DISTRIBUTIONS = ("uniform", "normal")
NORMAL_TRUNCATION = 3.0          # a normal quantity without bounds is cut at +-3 sigma (its corners)


@dataclass(frozen=True)
class Tolerance:
    """One uncertain quantity. ``lo``/``hi`` bound it (absolute, in ``unit``); a normal one has
    its ``sigma`` (absolute) about ``nominal`` and is truncated to [lo, hi]."""
    name: str
    unit: str
    nominal: float
    distribution: str
    lo: float
    hi: float
    sigma: float = 0.0
    source: str = ""             # where the default comes from; "spec" where the spec gave it

    @property
    def varies(self) -> bool:
        return self.hi > self.lo

    def describe(self) -> str:
        def rel(x: float) -> str:
            return f"{(x / self.nominal - 1) * 100:+.3g} %" if self.nominal else f"{x:g} {self.unit}"
        spread = (f"normal sigma {self.sigma:.4g} {self.unit}, " if self.distribution == "normal" else "uniform ")
        return f"{self.name}: {spread}[{self.lo:.4g}, {self.hi:.4g}] {self.unit} ({rel(self.lo)} .. {rel(self.hi)})"


@dataclass(frozen=True)
class Tolerances:
    items: tuple[Tolerance, ...]

    @property
    def varying(self) -> tuple[Tolerance, ...]:
        """The quantities a sweep samples (in this order: a sample's parameter vector)."""
        return tuple(t for t in self.items if t.varies)

    def __getitem__(self, name: str) -> Tolerance:
        return next(t for t in self.items if t.name == name)


# name -> (unit, what it is). Gains are the sense chain's relative gain error (1 = exact); the
# offsets are in the channel's own unit at the measured quantity (A for i_L, V for v_C and v_in).
QUANTITIES = {
    "L": ("H", "the inductor (plant_scale L: its saturation table scales with it)"),
    "C": ("F", "the output capacitor"),
    "R_C": ("ohm", "the capacitor's ESR"),
    "R_L": ("ohm", "the inductor's DCR"),
    "R_on": ("ohm", "the switch's R_ds(on)"),
    "V_F": ("V", "the diode's forward voltage"),
    "R_D": ("ohm", "the diode's on-resistance"),
    "V_in": ("V", "the input voltage"),
    "load": ("", "a factor on every load value of a scenario (clamped to the envelope's R_load)"),
    "gain_i_L": ("", "the i_L sense chain's gain, relative (1: exact)"),
    "gain_v_C": ("", "the v_C divider's gain, relative"),
    "gain_v_in": ("", "the v_in divider's gain, relative"),
    "offset_i_L": ("A", "the i_L channel's offset, at the current"),
    "offset_v_C": ("V", "the v_C channel's offset, at the output"),
    "offset_v_in": ("V", "the v_in channel's offset, at the input"),
}
POSITIVE = ("L", "C", "V_in", "load", "gain_i_L", "gain_v_C", "gain_v_in")
NON_NEGATIVE = ("R_C", "R_L", "R_on", "V_F", "R_D")
KEYS = ("nominal", "distribution", "bounds", "sigma", "fixed")

# The defaults, relative to the nominal (lo %, hi %), and where they come from (docs/sweep.md).
DEFAULT_PCT = {
    "L": ((-20, 20), "power inductors' usual +-20 % tolerance"),
    "C": ((-20, 10), "the issue's capacitor bracket: -20 % (tolerance and ageing) / +10 %"),
    "R_C": ((-30, 100), "ESR over temperature: below its 20 C rating when hot, up to twice it cold (modelled)"),
    "R_L": ((-10, 40), "DCR +-10 % part tolerance, +0.393 %/K copper over a 75 K rise"),
    "R_on": ((-20, 60), "R_ds(on) at 125 C about 1.6x its 25 C value (MOSFET datasheets' normalised curve)"),
    "V_F": ((-20, 10), "a diode's V_F falls about 2 mV/K: -20 % hot, +10 % cold"),
    "R_D": ((-20, 20), "the diode's dynamic resistance, +-20 %"),
    "load": ((-10, 10), "every scenario load +-10 % (clamped to the envelope's R_load)"),
    "gain_i_L": ((-1, 1), "a sense chain of 1 % parts: +-1 % gain"),
    "gain_v_C": ((-1, 1), "a divider of 0.5 % resistors: +-1 % gain"),
    "gain_v_in": ((-1, 1), "a divider of 0.5 % resistors: +-1 % gain"),
}
DEFAULT_OFFSET_LSB = 4.0     # ADC offset after calibration, C2000 family (docs/sweep.md); in LSB of the channel


def parse_tolerances(data: dict, nominal: dict[str, float], lsb: dict[str, float],
                     v_in_envelope: tuple[float, float]) -> Tolerances:
    """The ``tolerances:`` section of a spec (or the defaults where it is absent). ``nominal``:
    the spec's value of each quantity; ``lsb``: one ADC count per channel in its own unit;
    ``v_in_envelope``: the spec's envelope.V_in, V_in's default bounds."""
    section = data.get("tolerances", {})
    if section is None:
        section = {}
    if not isinstance(section, dict):
        raise SpecError("tolerances", f"expected a mapping, got {type(section).__name__}",
                        "write 'tolerances:' followed by entries such as 'L: {bounds: [-20 %, 20 %]}'")
    for name in section:
        if name not in QUANTITIES:
            close = difflib.get_close_matches(str(name), list(QUANTITIES), n=1)
            raise SpecError(f"tolerances.{name}", "the plant has no such quantity",
                            f"did you mean '{close[0]}'?" if close else f"use one of: {', '.join(QUANTITIES)}")
    items = []
    for name, (unit, _) in QUANTITIES.items():
        items.append(_entry(name, unit, section.get(name), nominal[name], _default(name, nominal[name], lsb,
                                                                                   v_in_envelope)))
    return Tolerances(tuple(items))


def _default(name: str, nominal: float, lsb: dict[str, float], v_in_envelope) -> tuple[float, float, str]:
    if name == "V_in":
        return v_in_envelope[0], v_in_envelope[1], "the spec's envelope.V_in"
    if name.startswith("offset_"):
        step = DEFAULT_OFFSET_LSB * lsb[name[len("offset_"):]]
        return -step, step, f"+-{DEFAULT_OFFSET_LSB:g} LSB of the channel's ADC (offset after calibration)"
    (lo, hi), why = DEFAULT_PCT[name]
    return nominal * (1 + lo / 100), nominal * (1 + hi / 100), why


_PCT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*%\s*$")


def _value(v: object, unit: str, nominal: float, field: str, spread: bool = False) -> float:
    """A bound: ``'-20 %'`` relative to the nominal (``spread``, a sigma: that share of it), or
    a quantity in ``unit``."""
    if isinstance(v, str) and _PCT.match(v):
        pct = float(_PCT.match(v).group(1))
        if not math.isfinite(pct):
            raise SpecError(field, f"{v!r} is not a finite percentage", "write e.g. '-20 %'")
        if nominal == 0:
            raise SpecError(field, f"a percentage of a nominal of 0 {unit} is 0".rstrip(),
                            f"write the value in {unit or 'plain numbers'}, e.g. '{'1 m' + unit if unit else '0.01'}'")
        return nominal * pct / 100 if spread else nominal * (1 + pct / 100)
    return parse_quantity(v, unit, field)


def _entry(name: str, unit: str, entry: object, nominal: float, default: tuple[float, float, str]) -> Tolerance:
    w = f"tolerances.{name}"
    if entry is None:
        lo, hi, why = default
        return Tolerance(name, unit, nominal, "uniform", min(lo, hi), max(lo, hi), source=why)
    if not isinstance(entry, dict):
        raise SpecError(w, f"expected a mapping, got {entry!r}", f"write e.g. '{name}: {{bounds: [-10 %, 10 %]}}'")
    for key in entry:
        if key not in KEYS:
            close = difflib.get_close_matches(str(key), KEYS, n=1)
            raise SpecError(f"{w}.{key}", "unknown key",
                            f"did you mean '{close[0]}'?" if close else f"use {', '.join(KEYS)}")
    if "nominal" in entry:
        nominal = parse_quantity(entry["nominal"], unit, w + ".nominal")
    if entry.get("fixed", False) is True:
        if set(entry) - {"fixed", "nominal"}:
            raise SpecError(w + ".fixed", "a fixed quantity has no spread", "drop bounds/sigma/distribution, or fixed")
        return Tolerance(name, unit, nominal, "uniform", nominal, nominal, source="spec (fixed)")
    if "fixed" in entry and entry["fixed"] is not False:
        raise SpecError(w + ".fixed", f"expected true or false, got {entry['fixed']!r}", "write 'fixed: true'")
    dist = entry.get("distribution", "normal" if "sigma" in entry else "uniform")
    if dist not in DISTRIBUTIONS:
        raise SpecError(w + ".distribution", f"unknown distribution {dist!r}", f"use one of: {', '.join(DISTRIBUTIONS)}")
    sigma = 0.0
    if dist == "normal":
        if "sigma" not in entry:
            raise SpecError(w + ".sigma", "a normal distribution needs its sigma",
                            f"add e.g. 'sigma: 5 %' (of the nominal) or 'sigma: <value> {unit}'".rstrip())
        s = entry["sigma"]
        sigma = _value(s, unit, nominal, w + ".sigma", spread=True)
        if sigma <= 0:
            raise SpecError(w + ".sigma", f"sigma must be positive, got {sigma:g}",
                            "give sigma > 0 (or 'fixed: true' for no spread)")
    elif "sigma" in entry:
        raise SpecError(w + ".sigma", "a uniform distribution has no sigma",
                        "drop sigma, or write 'distribution: normal'")
    if "bounds" in entry:
        b = entry["bounds"]
        if not isinstance(b, (list, tuple)) or len(b) != 2:
            raise SpecError(w + ".bounds", f"expected [low, high], got {b!r}",
                            "write 'bounds: [-10 %, 10 %]' or '[low, high]' in " + (unit or "plain numbers"))
        lo, hi = (_value(x, unit, nominal, w + ".bounds") for x in b)
        if not lo < hi:
            raise SpecError(w + ".bounds", f"low {lo:g} is not below high {hi:g}", "write [low, high] with low < high")
        if not lo <= nominal <= hi:
            raise SpecError(w + ".bounds", f"[{lo:g}, {hi:g}] {unit} does not contain the nominal {nominal:g} {unit}".replace("  ", " "),
                            "widen the bounds to contain the nominal, or give the nominal the board has ('nominal:')")
    elif dist == "normal":
        lo, hi = nominal - NORMAL_TRUNCATION * sigma, nominal + NORMAL_TRUNCATION * sigma
    else:
        raise SpecError(w + ".bounds", "a uniform distribution needs its bounds", "add e.g. 'bounds: [-10 %, 10 %]'")
    if lo <= 0 and name in POSITIVE:
        raise SpecError(w + ".bounds", f"the low bound {lo:g} {unit} is not positive".replace("  ", " "),
                        f"give {name} bounds above 0")
    if lo < 0 and name in NON_NEGATIVE:
        raise SpecError(w + ".bounds", f"the low bound {lo:g} {unit} is negative", "give bounds >= 0 " + unit)
    return Tolerance(name, unit, nominal, dist, lo, hi, sigma, source="spec")
