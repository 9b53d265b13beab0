"""Fixed-point primitives, exactly as the generated C computes them.

Values are int32 numbers with ``q`` fractional bits (IQ``q``), held in numpy int64 arrays.
These functions are the bit-exact emulator's primitives and mirror ``templates/pecgen_iq.h.j2``;
the operation table (:mod:`codegen.core.ops`) composes them into each IR operation:

* ``wrap32(x)``: x mod 2^32 as an int32;
* ``align(x, qf, qt)``: floor shift right (``x >> n``) or multiply by 2^n, wrapped;
* ``mpy(a, b, s)`` = ``(int32)(((int64)a * b) >> s)``: ``_IQNmpy`` (floor, wrap) for s = N;
* ``rmpy`` / ``rsmpy``: ``_IQNrmpy`` (round) and ``_IQNrsmpy`` (round, saturate);
* ``div(n, m, s)`` = C's truncating ``((int64)n << s) / m`` (``s`` may be negative: n >> -s);
* ``ratio01(n, m)`` = 2^30 if n >= m else ``(n << 30) / m`` (n >= 0, m > 0).

The error-bound rules (``err_*``) bound |fixed - real| given bounds on the operands; the
same rules serve the static analysis (magnitudes from intervals) and the per-vector
running analysis (magnitudes from values).
"""
from __future__ import annotations

import math

import numpy as np

INT32_MAX = 2 ** 31 - 1
INT32_MIN = -(2 ** 31)
Q_MAX = 48          # no node carries more fractional bits
Q_MIN_SHED = -8     # range analysis gives up fractional bits for the error's headroom down to this Q
Q_RATIO = 30        # ratio01 results are IQ30 in [0, 1]
MAX_PRODUCT_SHIFT = 62   # a 64-bit product of two int32 shifted right by at most this (pec_mpy_c)
Q_TANH = 30         # tanh results are IQ30
TANH_STEP_BITS = 6  # table step h = 2^-6 on |x| in [0, 8]
TANH_N = 8 << TANH_STEP_BITS
TANH_FRAC_BITS = 16
TANH_TABLE = tuple(int(round(math.tanh(k / (1 << TANH_STEP_BITS)) * (1 << Q_TANH))) for k in range(TANH_N + 1))
# |tanh_fixed(x) - tanh(x)| for an exact input: linear interpolation h^2/8 max|tanh''|
# (max |tanh''| = 4/(3 sqrt 3)), the 16-bit fraction, the table's and the product's
# rounding, and 1 - tanh(8) beyond the table
TANH_ERR = ((2.0 ** -TANH_STEP_BITS) ** 2 / 8 * 4 / (3 * math.sqrt(3)) + 2.0 ** -TANH_FRAC_BITS * 2.0 ** -TANH_STEP_BITS
            + 3 * 2.0 ** -Q_TANH + (1 - math.tanh(8.0)))
DIV_SHIFT_MAX = 31  # (int64)n << s stays in int64 for s <= 31


def fitq(mag: float, q_max: int = Q_MAX) -> int:
    """Most fractional bits with which |x| <= mag fits an int32 (with a relative margin)."""
    if mag <= 0:
        return q_max
    q = math.floor(math.log2(INT32_MAX / (mag * (1 + 2.0 ** -20))))
    return min(q, q_max)


def quantise(value: float, q: int) -> int:
    """Round a real constant to IQq (half away from zero: what a C literal would hold)."""
    scaled = value * 2.0 ** q
    r = math.floor(abs(scaled) + 0.5)
    r = int(math.copysign(r, scaled))
    if not INT32_MIN <= r <= INT32_MAX:
        raise OverflowError(f"constant {value} does not fit IQ{q}")
    return r


# --- primitives (numpy int64 arrays holding int32 values) ---------------------------------
def wrap32(x):
    """x mod 2^32 as an int32 (two's complement): what every C operation's result is. On a
    valid input nothing wraps (range analysis); on corrupted RAM the C wraps through uint32_t
    (codegen.fxp.harden) and so does this."""
    return ((np.asarray(x, dtype=np.int64) + (1 << 31)) & 0xFFFFFFFF) - (1 << 31)


def align(x, qf: int, qt: int):
    """x from IQqf to IQqt: a floor shift right, or a shift left that wraps (pec_shl)."""
    if qf > qt:
        return x >> (qf - qt)
    if qf < qt:
        return wrap32(np.asarray(x, dtype=np.int64) * (1 << (qt - qf)))
    return x


def mpy(a, b, s: int):
    return (np.asarray(a, dtype=np.int64) * b) >> s if s > 0 else np.asarray(a, dtype=np.int64) * b


def rmpy(a, b, s: int):
    p = np.asarray(a, dtype=np.int64) * b
    return (p + (1 << (s - 1))) >> s


def rsmpy(a, b, s: int):
    return np.clip(rmpy(a, b, s), INT32_MIN, INT32_MAX)


def tdiv(n, m):
    """C99 integer division: truncation toward zero."""
    n = np.asarray(n, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    q = np.abs(n) // np.abs(m)
    return np.where((n < 0) ^ (m < 0), -q, q)


def div(n, m, s: int):
    n = np.asarray(n, dtype=np.int64)
    num = n * (1 << s) if s >= 0 else n >> (-s)
    return tdiv(num, m)


def ratio01(n, m):
    n = np.asarray(n, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    one = np.int64(1 << Q_RATIO)
    safe_m = np.where(n >= m, 1, m)
    return np.where(n >= m, one, tdiv(n * one, safe_m))


def tanh(x, qx: int):
    """Interpolated-table tanh of IQqx values, result IQ30 (see pecgen_tanh.h)."""
    x = np.asarray(x, dtype=np.int64)
    s = qx - TANH_STEP_BITS
    fb = min(s, TANH_FRAC_BITS)
    a = np.abs(x)
    idx = a >> s
    inside = idx < TANH_N
    idx_c = np.minimum(idx, TANH_N - 1)
    frac = (a - (idx_c << s)) >> (s - fb)
    tab = np.array(TANH_TABLE, dtype=np.int64)
    y = tab[idx_c] + (((tab[idx_c + 1] - tab[idx_c]) * frac) >> fb)
    y = np.where(inside, y, tab[TANH_N])
    return np.where(x < 0, -y, y)


def wraps(x) -> bool:
    x = np.asarray(x)
    return bool(np.any(x > INT32_MAX) or np.any(x < INT32_MIN))


# --- error rules --------------------------------------------------------------------------
def shift_loss(qf: int, qt: int) -> float:
    """Most a floor shift from IQqf to IQqt can lose."""
    return 2.0 ** -qt - 2.0 ** -qf if qf > qt else 0.0


def err_mul(ma, mb, ea, eb, qr: int, s: int):
    """|a_t b_t - fixed| with |a_f| <= ma, |b_f| <= mb."""
    return ma * eb + mb * ea + ea * eb + (2.0 ** -qr if s > 0 else 0.0)


def err_div(mq, den_true_min, en, em, qr: int):
    """|n_t/m_t - fixed|: (e_n + |n_f/m_f| e_m) / |m_t| plus the truncation LSB."""
    return (en + mq * em) / den_true_min + 2.0 ** -qr
