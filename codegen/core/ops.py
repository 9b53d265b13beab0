"""The operation table: what every IR operation means, in one place.

One :class:`Op` per operation, in the habit of CasADi's ``calculus.hpp`` (one enum, and
per operation its function, derivative and printer). Each entry holds what the operation
means, independent of any number format:

* ``fold``      the real-valued result (constant folding, the exact reference);
* ``casadi``    the CasADi lowering of the float reference;
* ``commutative`` whether CSE may sort its operands.

How a number format computes it is that format's lowering of the same name
(:class:`codegen.core.numformat.NumberFormat`): today Q-format fixed point with IQmath
semantics, :mod:`codegen.fxp.qformat` (its interval rule, integer plan, bit-exact
evaluation, error bound, C expression and cost class). Adding an operation means adding one
entry here, one lowering per format, and their tests (tests/test_ops.py fails on an
operation a format does not lower).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

LEAF_OPS = ("input", "state", "param", "const", "loopvar")


def magnitude(iv) -> float:
    """max |x| over an interval."""
    return max(abs(iv[0]), abs(iv[1]))


def describe(n, i) -> str:
    return f"node %{i} ({n.name or n.op})"


@dataclass(frozen=True)
class Op:
    """What an operation means, whatever number format computes it."""
    name: str
    arity: int                            # operands (-1: any number, e.g. dot)
    doc: str
    fold: Callable                        # (node, real operands) -> real
    casadi: Callable                      # (node, CasADi operands) -> SX
    commutative: bool = False             # CSE sorts the operands


def _sat_casadi(n, xs):
    return _casadi().fmin(_casadi().fmax(xs[0], n.lo), n.hi)


def _select_casadi(n, xs):
    return _casadi().if_else(xs[0] > 0.5, xs[1], xs[2])


def _casadi():
    """CasADi, imported on first use: generating C does not need it."""
    import casadi
    return casadi


def _ratio_casadi(n, xs):
    return _casadi().fmin(1.0, xs[0] / xs[1])


def _ca(fn_name: str):
    def lower(n, xs):
        return getattr(_casadi(), fn_name)(*xs)
    return lower


OPS: dict[str, Op] = {}


def _register(op: Op) -> None:
    OPS[op.name] = op


def op(name: str) -> Op:
    try:
        return OPS[name]
    except KeyError:
        raise ValueError(f"no operation {name!r} in the operation table") from None


_register(Op(
    "const", 0, "an IQ literal (real value rounded half away from zero)",
    fold=lambda n, v: n.value,
    casadi=lambda n, xs: float(n.value)))
_register(Op(
    "add", 2, "x + y, operands aligned to the result's Q",
    fold=lambda n, v: v[0] + v[1],
    casadi=lambda n, xs: xs[0] + xs[1],
    commutative=True))
_register(Op(
    "sub", 2, "x - y, operands aligned to the result's Q",
    fold=lambda n, v: v[0] - v[1],
    casadi=lambda n, xs: xs[0] - xs[1]))
_register(Op(
    "neg", 1, "-x",
    fold=lambda n, v: -v[0],
    casadi=lambda n, xs: -xs[0]))
_register(Op(
    "mul", 2, "x * y: _IQNmpy with N = q_x + q_y - q (floor, wrap); by 2^e a shift",
    fold=lambda n, v: v[0] * v[1],
    casadi=lambda n, xs: xs[0] * xs[1],
    commutative=True))
_register(Op(
    "div", 2, "x / y: trunc((x << s) / y), y proven non-zero",
    fold=lambda n, v: v[0] / v[1],
    casadi=lambda n, xs: xs[0] / xs[1]))
_register(Op(
    "ratio01", 2, "min(1, n / m) in IQ30 for n >= 0, m > 0 (tau, Eq. 20-21)",
    fold=lambda n, v: min(1.0, v[0] / v[1]),
    casadi=_ratio_casadi))
for _name, _fn, _np in (("min", min, np.minimum), ("max", max, np.maximum)):
    _register(Op(
        _name, 2, f"{_name}(x, y), operands aligned to the result's Q",
        fold=lambda n, v, fn=_fn: fn(v),
        casadi=_ca(f"f{_name}"),
        commutative=True))
_register(Op(
    "sat", 1, "_IQsat(x, hi, lo): x clamped to constant bounds",
    fold=lambda n, v: min(max(v[0], n.lo), n.hi),
    casadi=_sat_casadi))
_register(Op(
    "ge", 2, "1 if x >= y else 0, a flag in IQ29 (the protection's trips)",
    fold=lambda n, v: 1.0 if v[0] >= v[1] else 0.0,
    casadi=lambda n, xs: _casadi().if_else(xs[0] >= xs[1], 1.0, 0.0)))
_register(Op(
    "select", 3, "x if the flag c is set else y (the protection's latch and lockout)",
    fold=lambda n, v: v[1] if v[0] > 0.5 else v[2],
    casadi=_select_casadi))
_register(Op(
    "dot", -1, "sum_k w_k x_k, constant weights: RPT || QMACL, each product's high word accumulated",
    fold=lambda n, v: float(sum(wk * x for wk, x in zip(n.weights, v))),
    casadi=lambda n, xs: sum((wk * x for wk, x in zip(n.weights, xs)), _casadi().SX(0))))
_register(Op(
    "guard", 1, "x clamped to its proven interval widened by its error bound: the identity on every "
                "valid value, a bound on a corrupted one (codegen.fxp.harden)",
    fold=lambda n, v: v[0],
    casadi=lambda n, xs: xs[0]))
_register(Op(
    "tanh", 1, "tanh(x), interpolated table (pecgen_tanh.h), IQ30",
    fold=lambda n, v: math.tanh(v[0]),
    casadi=_ca("tanh")))

def _interval_mul(n, a):
    x, y = a
    if n.args[0] == n.args[1]:      # a square is never negative
        lo_abs = 0.0 if x.interval[0] <= 0 <= x.interval[1] else min(abs(v) for v in x.interval)
        return lo_abs ** 2, magnitude(x.interval) ** 2
    p = [x.interval[k] * y.interval[m] for k in (0, 1) for m in (0, 1)]
    return min(p), max(p)


def _interval_div(n, a):
    x, y = a                        # the caller has proven 0 outside y's interval
    p = [x.interval[k] / y.interval[m] for k in (0, 1) for m in (0, 1)]
    return min(p), max(p)


def _interval_sat(n, a):
    (x,) = a
    lo, hi = max(x.interval[0], n.lo), min(x.interval[1], n.hi)
    if lo > hi:   # the operand lies wholly outside the bounds
        lo = hi = n.lo if x.interval[1] < n.lo else n.hi
    return lo, hi


def _interval_dot(n, a):
    lo = sum(min(wk * x.interval[0], wk * x.interval[1]) for wk, x in zip(n.weights, a))
    hi = sum(max(wk * x.interval[0], wk * x.interval[1]) for wk, x in zip(n.weights, a))
    return lo, hi


INTERVALS: dict[str, Callable] = {
    "add": lambda n, a: (a[0].interval[0] + a[1].interval[0], a[0].interval[1] + a[1].interval[1]),
    "sub": lambda n, a: (a[0].interval[0] - a[1].interval[1], a[0].interval[1] - a[1].interval[0]),
    "neg": lambda n, a: (-a[0].interval[1], -a[0].interval[0]),
    "mul": _interval_mul,
    "div": _interval_div,
    "min": lambda n, a: (min(a[0].interval[0], a[1].interval[0]), min(a[0].interval[1], a[1].interval[1])),
    "max": lambda n, a: (max(a[0].interval[0], a[1].interval[0]), max(a[0].interval[1], a[1].interval[1])),
    "sat": _interval_sat,
    "select": lambda n, a: (min(a[1].interval[0], a[2].interval[0]), max(a[1].interval[1], a[2].interval[1])),
    "dot": _interval_dot,
    "tanh": lambda n, a: (math.tanh(a[0].interval[0]), math.tanh(a[0].interval[1])),
}


def interval(n, args) -> tuple[float, float]:
    """The interval of node ``n``'s real value over its operands' intervals (``args``: nodes with
    ``interval``), whatever the number format: each format's range rule starts from it and adds
    its own error bound. (ratio01, ge and guard are bounded by their format's rules.)"""
    return INTERVALS[n.op](n, args)


def guard_binds(n, x) -> bool:
    """Whether guard ``n``'s bounds would bind on a valid value of ``x`` (its interval widened by
    its error): a guard must not (codegen.fxp.harden)."""
    return n.lo > x.interval[0] - x.err or n.hi < x.interval[1] + x.err


COMPUTED_OPS = tuple(k for k in OPS if k != "const")
ALL_OPS = LEAF_OPS + COMPUTED_OPS
