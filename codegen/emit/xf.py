"""The small software floating point of ``pecgen_xf.h`` (templates/pecgen_xf.h.j2), for what
fixed point cannot range-prove: a window's least squares (the capacitor health monitor,
codegen/estimators/health.py) and the windowed identifier's features (codegen/estimators/identifier_features.py).

A value is m * 2^e with 2^30 <= |m| <= 2^31, or m = 0. Products are formed in int64, every
rounding is a floor, a quotient is truncated as C99 divides. Each function here follows its C
operation for operation, so the two agree bit for bit; ``XF_COST`` prices each C function's
worst path in the target's cost classes (pecgen audit)."""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from codegen import __version__
from codegen.emit import printer as emit


@dataclass(frozen=True)
class XF:
    """m * 2^e with 2^30 <= |m| <= 2^31, or m = 0 (e = 0)."""
    m: int
    e: int


def xf_norm(p: int, e: int) -> XF:
    """An integer p * 2^e (|p| < 2^63) as an XF: shifted right (floor) or scaled up."""
    if p == 0:
        return XF(0, 0)
    while p >= 2 ** 31 or p < -(2 ** 31):
        p >>= 1
        e += 1
    while -(2 ** 30) < p < 2 ** 30:
        p *= 2
        e -= 1
    return XF(p, e)


def xf_mul(a: XF, b: XF) -> XF:
    return xf_norm(a.m * b.m, a.e + b.e) if a.m and b.m else XF(0, 0)


def _shr(x: int, s: int) -> int:
    return x >> min(s, 62)


def xf_add(a: XF, b: XF) -> XF:
    if a.m == 0:
        return b
    if b.m == 0:
        return a
    e = max(a.e, b.e)
    return xf_norm(_shr(a.m, e - a.e) + _shr(b.m, e - b.e), e)


def xf_neg(a: XF) -> XF:
    return xf_norm(-a.m, a.e)


def xf_sub(a: XF, b: XF) -> XF:
    return xf_add(a, xf_neg(b))


def _div_trunc(n: int, d: int) -> int:
    """C99's integer division: the quotient truncated toward zero."""
    q = abs(n) // abs(d)
    return q if (n < 0) == (d < 0) else -q


def xf_div(a: XF, b: XF) -> XF:
    """a / b: (a.m 2^31) / b.m, truncated as C divides (0 where either is 0)."""
    if a.m == 0 or b.m == 0:
        return XF(0, 0)
    return xf_norm(_div_trunc(a.m * 2 ** 31, b.m), a.e - b.e - 31)


def xf_sqrt(a: XF) -> XF:
    """sqrt(a) for a >= 0 (floor of the integer square root of the mantissa's 62 bits)."""
    if a.m <= 0:
        return XF(0, 0)
    m, e = a.m, a.e
    if e % 2:
        m, e = 2 * m, e - 1
    return xf_norm(math.isqrt(m * 2 ** 30), (e - 30) // 2)


def xf_gt(a: XF, b: XF) -> bool:
    return xf_sub(a, b).m > 0


def xf_to_iq(a: XF, q: int) -> int:
    """a in IQq, floor, saturated to int32."""
    s = a.e + q
    if a.m == 0:
        return 0
    if s >= 0:
        return max(-(2 ** 31), min(2 ** 31 - 1, a.m * 2 ** min(s, 2)))   # |m| >= 2^30: s >= 1 saturates
    return a.m >> min(-s, 62)


def xf_const(x: float) -> XF:
    """The XF nearest x (generation time)."""
    if x == 0:
        return XF(0, 0)
    f, e = math.frexp(x)                  # x = f 2^e, 0.5 <= |f| < 1
    m = round(f * 2 ** 31)
    return xf_norm(m, e - 31)


# ln(a), a > 0: a = x' 2^k with x' in [sqrt(1/2), sqrt(2)), ln x' = 2 atanh(z), z = (x' - 1) / (x' + 1),
# |z| < 0.1716: the series to z^11 leaves 2 |z|^13 / 13 / (1 - z^2) < 2e-11
LN_TERMS = 6
SQRT2_M = math.floor(math.sqrt(2.0) * 2 ** 30)       # m above this: x' = m / 2^31


def ln_constants() -> dict[str, "XF"]:
    """ln 2 and the series' 2 / (2 j + 1), j = 0 .. LN_TERMS - 1 (generation time)."""
    out = {"ln2": xf_const(math.log(2.0)), "one": xf_const(1.0)}
    for j in range(LN_TERMS):
        out[f"c{2 * j + 1}"] = xf_const(2.0 / (2 * j + 1))
    return out


def xf_ln(a: XF) -> XF:
    """ln(a) for a > 0 (0 for a <= 0: the callers clamp their arguments above 0)."""
    if a.m <= 0:
        return XF(0, 0)
    k = ln_constants()
    hi = a.m > SQRT2_M
    x = XF(a.m, -31) if hi else XF(a.m, -30)
    e = a.e + (31 if hi else 30)
    z = xf_div(xf_sub(x, k["one"]), xf_add(x, k["one"]))
    w = xf_mul(z, z)
    p = k[f"c{2 * LN_TERMS - 1}"]
    for j in reversed(range(LN_TERMS - 1)):
        p = xf_add(xf_mul(p, w), k[f"c{2 * j + 1}"])
    return xf_add(xf_mul(z, p), xf_mul(xf_norm(e, 0), k["ln2"]))


def xf_float(a: XF) -> float:
    """The XF's value as a float (tests, reports)."""
    return math.ldexp(a.m, a.e)


# --- what it costs: worst paths as counts of the target's cost classes (codegen/targets/c28x/cost.yaml).
# A cost is a list of blocks (the classes of one pass, the passes on the worst path): the cycles
# count every pass, the code words each block once.

Cost = list  # [(Counter, passes), ...]


def _c(passes: int = 1, **counts: float) -> Cost:
    return [(Counter({k.replace("__", "."): v for k, v in counts.items()}), passes)]


# pec_xf_norm: its search by halves, 6 tests and a shift right, or 5 and a doubling (exclusive)
XF_NORM = _c(compare__int64=3, store=2) + _c(7, norm_step=1)
XF_COST: dict[str, Cost] = {"norm": XF_NORM}
XF_COST["mul"] = _c(compare=2, mul__int64=1, add=1) + XF_NORM
XF_COST["add"] = _c(compare=2, select=1, add=2, shift__int64=2, add__int64=1) + XF_NORM
XF_COST["neg"] = _c(add__int64=1) + XF_NORM
XF_COST["sub"] = XF_COST["neg"] + XF_COST["add"]
XF_COST["div"] = _c(compare=2, shift__int64=1, div__int64=1, add=2) + XF_NORM
XF_COST["sqrt"] = _c(compare=2, shift__int64=2, add=1, store=1) + _c(31, isqrt_step=1) + XF_NORM
XF_COST["gt"] = XF_COST["sub"] + _c(compare=1)
XF_COST["to_iq"] = _c(add=1, compare=2, mul__int64=1, compare__int64=2, select=1)


def times(cost: Cost, n: int) -> Cost:
    """``cost`` taken n times on the worst path (its code once)."""
    return [(body, passes * n) for body, passes in cost]


# pec_xf_ln: the range split, z's three operations, the series by Horner, k ln 2
XF_COST["ln"] = (_c(compare=2, select=2, add=1, store=2) + XF_COST["sub"] + times(XF_COST["add"], LN_TERMS + 1)
                 + XF_COST["div"] + times(XF_COST["mul"], LN_TERMS + 1) + XF_COST["norm"])


def literal(x: XF) -> str:
    """An XF as a C initialiser."""
    return f"{{ INT32_C({x.m}), {x.e} }}"


def render_header() -> str:
    """``pecgen_xf.h``, the runtime kernel the health monitor and the identifier's features share."""
    k = ln_constants()
    return emit.template_env().get_template("pecgen_xf.h.j2").render(
        version=__version__, ln_terms=LN_TERMS, sqrt2_m=SQRT2_M, ln_one=literal(k["one"]), ln2=literal(k["ln2"]),
        ln_series=", ".join(literal(k[f"c{2 * j + 1}"]) for j in range(LN_TERMS)))
