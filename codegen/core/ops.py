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

COMPUTED_OPS = tuple(k for k in OPS if k != "const")
ALL_OPS = LEAF_OPS + COMPUTED_OPS
