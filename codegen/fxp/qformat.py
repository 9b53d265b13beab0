"""Q-format fixed point with IQmath semantics: how each operation of the table
(:mod:`codegen.core.ops`) is computed in it. This is the one implementation of
:class:`codegen.core.numformat.NumberFormat` today; the C and the emulator share its plans,
so they agree bit for bit. Each :class:`QLowering` holds:

* ``rule``      the interval rule of range analysis: interval, Q format, error bound;
* ``plan``      the integer recipe the C and the emulator share (shifts, alignments);
* ``evaluate``  the exact fixed-point evaluation (numpy int64, bit for bit the C);
* ``error``     the per-vector running error bound;
* ``c``         the C expression;
* ``cost_class`` the name of the instruction sequence a target's cost model prices
  (``codegen/targets/<name>/cost.yaml``).

The primitives the entries compose (``mpy``, ``div``, ``ratio01``, ``tanh``, the error
rules) are in :mod:`codegen.fxp.fixed`, mirrored in C by ``pecgen_iq.h``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from codegen.core.numformat import FLAG, INDEX, REGISTER, VALUE, NumberFormat
from codegen.core.ops import OPS, describe, guard_binds, interval, magnitude
from codegen.errors import RangeError
from codegen.fxp import fixed as F


@dataclass(frozen=True)
class QLowering:
    """One operation in Q-format fixed point."""
    rule: Callable                        # (node, analysed operands, index, q_forced) -> (interval, q, err)
    plan: Callable                        # (node, analysed operands) -> dict
    evaluate: Callable                    # (node, operand values, plan) -> int64 array
    error: Callable                       # (node, operands, values, errors) -> per-vector bound
    c: Callable                           # (printer, node index, node, plan) -> C expression
    cost_class: Callable                  # (node, plan) -> name priced by the target's cost model
    aligns_operands: bool = False         # operands are shifted to the result's Q (mul demotion)
    sheds_bits: bool = False              # range analysis may give up fraction bits for headroom
    bounded: Callable | None = None       # (node, interval, err) -> |fixed value| bound by construction


LOWERING: dict[str, QLowering] = {}


def _lower(name: str, lo: QLowering) -> None:
    LOWERING[name] = lo


def _q_cap(q_forced):
    return 99 if q_forced is None else q_forced


# --- add, sub, neg, min, max: align the operands to the result's Q, then one integer op ---
def _align_plan(n, args) -> dict:
    return {"align": [(a.q, n.q) for a in args]}


def _aligned_vals(vals, p):
    return [F.align(v, qf, qt) for v, (qf, qt) in zip(vals, p["align"])]


def _aligned_c(pr, n, p) -> list[str]:
    return [pr.operand(a, qt) for a, (_, qt) in zip(n.args, p["align"])]


def _addsub_rule(n, a, i, q_forced):
    x, y = a
    iv = interval(n, a)
    q = min(F.fitq(magnitude(iv) + x.err + y.err), F.fitq(magnitude(x.interval) + x.err),
            F.fitq(magnitude(y.interval) + y.err), max(x.q, y.q), _q_cap(q_forced))
    err = x.err + y.err + F.shift_loss(x.q, q) + F.shift_loss(y.q, q)
    return iv, q, err


def _addsub_error(n, args, vals, errs):
    return errs[0] + errs[1] + F.shift_loss(args[0].q, n.q) + F.shift_loss(args[1].q, n.q)


def _minmax_rule(n, a, i, q_forced):
    x, y = a
    q = min(x.q, y.q)
    err = max(x.err + F.shift_loss(x.q, q), y.err + F.shift_loss(y.q, q))
    return interval(n, a), q, err


def _minmax_error(n, args, vals, errs):
    return np.maximum(errs[0] + F.shift_loss(args[0].q, n.q), errs[1] + F.shift_loss(args[1].q, n.q))


def _binary_c(sym: str, wrapping: str):
    def c(pr, i, n, p):
        xs = _aligned_c(pr, n, p)
        return f"{wrapping}({xs[0]}, {xs[1]})" if n.wraps else f"{xs[0]} {sym} {xs[1]}"
    return c


def _neg_c(pr, i, n, p):
    x = _aligned_c(pr, n, p)[0]
    return f"pec_neg_w({x})" if n.wraps else f"-{x}"


def _call_c(fn: str):
    def c(pr, i, n, p):
        xs = _aligned_c(pr, n, p)
        return f"{fn}({xs[0]}, {xs[1]})"
    return c


# --- mul: _IQNmpy with N = qa + qb - q; a power-of-two constant is a shift ---------------
def _mul_rule(n, a, i, q_forced):
    x, y = a
    iv = interval(n, a)
    ma, mb = magnitude(x.interval) + x.err, magnitude(y.interval) + y.err
    q = min(F.fitq(ma * mb), x.q + y.q)
    if q_forced is not None:        # formed in its consumer's coarser Q (ranges.mul_demotions), as far
        q = min(q, max(q_forced, x.q + y.q - F.MAX_PRODUCT_SHIFT))   # as a 64-bit product's shift goes
    s = x.q + y.q - q
    if not 0 <= s <= F.MAX_PRODUCT_SHIFT:
        raise RangeError(f"{describe(n, i)}: product shift {s} out of range")
    return iv, q, F.err_mul(ma, mb, x.err, y.err, q, s)


def _mul_plan(n, args) -> dict:
    s = args[0].q + args[1].q - n.q
    for k, a in enumerate(args):
        # strength reduction: x * 2^p >> s == x >> (s - p) (or << (p - s)), bit for bit
        c = F.quantise(a.value, a.q) if a.op == "const" else 0
        if c > 0 and c & (c - 1) == 0:
            return {"shift": s, "pow2": (1 - k, c.bit_length() - 1)}
    return {"shift": s}


def _mul_evaluate(n, vals, p):
    if "pow2" in p:
        k, e = p["pow2"]
        return F.align(np.asarray(vals[k], dtype=np.int64), p["shift"], e)
    return F.mpy(vals[0], vals[1], p["shift"])


def _mul_error(n, args, vals, errs):
    ma, mb = (np.abs(v) * 2.0 ** -a.q for v, a in zip(vals, args))
    return F.err_mul(ma, mb, errs[0], errs[1], n.q, args[0].q + args[1].q - n.q)


def _mul_c(pr, i, n, p):
    if "pow2" in p:        # multiply by 2^e: a shift (x >> (s - e) or x * 2^(e - s))
        k, e = p["pow2"]
        return pr.shifted(n.args[k], p["shift"], e)
    a, b, s = pr.ref(n.args[0]), pr.ref(n.args[1]), p["shift"]
    if s == 0:
        return f"pec_mpy32({a}, {b})"
    if s <= 31:
        return f"pec_mpy({a}, {b}, {s})"            # _IQNmpy
    return f"pec_mpy_hi({a}, {b}, {s})"             # high word of the product, then a shift


def _mul_cost(n, p):
    if "pow2" in p:
        k, e = p["pow2"]
        return "shift" if p["shift"] != e else "copy"
    return "mul.iqmpy" if 1 <= p["shift"] <= 31 else ("mul.int32" if p["shift"] == 0 else "mul.wide")


def is_copy(n, args) -> bool:
    """A product by 2^e formed at the Q that makes it the operand's integer: no operation."""
    if n.op != "mul":
        return False
    p = _mul_plan(n, args)
    return "pow2" in p and p["shift"] == p["pow2"][1]


# --- div: trunc((n << s) / m), the denominator proven non-zero -------------------------------
def _div_rule(n, a, i, q_forced):
    x, y = a
    if y.interval[0] - y.err <= 0 <= y.interval[1] + y.err:
        raise RangeError(f"{describe(n, i)}: cannot prove the denominator "
                         f"(in [{y.interval[0]:.6g}, {y.interval[1]:.6g}]) is never zero")
    iv = interval(n, a)
    den_min = min(abs(y.interval[0]), abs(y.interval[1]))
    mq = (magnitude(x.interval) + x.err) / (den_min - y.err)
    q = min(F.fitq(mq), x.q - y.q + F.DIV_SHIFT_MAX, _q_cap(q_forced))
    s = q + y.q - x.q
    en = x.err + (F.shift_loss(x.q, x.q + s) if s < 0 else 0.0)
    return iv, q, F.err_div(mq, den_min, en, y.err, q)


def _div_error(n, args, vals, errs):
    ma, mb = (np.abs(v) * 2.0 ** -a.q for v, a in zip(vals, args))
    s = n.q + args[1].q - args[0].q
    en = errs[0] + (F.shift_loss(args[0].q, args[0].q + s) if s < 0 else 0.0)
    den = np.maximum(mb - errs[1], 1e-300)
    return F.err_div(ma / np.maximum(mb, 1e-300), den, en, errs[1], n.q)


def _div_c(pr, i, n, p):
    s = p["shift"]
    a, b = pr.ref(n.args[0]), pr.ref(n.args[1])
    return f"pec_div_shl({a}, {b}, {s})" if s >= 0 else f"pec_div_shr({a}, {b}, {-s})"


# --- ratio01: min(1, n/m) in IQ30, the quotient formed only when n < m (tau, Eq. 20-21) ------
def _ratio_rule(n, a, i, q_forced):
    x, y = a
    if x.interval[0] < 0 or y.interval[0] - y.err <= 0:
        raise RangeError(f"{describe(n, i)}: ratio01 needs a numerator >= 0 and a denominator > 0 with its proven "
                         f"error (numerator from {x.interval[0]:.3g}; denominator from {y.interval[0]:.3g}, "
                         f"error {y.err:.3g})")
    qc = min(x.q, y.q)
    en, em = x.err + F.shift_loss(x.q, qc), y.err + F.shift_loss(y.q, qc)
    e = F.err_div(1.0, y.interval[0], en, em, F.Q_RATIO)
    return (0.0, 1.0), F.Q_RATIO, min(1.0, e)


def _ratio_plan(n, args) -> dict:
    qc = min(args[0].q, args[1].q)
    return {"align": [(args[0].q, qc), (args[1].q, qc)]}


def _ratio_error(n, args, vals, errs):
    ma, mb = (np.abs(v) * 2.0 ** -a.q for v, a in zip(vals, args))
    qc = min(args[0].q, args[1].q)
    en = errs[0] + F.shift_loss(args[0].q, qc)
    em = errs[1] + F.shift_loss(args[1].q, qc)
    den = np.maximum(mb - em, 1e-300)
    return np.minimum(1.0, F.err_div(np.minimum(ma / np.maximum(mb, 1e-300), 1.0), den, en, em, F.Q_RATIO))


# --- sat: _IQsat(x, hi, lo) ---------------------------------------------------------------
def _sat_rule(n, a, i, q_forced):
    (x,) = a
    return interval(n, a), x.q, x.err + 2.0 ** -x.q


def _sat_plan(n, args) -> dict:
    # a bound beyond the int32 range cannot bind (the operand fits): clip it to the range
    return {"lo": max(math.ceil(n.lo * 2.0 ** n.q), F.INT32_MIN + 1), "hi": min(math.floor(n.hi * 2.0 ** n.q), F.INT32_MAX)}


def _sat_c(pr, i, n, p):
    return f"pec_sat({pr.ref(n.args[0])}, INT32_C({p['lo']}), INT32_C({p['hi']}))"


# --- guard: a value read from RAM clamped to where a valid one lies (codegen.fxp.harden) ------
def _guard_rule(n, a, i, q_forced):
    (x,) = a
    if guard_binds(n, x):
        raise RangeError(f"{describe(n, i)}: a guard must not bind on a valid value: its bounds "
                         f"[{n.lo:.6g}, {n.hi:.6g}] lie inside [{x.interval[0] - x.err:.6g}, {x.interval[1] + x.err:.6g}]")
    return x.interval, x.q, x.err


def _guard_plan(n, args) -> dict:
    # rounded inward: a valid value v has v * 2^-q >= lo, so v >= ceil(lo * 2^q)
    q = args[0].q
    return {"lo": max(math.ceil(n.lo * 2.0 ** q), F.INT32_MIN + 1), "hi": min(math.floor(n.hi * 2.0 ** q), F.INT32_MAX)}


# --- ge, select: the protection's logic (ratings) -----------------------------------------
Q_FLAG = 29                 # a flag is 0 or 1.0 in IQ29: headroom for its error bound of 1


ONE = 1 << Q_FLAG


def _ge_plan(n, args) -> dict:
    qc = min(args[0].q, args[1].q)
    return {"align": [(args[0].q, qc), (args[1].q, qc)]}


def _ge_rule(n, a, i, q_forced):
    """A flag: exact where the operands' intervals (widened by their errors) do not overlap,
    or where both operands are exact (no error, none lost to the alignment: the comparison of
    the integers is the real one), else it may differ from the real comparison near the
    threshold (error bound 1)."""
    x, y = a
    qc = min(x.q, y.q)
    ex, ey = x.err + _align_loss(x, qc), y.err + _align_loss(y, qc)
    if x.interval[0] - ex >= y.interval[1] + ey:
        return (1.0, 1.0), Q_FLAG, 0.0
    if x.interval[1] + ex < y.interval[0] - ey:
        return (0.0, 0.0), Q_FLAG, 0.0
    return (0.0, 1.0), Q_FLAG, 0.0 if ex == 0 and ey == 0 else 1.0


def _align_loss(x, qc: int) -> float:
    """What aligning ``x`` (a node, or a rule's argument) to IQqc can lose: nothing for an
    exact constant that IQqc holds exactly (a power-of-two threshold), else the floor's bound."""
    lo, hi = x.interval
    if x.err == 0 and lo == hi and (lo * 2.0 ** qc).is_integer():
        return 0.0
    return F.shift_loss(x.q, qc)


def _ge_error(n, args, vals, errs):
    p = _ge_plan(n, args)
    xa, ya = _aligned_vals(vals, p)
    qc = p["align"][0][1]
    margin = errs[0] + errs[1] + _align_loss(args[0], qc) + _align_loss(args[1], qc)
    return np.where((np.abs(xa - ya) * 2.0 ** -qc > margin) | (margin == 0), 0.0, 1.0)   # exact operands: exact


def _ge_c(pr, i, n, p):
    xs = _aligned_c(pr, n, p)
    return f"({xs[0]} >= {xs[1]}) ? INT32_C({ONE}) : INT32_C(0)"


def _select_rule(n, a, i, q_forced):
    c, x, y = a
    iv = interval(n, a)
    q = min(x.q, y.q, _q_cap(q_forced))
    err = max(x.err + F.shift_loss(x.q, q), y.err + F.shift_loss(y.q, q))
    if c.err > 0:                    # the flag may be the other one: the other branch's value
        err += iv[1] - iv[0]
    return iv, q, err


def _select_plan(n, args) -> dict:
    return {"align": [(args[0].q, args[0].q), (args[1].q, n.q), (args[2].q, n.q)]}


def _select_error(n, args, vals, errs):
    p = _select_plan(n, args)
    c, x, y = _aligned_vals(vals, p)
    q = p["align"][1][1]
    ex = errs[1] + F.shift_loss(args[1].q, q)
    ey = errs[2] + F.shift_loss(args[2].q, q)
    sure = np.where(c != 0, ex, ey)
    return np.where(errs[0] > 0, np.maximum(ex, ey) + np.abs(x - y) * 2.0 ** -q, sure)


def _select_c(pr, i, n, p):
    c, x, y = _aligned_c(pr, n, p)
    return f"({c} != INT32_C(0)) ? {x} : {y}"


# --- dot: sum_k w_k x_k with constant weights, the C28x's RPT || QMACL (a network's layer) ----
def _dot_weight_q(q_x: int, q: int) -> int:
    """Weight k's Q: every product w_k x_k is formed at Q q + 32, so its high word is at Q q."""
    return q + 32 - q_x


def _dot_rule(n, a, i, q_forced):
    """Each product's high word (floor) is accumulated in 32 bits (QMACL): all products at one
    Q, so weight k is quantised at q + 32 - q_k; q leaves room for the sum and every weight."""
    w = n.weights
    if w is None or len(w) != len(a):
        raise RangeError(f"{describe(n, i)}: a dot needs one weight per operand")
    mags = [magnitude(x.interval) + x.err for x in a]
    q = min([_q_cap(q_forced), F.fitq(sum(abs(wk) * m for wk, m in zip(w, mags)) * 1.01)]
            + [F.fitq(abs(wk)) + x.q - 32 for wk, x in zip(w, a) if wk != 0.0])
    err = _dot_error_bound(w, [x.q for x in a], q, mags, [x.err for x in a])
    return interval(n, a), q, err


def _dot_error_bound(w, qs, q, mags, errs):
    out = len(w) * 2.0 ** -q                     # each product's floor to Q q
    for wk, qk, m, e in zip(w, qs, mags, errs):
        qw = _dot_weight_q(qk, q)
        dw = abs(wk - F.quantise(wk, qw) * 2.0 ** -qw)
        out = out + abs(wk) * e + m * dw + e * dw
    return out


def _dot_plan(n, args) -> dict:
    return {"w": [F.quantise(wk, _dot_weight_q(x.q, n.q)) for wk, x in zip(n.weights, args)]}


def _dot_evaluate(n, vals, p):
    acc = np.int64(0)
    for wk, x in zip(p["w"], vals):
        acc = acc + ((np.asarray(x, dtype=np.int64) * wk) >> 32)
    return acc


def _dot_error(n, args, vals, errs):
    mags = [np.abs(v) * 2.0 ** -a.q for v, a in zip(vals, args)]
    return _dot_error_bound(n.weights, [a.q for a in args], n.q, mags, errs)


def _dot_c(pr, i, n, p):
    return f"pec_dot({pr.weight_table(i, p['w'])}, {pr.vector(i, n.args)}, {len(n.args)}u)"


# --- tanh: interpolated table, IQ30 (pecgen_tanh.h) ------------------------------------------
def _tanh_rule(n, a, i, q_forced):
    (x,) = a
    if x.q < F.TANH_STEP_BITS:
        raise RangeError(f"{describe(n, i)}: tanh input IQ{x.q} has fewer than {F.TANH_STEP_BITS} fraction bits")
    return interval(n, a), F.Q_TANH, x.err + F.TANH_ERR


# --- const: an IQ literal -------------------------------------------------------------------
def _const_rule(n, a, i, q_forced):
    q = F.fitq(abs(n.value))
    return (n.value, n.value), q, abs(n.value - F.quantise(n.value, q) * 2.0 ** -q)


def _none_cost(n, p):
    return "none"


_lower("const", QLowering(
    rule=_const_rule,
    plan=lambda n, args: {"int": F.quantise(n.value, n.q)},
    evaluate=lambda n, vals, p: np.int64(p["int"]),
    error=lambda n, args, vals, errs: n.err,
    c=lambda pr, i, n, p: f"INT32_C({p['int']})",
    cost_class=_none_cost))
_lower("add", QLowering(
    rule=_addsub_rule,
    plan=_align_plan,
    evaluate=lambda n, vals, p: (lambda x: x[0] + x[1])(_aligned_vals(vals, p)),
    error=_addsub_error,
    c=_binary_c("+", "pec_add_w"),
    cost_class=lambda n, p: "add",
    aligns_operands=True,
    sheds_bits=True))
_lower("sub", QLowering(
    rule=_addsub_rule,
    plan=_align_plan,
    evaluate=lambda n, vals, p: (lambda x: x[0] - x[1])(_aligned_vals(vals, p)),
    error=_addsub_error,
    c=_binary_c("-", "pec_sub_w"),
    cost_class=lambda n, p: "add",
    aligns_operands=True,
    sheds_bits=True))
_lower("neg", QLowering(
    rule=lambda n, a, i, qf: (interval(n, a), a[0].q, a[0].err),
    plan=_align_plan,
    evaluate=lambda n, vals, p: -_aligned_vals(vals, p)[0],
    error=lambda n, args, vals, errs: errs[0],
    c=_neg_c,
    cost_class=lambda n, p: "neg",
    aligns_operands=True))
_lower("mul", QLowering(
    rule=_mul_rule,
    plan=_mul_plan,
    evaluate=_mul_evaluate,
    error=_mul_error,
    c=_mul_c,
    cost_class=_mul_cost,
    sheds_bits=True))
_lower("div", QLowering(
    rule=_div_rule,
    plan=lambda n, args: {"shift": n.q + args[1].q - args[0].q},
    evaluate=lambda n, vals, p: F.div(vals[0], vals[1], p["shift"]),
    error=_div_error,
    c=_div_c,
    cost_class=lambda n, p: "div",
    sheds_bits=True))
_lower("ratio01", QLowering(
    rule=_ratio_rule,
    plan=_ratio_plan,
    evaluate=lambda n, vals, p: F.ratio01(*_aligned_vals(vals, p)),
    error=_ratio_error,
    c=_call_c("pec_ratio01"),
    cost_class=lambda n, p: "ratio01",
    bounded=lambda n, iv, err: 1.0))
for _name, _np in (("min", np.minimum), ("max", np.maximum)):
    _lower(_name, QLowering(
        rule=_minmax_rule,
        plan=_align_plan,
        evaluate=lambda n, vals, p, f=_np: f(*_aligned_vals(vals, p)),
        error=_minmax_error,
        c=_call_c(f"pec_{_name}"),
        cost_class=lambda n, p: "minmax",
        aligns_operands=True))
_lower("sat", QLowering(
    rule=_sat_rule,
    plan=_sat_plan,
    evaluate=lambda n, vals, p: np.clip(vals[0], p["lo"], p["hi"]),
    error=lambda n, args, vals, errs: errs[0] + 2.0 ** -n.q,
    c=_sat_c,
    cost_class=lambda n, p: "sat",
    bounded=lambda n, iv, err: min(magnitude(iv) + err, max(abs(n.lo), abs(n.hi)))))
_lower("ge", QLowering(
    rule=_ge_rule,
    plan=_ge_plan,
    evaluate=lambda n, vals, p: (lambda x: np.where(x[0] >= x[1], ONE, 0))(_aligned_vals(vals, p)),
    error=_ge_error,
    c=_ge_c,
    cost_class=lambda n, p: "compare",
    bounded=lambda n, iv, err: 1.0))
_lower("select", QLowering(
    rule=_select_rule,
    plan=_select_plan,
    evaluate=lambda n, vals, p: (lambda x: np.where(x[0] != 0, x[1], x[2]))(_aligned_vals(vals, p)),
    error=_select_error,
    c=_select_c,
    cost_class=lambda n, p: "select",
    sheds_bits=True))
_lower("dot", QLowering(
    rule=_dot_rule,
    plan=_dot_plan,
    evaluate=_dot_evaluate,
    error=_dot_error,
    c=_dot_c,
    cost_class=lambda n, p: "dot",
    sheds_bits=True))
_lower("guard", QLowering(
    rule=_guard_rule,
    plan=_guard_plan,
    evaluate=lambda n, vals, p: np.clip(vals[0], p["lo"], p["hi"]),
    error=lambda n, args, vals, errs: errs[0],
    c=_sat_c,
    cost_class=lambda n, p: "sat"))
_lower("tanh", QLowering(
    rule=_tanh_rule,
    plan=lambda n, args: {"qx": args[0].q},
    evaluate=lambda n, vals, p: F.tanh(vals[0], p["qx"]),
    error=lambda n, args, vals, errs: errs[0] + F.TANH_ERR,
    c=lambda pr, i, n, p: f"pec_tanh({pr.ref(n.args[0])}, {p['qx'] - F.TANH_STEP_BITS})",
    cost_class=lambda n, p: "tanh",
    bounded=lambda n, iv, err: 1.0))


# --- the table's entry points, as the passes, the emulator and the printer call them ---------
def lowering(name: str) -> QLowering:
    try:
        return LOWERING[name]
    except KeyError:
        raise ValueError(f"no Q-format lowering of operation {name!r}") from None


def plan(n, args) -> dict:
    """The integer recipe for node ``n`` (Q formats assigned), shared by the C and the emulator."""
    return lowering(n.op).plan(n, args)


def evaluate(n, args, vals):
    """Evaluate node ``n`` on operand values ``vals`` (int64 arrays), as the C does: the
    result wraps to int32 (on a valid input nothing wraps; see codegen.fxp.harden)."""
    return F.wrap32(lowering(n.op).evaluate(n, vals, plan(n, args)))


def running_error(n, args, vals, errs):
    """Per-vector bound on |fixed - real| for node ``n`` (running error analysis)."""
    return lowering(n.op).error(n, args, vals, errs)


def fixed_magnitude(n, iv, err: float) -> float:
    """Bound on |fixed value|: the real interval widened by the error bound, except where
    the value is bounded by construction (ratio01, tanh, sat)."""
    lo = LOWERING.get(n.op)
    if lo is not None and lo.bounded is not None:
        return lo.bounded(n, iv, err)
    return magnitude(iv) + err


def alias_of(n, args) -> int | None:
    """The operand whose integer node ``n`` is (a product by 2^e formed at the Q that keeps
    the operand's integer: no instruction), or None."""
    return n.args[plan(n, args)["pow2"][0]] if is_copy(n, args) else None


class QFormat(NumberFormat):
    """Q-format fixed point with IQmath semantics: every value an int32_t in its node's Q
    (range analysis, :mod:`codegen.fxp.ranges`, proves it fits), flags and indices int16_t,
    products floored and wrapping as _IQNmpy, literals INT32_C."""
    name = "q"
    C_TYPES = {VALUE: "int32_t", FLAG: "int16_t", INDEX: "int16_t", REGISTER: "uint16_t"}
    RANGES = {"int16_t": (-(2 ** 15), 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1), "int32_t": (F.INT32_MIN, F.INT32_MAX)}

    def c_type(self, kind: str) -> str:
        return self.C_TYPES[kind]

    def value_range(self, kind: str) -> tuple[int, int]:
        return self.RANGES[self.C_TYPES[kind]]

    def c_literal(self, value: int) -> str:
        return f"INT32_C({int(value)})"

    def c_max(self, kind: str) -> str:
        return {"int32_t": "INT32_MAX", "int16_t": "INT16_MAX", "uint16_t": "UINT16_MAX"}[self.C_TYPES[kind]]

    def lowering(self, op_name: str) -> QLowering:
        return lowering(op_name)

    def plan(self, n, args) -> dict:
        return plan(n, args)

    def evaluate(self, n, args, vals):
        return evaluate(n, args, vals)

    def alias_of(self, n, args) -> int | None:
        return alias_of(n, args)

    def running_error(self, n, args, vals, errs, v=None):
        return running_error(n, args, vals, errs)

    def cost_class(self, n, args) -> str:
        return lowering(n.op).cost_class(n, plan(n, args))

    def node_costs(self, n, args, compile_time: list[bool]) -> list[tuple[str, int | None]]:
        """The operation's cost class with its parameter (a shift count, a dot's length), plus
        the alignment shifts of its run-time operands (positive: right; the printer folds a
        compile-time operand's shift)."""
        p = plan(n, args)
        cls = lowering(n.op).cost_class(n, p)        # a product by 2^e: "shift", or "copy" (free)
        if "pow2" in p:
            param = p["shift"] - p["pow2"][1]
        elif n.op == "tanh":
            param = p["qx"] - F.TANH_STEP_BITS
        elif n.op == "dot":
            param = len(n.args)
        else:
            param = p.get("shift")
        out = [(cls, None if cls == "copy" else param)]
        for fixed, (qf, qt) in zip(compile_time, p.get("align", [])):
            if not fixed and qf != qt:
                out.append(("shift", qf - qt))
        return out

    dtype = np.int64
    largest = F.INT32_MAX
    title = "fixed point, TI C2000 / C28x"
    value_doc = ("Every value is an IQ number: int32_t holding round(x * 2^Q) in SI units, Q as below.",
                 "No division by a value not proven non-zero, no dynamic memory, no floating point.",
                 "its Q format keeps that interval in an int32.")
    vectors_doc = "the IQ integers the step reads and must write (Q formats: {name}.h)"   # the self-test header's
    relative_resolution = False   # a Q format resolves the same step everywhere
    hosts_estimators = True     # the PINN, identifier and health monitor hand their results to this step
    runtime_header = "pecgen_iq.h"
    preamble = ()

    def c_expr(self, pr, i: int, n, args) -> str:
        return lowering(n.op).c(pr, i, n, plan(n, args))

    def c_clamp(self, expr: str, lo: str, hi: str) -> str:
        return f"pec_sat({expr}, {lo}, {hi})"

    def quantise(self, value: float, q: int) -> int:
        return F.quantise(value, q)

    def store(self, values, q: int):
        lim = 2.0 ** 31 - 1
        return np.clip(np.round(np.asarray(values, dtype=float) * 2.0 ** q), -lim, lim).astype(np.int64)

    def stored(self, n) -> int:
        return plan(n, [])["int"]

    def real(self, v, q: int):
        return np.asarray(v, dtype=np.float64) * 2.0 ** -q

    def align(self, v, qf: int, qt: int):
        return F.align(v, qf, qt)

    def align_c(self, expr: str, qf: int, qt: int) -> str:
        if qf > qt:
            return f"({expr} >> {qf - qt})"
        if qf < qt:
            return f"pec_shl({expr}, {qt - qf})"
        return expr

    def align_loss(self, qf: int, qt: int) -> float:
        return F.shift_loss(qf, qt)

    def index(self, v, q: int):
        return np.asarray(v, dtype=np.int64) >> q

    def note(self, q: int) -> str:
        return f"IQ{q}"


Q = QFormat()
missing = sorted(set(OPS) - set(LOWERING))
if missing:
    raise ImportError(f"codegen.fxp.qformat lowers no {', '.join(missing)}: add a QLowering per operation")
