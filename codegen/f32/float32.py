"""IEEE float32 as the F28379D's float units compute it: how each operation of the table
(:mod:`codegen.core.ops`) is computed in it, a sibling of :mod:`codegen.fxp.qformat`.

The target's rules (docs/float32.md, with TI's documents):

* rounding: round to nearest, ties to even (RNDF32 = 1, which the generated code sets;
  the reset value 0 is round toward zero);
* a denormal operand is read as zero, a denormal result is flushed to zero (the host build
  sets MXCSR's DAZ and FTZ; the emulator flushes after every operation);
* no fused multiply-add: the FPU32's MACF32 and the CLA's MMACF32 round the product, then
  the sum; the C is built with ``-ffp-contract=off`` and the emulator rounds each operation;
* division: on the C28x's TMU, DIVF32, whose bits TI does not specify (its error bound is
  modelled); on the CLA, which has no divide, MEINVF32's reciprocal estimate (~8 bits) and
  two Newton steps, whose error bound follows from the estimate's.

Each :class:`FLowering` holds the interval rule (the real result's interval and a proven
bound on |float - real|), the evaluation (numpy float32, bit for bit the host C), the
per-vector running error bound, the C expression and the cost class the target prices.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from codegen.core.numformat import FLAG, INDEX, REGISTER, VALUE, NumberFormat
from codegen.core.ops import INTERVALS, OPS, describe, guard_binds, interval, magnitude
from codegen.errors import RangeError

F32 = np.float32
U = 2.0 ** -24                 # unit round-off of round-to-nearest (half an ulp, relative)
TINY = 2.0 ** -126             # the smallest normal: below it a result is flushed to zero
FLT_MAX = float(np.finfo(np.float32).max)
EST_BITS = 8                   # MEINVF32: "an estimate of 1/X accurate to approximately 8 bits" (SPRUHM8)
EST_REL = 2.0 ** -(EST_BITS - 1)   # the estimate's relative error bound we carry: 2^-7, one bit of margin
NEWTON_STEPS = 2
TMU_DIV_ULPS = 1.0             # DIVF32 (TMU): TI gives no bit-level figure; modelled as within 1 ulp


def flush(x):
    """FTZ/DAZ: a denormal becomes a zero of the same sign."""
    x = np.asarray(x, dtype=F32)
    return np.where(np.abs(x) < F32(TINY), np.copysign(F32(0), x), x).astype(F32)


def f32(v) -> float:
    """The float32 nearest a real constant (round to nearest even), flushed as the target reads it."""
    return float(flush(F32(v)))


def inv_estimate(y):
    """The host model of MEINVF32: 1/y rounded, then cut to 8 significant bits. Its bits are
    not the CLA's; the verification carries EST_REL, which any estimate within TI's accuracy
    meets, so the decisions are proven for the CLA's own estimate too."""
    r = flush(F32(1) / np.asarray(y, dtype=F32))
    return (r.view(np.uint32) & np.uint32(0xFFFF8000)).view(F32)


def newton_rel(e0: float = EST_REL, steps: int = NEWTON_STEPS) -> float:
    """Relative error bound of r <- r (2 - y r), ``steps`` times, each operation rounded:
    with y r = 1 + e, the rounded step gives 1/y (1 - e^2 - d1 (1+e)^2 ...)(1+d2)(1+d3)."""
    e = e0
    for _ in range(steps):
        e = (e * e + U * (1 + e) ** 2) * (1 + U) ** 2 + ((1 + U) ** 2 - 1)
    return e


@dataclass(frozen=True)
class Division:
    """How a target divides: its C, its host model, its relative error and its cost class."""
    name: str
    rel: float                 # relative error bound of the quotient (before the final product, for newton)
    cost_class: str
    doc: str

    def evaluate(self, x, y):
        if self.name == "newton":
            r = inv_estimate(y)
            for _ in range(NEWTON_STEPS):
                r = flush(r * flush(F32(2) - flush(y * r)))
            return flush(x * r)
        return flush(np.asarray(x, dtype=F32) / np.asarray(y, dtype=F32))

    @property
    def quotient_rel(self) -> float:
        """Relative error bound of x / y as computed."""
        if self.name == "newton":
            return (1 + self.rel) * (1 + U) - 1
        return self.rel


IEEE_DIV = Division("ieee", U, "f32.div", "x / y, correctly rounded (the host; a reference)")
TMU_DIV = Division("tmu", TMU_DIV_ULPS * 2 * U, "f32.div",
                   "x / y: the TMU's DIVF32 (--tmu_support=tmu0); within 1 ulp, modelled")
CLA_DIV = Division("newton", newton_rel(), "f32.div",
                   "x * r, r = MEINVF32(y) refined by two Newton steps r (2 - y r)")


@dataclass(frozen=True)
class FLowering:
    """One operation in float32."""
    rule: Callable             # (fmt, node, analysed operands, index[, divisor floor]) -> (interval, err)
    evaluate: Callable         # (fmt, node, operand values) -> float32 array
    error: Callable            # (fmt, node, operands, values, errors, result) -> per-vector bound
    c: Callable                # (printer, node index, node) -> C expression
    cost_class: Callable       # (fmt, node) -> name priced by the target's cost model
    divides: bool = False      # the rule takes the divisor's structural floor (codegen.f32.ranges)


LOWERING: dict[str, FLowering] = {}


def _lower(name: str, lo: FLowering) -> None:
    LOWERING[name] = lo


def _round(mag: float) -> float:
    """What rounding a result of magnitude <= mag loses, the flush to zero included."""
    return U * mag + TINY


def _runround(v, prop):
    """The same per vector: |fl(p) - p| <= U |p| and |p| <= |fl(p)| (1 + 2U); a flushed
    result was below TINY."""
    return U * _fv(v) * (1 + 2 * U) + TINY


def _fv(v):
    return np.abs(np.asarray(v, dtype=np.float64))


# --- add, sub, neg, min, max ------------------------------------------------------------
def _addsub_rule(fmt, n, a, i):
    x, y = a
    iv = interval(n, a)
    prop = x.err + y.err
    return iv, prop + _round(magnitude(iv) + prop)


def _addsub_error(fmt, n, args, vals, errs, v):
    prop = errs[0] + errs[1]
    return prop + _runround(v, prop)


def _minmax_rule(fmt, n, a, i):
    x, y = a
    return interval(n, a), max(x.err, y.err)


def _binary_c(sym: str):
    return lambda pr, i, n: f"{pr.ref(n.args[0])} {sym} {pr.ref(n.args[1])}"


def _call_c(fn: str):
    return lambda pr, i, n: f"{fn}({', '.join(pr.ref(a) for a in n.args)})"


# --- mul ----------------------------------------------------------------------------------
def _mul_rule(fmt, n, a, i):
    x, y = a
    iv = interval(n, a)
    prop = magnitude(x.interval) * y.err + magnitude(y.interval) * x.err + x.err * y.err
    return iv, prop + _round(magnitude(iv) + prop)


def _mul_error(fmt, n, args, vals, errs, v):
    prop = _fv(vals[0]) * errs[1] + _fv(vals[1]) * errs[0] + errs[0] * errs[1]
    return prop + _runround(v, prop)


# --- div, ratio01: the target's division (Division) ----------------------------------------
def _divisor_floor(n, i, y, floor: float | None) -> float:
    """A lower bound on |y| and on |y computed|: the interval widened by the error, or where the
    divisor is max(c, .) with a constant c > 0 (tau's guard), c: its real value and its float are
    both >= c then, whatever the error. > 0, or the division is refused."""
    if floor is not None and floor > TINY and y.interval[0] >= floor:
        return floor
    lo, hi = y.interval[0] - y.err, y.interval[1] + y.err
    if lo <= TINY and hi >= -TINY:
        raise RangeError(f"{describe(n, i)}: the divisor's interval [{y.interval[0]:.6g}, {y.interval[1]:.6g}] "
                         f"(error {y.err:.3g}) reaches zero: float32 cannot prove the division finite",
                         node=describe(n, i))
    return min(abs(lo), abs(hi))


def _div_rule(fmt, n, a, i, floor=None):
    """|x'/y' - x/y| <= e_x / |y| + |x'| e_y / (|y| |y'|), both |y| and |y'| >= y_min."""
    x, y = a
    y_min = _divisor_floor(n, i, y, floor)
    iv = INTERVALS["div"](n, a)           # the quotient's (ratio01 clamps it after)
    prop = x.err / y_min + (magnitude(x.interval) + x.err) * y.err / (y_min * y_min)
    rel = fmt.division.quotient_rel
    return iv, prop + rel * (magnitude(iv) + prop) * (1 + 2 * rel) + TINY


def _div_error(fmt, n, args, vals, errs, v):
    yv = np.maximum(_fv(vals[1]), TINY)
    prop = (_fv(vals[0]) * errs[1] + yv * errs[0]) / (yv * np.maximum(yv - errs[1], TINY))
    rel = fmt.division.quotient_rel
    return prop + rel * _fv(v) * (1 + 2 * rel) + TINY


def _ratio_rule(fmt, n, a, i, floor=None):
    x, y = a
    if x.interval[0] < 0 or y.interval[0] <= 0:
        raise RangeError(f"{describe(n, i)}: ratio01 needs n >= 0 and m > 0")
    iv, err = _div_rule(fmt, n, a, i, floor)
    return (min(1.0, iv[0]), min(1.0, iv[1])), min(err, 1.0 + x.err)


def _ratio_error(fmt, n, args, vals, errs, v):
    """Where n' - m' exceeds both errors the exact n >= m too, so the exact ratio clamps to 1:
    the error is |v - 1| (0 where the computed one clamps too; CCM, tau = 1). Elsewhere the
    quotient's bound, at most 1 + e_n."""
    gap = np.asarray(vals[0], dtype=np.float64) - np.asarray(vals[1], dtype=np.float64)
    clamped = gap > errs[0] + errs[1]
    general = np.minimum(_div_error(fmt, n, args, vals, errs, v), 1.0 + errs[0])
    return np.where(clamped, np.abs(1.0 - np.asarray(v, dtype=np.float64)), general)


def _div_c(pr, i, n):
    return f"pec_fdiv({pr.ref(n.args[0])}, {pr.ref(n.args[1])})"


# --- sat, guard: constant bounds, each the float32 nearest it ------------------------------
def _bound_loss(n) -> float:
    return max(abs(n.lo - f32(n.lo)), abs(n.hi - f32(n.hi)))


def _sat_rule(fmt, n, a, i):
    (x,) = a
    return interval(n, a), x.err + _bound_loss(n)


def _sat_evaluate(fmt, n, vals):
    x = vals[0]
    return np.where(x > F32(f32(n.lo)), np.where(x < F32(f32(n.hi)), x, F32(f32(n.hi))), F32(f32(n.lo))).astype(F32)


def _sat_c(pr, i, n):
    return f"pec_fsat({pr.ref(n.args[0])}, {pr.lit(f32(n.lo))}, {pr.lit(f32(n.hi))})"


def _sat_error(fmt, n, args, vals, errs, v):
    """Clamping is 1-Lipschitz: the operand's error plus the bounds' own rounding; where the
    operand lies beyond a bound by more than its error, the real value clamps there too and only
    that bound's rounding is left (i_L_ref at i_ref_max)."""
    x = np.asarray(vals[0], dtype=np.float64)
    lo, hi = f32(n.lo), f32(n.hi)
    beyond = (x >= hi + errs[0]) & (hi <= n.hi) | (x <= lo - errs[0]) & (lo >= n.lo)
    clamped = np.where(x >= hi, abs(n.hi - hi), abs(n.lo - lo))
    return np.where(beyond, clamped, errs[0] + _bound_loss(n))


def _guard_rule(fmt, n, a, i):
    (x,) = a
    if guard_binds(n, x):
        raise RangeError(f"{describe(n, i)}: a guard must not bind on a valid value")
    return x.interval, x.err


# --- ge, select: the protection's logic -----------------------------------------------------
def _ge_rule(fmt, n, a, i):
    x, y = a
    if x.interval[0] - x.err >= y.interval[1] + y.err:
        return (1.0, 1.0), 0.0
    if x.interval[1] + x.err < y.interval[0] - y.err:
        return (0.0, 0.0), 0.0
    return (0.0, 1.0), 0.0 if x.err == 0 and y.err == 0 else 1.0


def _ge_error(fmt, n, args, vals, errs, v):
    margin = errs[0] + errs[1]
    gap = np.abs(np.asarray(vals[0], dtype=np.float64) - np.asarray(vals[1], dtype=np.float64))
    return np.where((gap > margin) | (margin == 0), 0.0, 1.0)


def _select_rule(fmt, n, a, i):
    c, x, y = a
    iv = interval(n, a)
    err = max(x.err, y.err)
    if c.err > 0:
        err += iv[1] - iv[0]
    return iv, err


def _select_error(fmt, n, args, vals, errs, v):
    sure = np.where(np.asarray(vals[0]) != 0, errs[1], errs[2])
    spread = np.abs(np.asarray(vals[1], dtype=np.float64) - np.asarray(vals[2], dtype=np.float64))
    return np.where(errs[0] > 0, np.maximum(errs[1], errs[2]) + spread, sure)


# --- dot: sum_k w_k x_k, each product and each partial sum rounded (no fused multiply-add) --
def _dot_evaluate(fmt, n, vals):
    acc = None
    for w, x in zip(n.weights, vals):
        p = flush(F32(f32(w)) * np.asarray(x, dtype=F32))
        acc = p if acc is None else flush(acc + p)
    return acc


def _dot_rule(fmt, n, a, i):
    prop = 0.0
    total = 0.0
    for w, x in zip(n.weights, a):
        prop += abs(w) * x.err + abs(w - f32(w)) * (magnitude(x.interval) + x.err)
        total += abs(w) * (magnitude(x.interval) + x.err)
    k = len(a)
    gamma = 2 * k * U / (1 - 2 * k * U)
    return interval(n, a), prop + gamma * (total + prop) + 2 * k * TINY


def _dot_error(fmt, n, args, vals, errs, v):
    k = len(args)
    gamma = 2 * k * U / (1 - 2 * k * U)
    prop = sum(abs(w) * e + abs(w - f32(w)) * (_fv(x) + e) for w, x, e in zip(n.weights, vals, errs))
    total = sum(abs(w) * (_fv(x) + e) for w, x, e in zip(n.weights, vals, errs))
    return prop + gamma * (total + prop) + 2 * k * TINY


def _dot_c(pr, i, n):
    terms = [f"{pr.lit(f32(w))} * {pr.ref(a)}" for w, a in zip(n.weights, n.args)]
    return " + ".join(terms)


def _tanh_rule(fmt, n, a, i):
    raise RangeError(f"{describe(n, i)}: float32 has no tanh kernel yet: the PINN stays in Q format "
                     "(codegen.fxp), where pecgen_tanh.h computes it", node=describe(n, i))


def _const_rule(fmt, n, a, i):
    return (n.value, n.value), abs(n.value - f32(n.value))


def _cls(name: str):
    return lambda fmt, n: name


_lower("const", FLowering(
    rule=_const_rule,
    evaluate=lambda fmt, n, vals: F32(f32(n.value)),
    error=lambda fmt, n, args, vals, errs, v: n.err,
    c=lambda pr, i, n: pr.lit(f32(n.value)),
    cost_class=_cls("none")))
_lower("add", FLowering(_addsub_rule, lambda fmt, n, v: flush(v[0] + v[1]), _addsub_error,
                        _binary_c("+"), _cls("f32.add")))
_lower("sub", FLowering(_addsub_rule, lambda fmt, n, v: flush(v[0] - v[1]), _addsub_error,
                        _binary_c("-"), _cls("f32.add")))
_lower("neg", FLowering(
    rule=lambda fmt, n, a, i: (interval(n, a), a[0].err),
    evaluate=lambda fmt, n, v: (-np.asarray(v[0], dtype=F32)).astype(F32),
    error=lambda fmt, n, args, vals, errs, v: errs[0],
    c=lambda pr, i, n: f"-{pr.ref(n.args[0])}",
    cost_class=_cls("f32.neg")))
_lower("mul", FLowering(_mul_rule, lambda fmt, n, v: flush(v[0] * v[1]), _mul_error, _binary_c("*"),
                        _cls("f32.mul")))
_lower("div", FLowering(
    rule=_div_rule,
    evaluate=lambda fmt, n, v: fmt.division.evaluate(v[0], v[1]),
    error=_div_error,
    c=_div_c,
    cost_class=lambda fmt, n: fmt.division.cost_class,
    divides=True))
_lower("ratio01", FLowering(
    rule=_ratio_rule,
    evaluate=lambda fmt, n, v: (lambda r: np.where(r < F32(1), r, F32(1)).astype(F32))(fmt.division.evaluate(v[0], v[1])),
    error=_ratio_error,
    c=lambda pr, i, n: f"pec_fratio01({pr.ref(n.args[0])}, {pr.ref(n.args[1])})",
    cost_class=lambda fmt, n: "f32.ratio01",
    divides=True))
_lower("min", FLowering(_minmax_rule, lambda fmt, n, v: np.where(v[0] < v[1], v[0], v[1]).astype(F32),
                        lambda fmt, n, args, vals, errs, v: np.maximum(errs[0], errs[1]),
                        _call_c("pec_fmin"), _cls("f32.minmax")))
_lower("max", FLowering(_minmax_rule, lambda fmt, n, v: np.where(v[0] > v[1], v[0], v[1]).astype(F32),
                        lambda fmt, n, args, vals, errs, v: np.maximum(errs[0], errs[1]),
                        _call_c("pec_fmax"), _cls("f32.minmax")))
_lower("sat", FLowering(_sat_rule, _sat_evaluate, _sat_error, _sat_c, _cls("f32.sat")))
_lower("guard", FLowering(_guard_rule, _sat_evaluate, lambda fmt, n, args, vals, errs, v: errs[0], _sat_c,
                          _cls("f32.sat")))
_lower("ge", FLowering(
    rule=_ge_rule,
    evaluate=lambda fmt, n, v: np.where(v[0] >= v[1], F32(1), F32(0)).astype(F32),
    error=_ge_error,
    c=lambda pr, i, n: f"({pr.ref(n.args[0])} >= {pr.ref(n.args[1])}) ? 1.0f : 0.0f",
    cost_class=_cls("f32.compare")))
_lower("select", FLowering(
    rule=_select_rule,
    evaluate=lambda fmt, n, v: np.where(np.asarray(v[0]) != 0, v[1], v[2]).astype(F32),
    error=_select_error,
    c=lambda pr, i, n: f"({pr.ref(n.args[0])} != 0.0f) ? {pr.ref(n.args[1])} : {pr.ref(n.args[2])}",
    cost_class=_cls("f32.select")))
_lower("dot", FLowering(_dot_rule, _dot_evaluate, _dot_error, _dot_c, lambda fmt, n: "f32.dot"))
_lower("tanh", FLowering(_tanh_rule, lambda fmt, n, v: np.tanh(v[0]).astype(F32),
                         lambda fmt, n, args, vals, errs, v: errs[0], lambda pr, i, n: "", _cls("none")))


def lowering(name: str) -> FLowering:
    try:
        return LOWERING[name]
    except KeyError:
        raise ValueError(f"no float32 lowering of operation {name!r}") from None


def c_literal(value) -> str:
    """A float32 constant: the shortest decimal that reads back to the same float32, with 'f'."""
    v = F32(value)
    if v == 0:
        return "0.0f"
    text = np.format_float_scientific(v, unique=True, trim="0") if not (1e-4 <= abs(v) < 1e7) \
        else np.format_float_positional(v, unique=True, trim="0")
    if "." not in text and "e" not in text:
        text += ".0"
    if F32(float(text)) != v:
        raise AssertionError(f"internal: float literal {text} does not read back as {v!r}")
    return f"{text}f"


class F32Format(NumberFormat):
    """IEEE float32, round to nearest even, denormals flushed, no fused multiply-add; the
    division is the target's (:class:`Division`). Flags and indices stay int16_t."""
    C_TYPES = {VALUE: "float", FLAG: "int16_t", INDEX: "int16_t", REGISTER: "uint16_t"}
    RANGES = {"int16_t": (-(2 ** 15), 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1), "float": (-FLT_MAX, FLT_MAX)}
    dtype = np.float32
    largest = FLT_MAX
    vectors_doc = "the float32 values the step reads and must write, bit for bit"   # the self-test header's
    relative_resolution = True   # a float resolves relative to the value: the model avoids cancellation (model._candidate)
    hosts_estimators = False     # the PINN, identifier and health monitor hand their results to this step
    runtime_header = "pecgen_f32.h"
    preamble = ("PEC_F32_ROUNDING();   /* RNDF32 = 1: round to nearest even (pecgen_f32.h) */",)

    def __init__(self, division: Division):
        self.division = division
        self.name = f"f32/{division.name}"
        self.unit = {"newton": "CLA", "tmu": "C28x FPU32 + TMU", "ieee": "host"}[division.name]
        self.title = f"IEEE float32, TI C2000 {self.unit}"
        self.value_doc = (
            "Every value is an IEEE float32 in SI units; flags and indices are int16_t.",
            "No division by a value not proven non-zero, no overflow or NaN inside the envelope (proven), no dynamic memory.",
            "its round-off bound is proven per statement (codegen/f32).")

    def c_expr(self, pr, i: int, n, args) -> str:
        return lowering(n.op).c(pr, i, n)

    def c_clamp(self, expr: str, lo: str, hi: str) -> str:
        return f"pec_fsat({expr}, {lo}, {hi})"

    def c_type(self, kind: str) -> str:
        return self.C_TYPES[kind]

    def value_range(self, kind: str):
        return self.RANGES[self.C_TYPES[kind]]

    def c_literal(self, value) -> str:
        return c_literal(value)

    def c_max(self, kind: str) -> str:
        return {"float": "FLT_MAX", "int16_t": "INT16_MAX", "uint16_t": "UINT16_MAX"}[self.C_TYPES[kind]]

    def lowering(self, op_name: str) -> FLowering:
        return lowering(op_name)

    def plan(self, n, args) -> dict:
        return {}

    def evaluate(self, n, args, vals):
        out = lowering(n.op).evaluate(self, n, [np.asarray(v, dtype=F32) for v in vals])
        return np.asarray(out, dtype=F32)

    def running_error(self, n, args, vals, errs, v):
        return lowering(n.op).error(self, n, args, vals, errs, v)

    def cost_class(self, n, args=None) -> str:
        return lowering(n.op).cost_class(self, n)

    def node_costs(self, n, args, compile_time) -> list[tuple[str, int | None]]:
        """One instruction class per operation (a dot: its length); no alignment in float."""
        return [(self.cost_class(n, args), len(n.args) if n.op == "dot" else None)]

    def alias_of(self, n, args) -> int | None:
        return None

    def quantise(self, value: float, q=None) -> float:
        return f32(value)

    def store(self, values, q=None):
        return flush(np.clip(np.asarray(values, dtype=np.float64), -FLT_MAX, FLT_MAX))

    def stored(self, n) -> float:
        return f32(n.value)

    def real(self, v, q=None):
        return np.asarray(v, dtype=np.float64)

    def align(self, v, qf=None, qt=None):
        return v

    def align_c(self, expr: str, qf=None, qt=None) -> str:
        return expr

    def align_loss(self, qf=None, qt=None) -> float:
        return 0.0

    def index(self, v, q=None):
        return np.asarray(v, dtype=np.float64).astype(np.int64)

    def note(self, q=None) -> str:
        return "f32"


FORMATS = {d.name: F32Format(d) for d in (IEEE_DIV, TMU_DIV, CLA_DIV)}
missing = sorted(set(OPS) - set(LOWERING))
if missing:
    raise ImportError(f"codegen.f32.float32 lowers no {', '.join(missing)}: add an FLowering per operation")
if not math.isfinite(CLA_DIV.rel) or CLA_DIV.rel > 8 * U:
    raise ImportError(f"internal: two Newton steps from a 2^-{EST_BITS - 1} estimate leave {CLA_DIV.rel:.3g}")
