"""SI quantities written the way engineers write them: ``10 uH``, ``600 kHz``, ``30 mohm``.

``parse_quantity(text_or_number, unit, field)`` returns a float in SI base units or raises
:class:`codegen.errors.SpecError` naming the field and the fix.
"""
from __future__ import annotations

import math
import re
from decimal import Decimal

from codegen.errors import SpecError

# SI prefixes as powers of ten, applied in decimal so that "10 uH" is exactly float("10e-6").
PREFIXES = {"p": -12, "n": -9, "u": -6, "µ": -6, "m": -3, "": 0, "k": 3, "M": 6, "G": 9}

# unit symbol -> (canonical symbol, human name); aliases map onto canonical ones.
UNITS = {
    "H": ("H", "henries"),
    "F": ("F", "farads"),
    "ohm": ("ohm", "ohms"),
    "Ohm": ("ohm", "ohms"),
    "Ω": ("ohm", "ohms"),
    "V": ("V", "volts"),
    "A": ("A", "amperes"),
    "s": ("s", "seconds"),
    "Hz": ("Hz", "hertz"),
    "W": ("W", "watts"),
    "S": ("S", "siemens"),
    "1/V^2": ("1/V^2", "per volt squared"),
    "1/A^2": ("1/A^2", "per ampere squared"),
    "A/V": ("A/V", "amperes per volt"),
    "V/A": ("V/A", "volts per ampere"),
    "A/(V*s)": ("A/(V*s)", "amperes per volt-second"),
    "deg": ("deg", "degrees"),
    "": ("", "dimensionless"),
}

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*$")


def _split_unit(token: str) -> tuple[int, str] | None:
    """Split ``'uH'`` into (-6, 'H'); ``None`` when no known unit matches."""
    if token in UNITS:
        return 0, UNITS[token][0]
    for prefix, exponent in PREFIXES.items():
        if prefix and token.startswith(prefix) and token[len(prefix):] in UNITS:
            return exponent, UNITS[token[len(prefix):]][0]
    return None


def unit_name(unit: str) -> str:
    return UNITS[unit][1] if unit in UNITS else unit


def parse_quantity(value: object, unit: str, field: str) -> float:
    """Parse ``value`` (a number in SI units, or a string with a unit) as a quantity in ``unit``."""
    if isinstance(value, bool):
        raise SpecError(field, f"expected a number{f' in {unit_name(unit)}' if unit else ''}, got {value!r}",
                        f"write e.g. '{field.rsplit('.', 1)[-1]}: 1{f' {unit}' if unit else ''}'")
    if isinstance(value, (int, float)):
        return _finite(float(value), value, field)
    if not isinstance(value, str):
        if not unit:
            raise SpecError(field, f"expected a plain number, got {type(value).__name__}", "write a plain number")
        raise SpecError(field, f"expected a number or a string like '10 {unit}', got {type(value).__name__}",
                        f"write a number in {unit_name(unit)} or a string with a unit")
    m = _QUANTITY.match(value)
    if not m:
        raise SpecError(field, f"cannot read {value!r} as a quantity",
                        f"write a number followed by a unit, e.g. '10 m{unit}'" if unit else "write a plain number")
    number, token = m.group(1), m.group(2)
    if token == "":
        return _finite(float(number), value, field)
    split = _split_unit(token)
    if split is None and not unit:
        raise SpecError(field, f"unknown unit {token!r} in {value!r}: this field is a plain number", "write a plain number")
    if split is None:
        raise SpecError(field, f"unknown unit {token!r} in {value!r}",
                        f"use {unit_name(unit)} ('{unit}') with an SI prefix (p n u m k M G)")
    exponent, found = split
    if found != unit and not unit:
        raise SpecError(field, f"{value!r} is in {unit_name(found)}, but this field is a plain number",
                        f"write a plain number, e.g. '{m.group(1)}'")
    if found != unit:
        raise SpecError(field, f"{value!r} is in {unit_name(found)} but this field needs {unit_name(unit)} ('{unit}')",
                        f"write the value in {unit}, e.g. '{m.group(1)} {_same_prefix(token, found)}{unit}'")
    return _finite(float(Decimal(number).scaleb(exponent)), value, field)


def _finite(x: float, value: object, field: str) -> float:
    if not math.isfinite(x):
        raise SpecError(field, f"{value!r} is not a finite number", "write a finite value")
    return x


def _same_prefix(token: str, found: str) -> str:
    return token[: len(token) - len(found)] if token.endswith(found) else ""
