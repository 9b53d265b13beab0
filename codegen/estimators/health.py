"""The output capacitor's health monitor (issue 12 item 6a, pinn/health.py) as C for the
firmware: ``<spec>_health_observe()`` once per period it reads (one in ``health.every``),
``<spec>_health_t`` its window.

Per period (pinn/health.py's physics, both switch patterns) the four (i_L, v_o) samples, in
the step's IQ formats, become integers on fixed grids: currents on 2^-qi A, the v_o
differences on 2^-qv V, the interval times in EPWMCLK ticks. The regressors X (3 x 3) and the differences r (3)
are then exact integers of at most ``XBITS`` bits, and 12 times each inverse covariance is an
integer matrix, so the normal equations accumulate *exactly* in int64:
A += X' (12 W) X, g += X' (12 W) r. Over at most ``max_window`` periods they cannot overflow.

At the window's end the 3 x 3 generalised least squares with the prior on 1/C is solved in a
small software floating point (``pecgen_xf.h``: a 32-bit mantissa and an exponent; products
in int64; every rounding a floor), and gives ESR/ESR_0, C/C_0 and their sigmas in IQ20, and
the latched flags. The emulator here follows the C operation for operation, so the two agree
bit for bit; against pinn/health.py's float64 monitor on the same samples they agree to
rounding (tests/test_health_codegen.py).
"""
from __future__ import annotations

import ctypes
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from codegen import __version__
from codegen.core import contract
from codegen.emit import printer as emit
from codegen.emit import xf
from codegen.emit.xf import (
    XF_COST,
    Cost,
    _c,
    xf_add,
    xf_const,
    xf_div,
    xf_gt,
    xf_mul,
    xf_norm,
    xf_sqrt,
    xf_sub,
    xf_to_iq,
)
from codegen.errors import PecgenError
from codegen.spec.schema import Spec

XBITS = 20                 # |X|, |r| < 2^XBITS: a period adds < 3 * 2^XBITS * 36 * 2^XBITS < 2^47
QI_MAX = 12                # currents on a 2^-12 A grid at most (0.24 mA: a 12-bit i_L ADC's LSB is ~6 mA)
Q_OUT = 20                 # ESR/ESR_0, C/C_0 and their sigmas in IQ20


def _w12() -> np.ndarray:
    """12 times the inverse covariance of each kept subset of a period's three v_o differences
    (sigma_v^2 tridiag(-1, 2, -1): neighbours share a sample; bit k of the index: difference k
    kept), zero-padded: all integers. pinn/health.py's float monitor weighs by W12 / 12."""
    T = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])
    out = np.zeros((8, 3, 3), dtype=int)
    for mask in range(1, 8):
        keep = [k for k in range(3) if mask >> k & 1]
        out[mask][np.ix_(keep, keep)] = np.rint(12 * np.linalg.inv(T[np.ix_(keep, keep)]))
    return out


W12 = _w12()


# --- formats, from the spec -------------------------------------------------------------

def _diode_stage(spec: Spec) -> bool:
    return spec.plant is not None and spec.plant.rectifier == "diode"


def _watchable(spec: Spec) -> bool:
    """The monitor's physics is the diode stage's, and its noise model the plant's ADC. It reports
    the ESR as a multiple of converter.R_C, so a design without one has no monitor."""
    return _diode_stage(spec) and spec.converter.R_C > 0


def applies(spec: Spec) -> bool:
    """:func:`_watchable`, and one switching period per sample: the monitor samples inside the
    period, so a design with sampling.pwm_periods > 1 has none."""
    return _watchable(spec) and spec.pwm_periods == 1


def left_out_for_pwm_periods(spec: Spec) -> bool:
    """A design the monitor would watch but for sampling.pwm_periods > 1 (codegen.design.rules warns)."""
    return _watchable(spec) and spec.pwm_periods > 1


def left_out_for_esr(spec: Spec) -> bool:
    """A diode stage whose converter.R_C is 0 (or left out): no monitor (codegen.design.rules warns)."""
    return _diode_stage(spec) and spec.converter.R_C == 0


@dataclass(frozen=True)
class HealthFormats:
    """Everything the C and the emulator need, from the spec and the step's input formats."""
    name: str
    q_i: int                   # the step's i_L input IQ format
    q_v: int                   # the step's v_C input IQ format (the v_o samples come in it)
    qi: int                    # the currents' grid, 2^-qi A
    qv: int                    # the v_o differences' grid, 2^-qv V
    s1: int                    # the 1/C column's right shift
    ticks: int                 # the PWM period in EPWMCLK ticks
    i_min: int                 # contract.HEALTH_I_MIN on the qi grid
    window: int
    max_window: int
    i_clamp: tuple[int, int]   # the envelope in the inputs' IQ formats: samples are saturated to it,
    v_clamp: tuple[int, int]   # as the step saturates its own, so the bounds above hold
    consts: dict               # name -> XF
    soc_ticks: int = 0         # one conversion's ePWM ticks (:func:`soc_ticks`); 0: no ADC front end


def soc_ticks(spec: Spec) -> int:
    """The ePWM ticks one of the monitor's conversions takes: the sample window and the
    conversion of the slower of the i_L and v_C channels (the target's ADC; 290 ns for the shipped
    front ends). A module converts its SOCs one after another, so a period's four instants
    must lie at least this far apart, and the last this far before the next period's start
    (:func:`observable`). 0 where the spec has no ADC front ends (sensors:)."""
    sensors = spec.plant.sensors if spec.plant is not None else None
    adc = spec.target.device.adc
    if sensors is None or adc is None:
        return 0
    clk = spec.target.clock_hz
    latency = max(adc.latency(sensors[ch].source_impedance, clk) for ch in ("i_L", "v_C"))
    return math.ceil(latency * spec.target.pwm_clock_hz - 1e-9)


def observable(f: "HealthFormats", u: int, n_on: int) -> bool:
    """Whether the ADC can take a period's four samples on time: its instants are 0,
    first // 2, first and first + second // 2 ticks (first: the on interval where u = 1, the
    off interval where u = 0), so both halves must hold a conversion. The firmware pushes only
    such periods to the monitor, and sim/ (pinn.health.MonitoredMPC) leaves out the others."""
    return convertible(f.ticks, f.soc_ticks, u, n_on)


def instants(ticks: int, u: int, n_on: int) -> tuple[int, int, int]:
    """The ticks after a period's start of its three in-period samples: the middle of the first
    interval, the switching instant, the middle of the second (first: the on interval where
    u = 1, the off interval where u = 0), as sim's plant takes them (``Plant._sampled``)."""
    first = n_on if u else ticks - n_on
    return first // 2, first, first + (ticks - first) // 2


def convertible(ticks: int, soc: int, u: int, n_on: int) -> bool:
    """:func:`observable` for a period of ``ticks`` and conversions of ``soc`` ticks: each of
    the four samples (0 and :func:`instants`) ``soc`` after the last, and before the next
    period's start."""
    if not 0 < n_on < ticks:
        return False
    mid1, switch, mid2 = instants(ticks, u, n_on)
    return min(mid1, switch - mid1, mid2 - switch, ticks - mid2) >= soc


def formats(spec: Spec, q_i: int, q_v: int) -> HealthFormats:
    """The integer grids and the solve's constants (see the module docstring): qi and qv the
    finest grids on which a sum or a difference of two samples over the envelope stays below
    2^(XBITS-1), s1 the shift that does the same for the 1/C column."""
    h, c = spec.health, spec.converter
    i_lo, i_hi = spec.envelope.i_L          # the step saturates its inputs to the envelope
    v_lo, v_hi = spec.envelope.v_C
    N = contract.pwm_period_ticks(spec)
    tick = 1.0 / spec.target.pwm_clock_hz
    i_max = 2 * max(abs(i_lo), abs(i_hi))           # a difference, or a sum, of two currents
    qi = min(QI_MAX, XBITS - 1 - math.ceil(math.log2(i_max)))
    qv = XBITS - 1 - math.ceil(math.log2(max(v_hi - v_lo, 1e-6)))
    if q_i < qi or q_v < qv:
        raise PecgenError("health: the step's i_L or v_C input format is coarser than the monitor's grid; "
                          "fix: narrow envelope.i_L or envelope.v_C")
    if N >= 2 ** (XBITS - 1):
        raise PecgenError(f"health: a PWM period of {N} EPWMCLK ticks is beyond the monitor's {XBITS}-bit "
                          "regressors; fix: raise sampling.f_s or lower target.pwm_clock")
    col1 = i_max * 2 ** qi * N                      # (i_a + i_b) tau, on the qi grid, in ticks
    s1 = max(0, math.ceil(math.log2(col1 + 1)) - (XBITS - 1))
    per_period = 3 * 2 ** XBITS * 36 * 2 ** XBITS   # |sum_k X_ki (12 W X)_kj| < 2^47
    max_window = (2 ** 63 - 1) // per_period
    if h.window_periods > max_window:
        raise PecgenError(f"health.window_periods: {h.window_periods} periods could overflow the monitor's "
                          f"64-bit sums; fix: at most {max_window}")
    sigma_v = contract.adc_sigma(spec)[1]
    u0 = 2.0 ** -qi                                  # A
    u1 = 2.0 ** -qi * tick * 2 ** s1 / 2             # A s (the trapezoid's 1/2 in the unit)
    ur = 2.0 ** -qv                                  # V
    b0 = 1.0 / c.C
    p_b = 1.0 / (contract.HEALTH_PRIOR_B * b0) ** 2
    P = 12 * sigma_v ** 2 * p_b / u1 ** 2            # the prior's weight in the integer system
    consts = {
        "prior": P, "prior_rhs": P * u1 * b0 / ur,
        "eps": 1e-30 * 12 * sigma_v ** 2 / u0 ** 2,   # pinn.health.estimate's 1e-30 on A[0, 0]
        "esr": ur / (u0 * c.R_C), "var_esr": 12 * sigma_v ** 2 / (u0 * c.R_C) ** 2,
        "c": u1 / (ur * c.C), "sigma_c": math.sqrt(12) * sigma_v * u1 / (ur ** 2 * c.C),
        "ESR_max": h.ESR_max, "ESR_margin": (h.ESR_max - 1.0) / contract.HEALTH_Z_FLAG,
        "C_min": h.C_min, "C_margin": (1.0 - h.C_min) / contract.HEALTH_Z_FLAG,
    }
    i_min = round(contract.HEALTH_I_MIN * 2 ** qi)
    return HealthFormats(spec.c_prefix, q_i, q_v, qi, qv, s1, N, i_min, h.window_periods, max_window,
                         (math.ceil(i_lo * 2 ** q_i), math.floor(i_hi * 2 ** q_i)),
                         (math.ceil(v_lo * 2 ** q_v), math.floor(v_hi * 2 ** q_v)),
                         {k: xf_const(v) for k, v in consts.items()}, soc_ticks(spec))


# --- the emulator ------------------------------------------------------------------------

@dataclass
class HealthState:
    A: list                    # A00 A01 A02 A11 A12 A22
    g: list
    i_half: list
    n: int = 0
    C_low: int = 0
    ESR_high: int = 0

    @staticmethod
    def new() -> "HealthState":
        return HealthState([0] * 6, [0] * 3, [0, 0])


def round_shr(x: int, s: int) -> int:
    """x / 2^s to the nearest integer (halves up): a floor would bias every sample by half a
    step of the grid, and the differences with it (the identifier's features' grids too)."""
    return (x + (1 << (s - 1))) >> s if s > 0 else x


def observe(f: HealthFormats, s: HealthState, i_L, v_o, n_on: int, u: int, u_prev: int):
    """One period (the C's <spec>_health_observe): i_L, v_o the four samples as ints in the
    step's IQ formats, u its pattern and u_prev the pattern of the period before it (1: on
    first, so it ended with the switch off). Returns the window's outputs where it closed one,
    else None."""
    after_on_first = u_prev != 0
    if not 0 < n_on < f.ticks:
        return None
    N = f.ticks
    first, second = (n_on, N - n_on) if u else (N - n_on, n_on)
    t0, t1, t2 = first // 2, first - first // 2, second // 2
    I = [round_shr(min(max(x, f.i_clamp[0]), f.i_clamp[1]), f.q_i - f.qi) for x in i_L]
    v = [min(max(x, f.v_clamp[0]), f.v_clamp[1]) for x in v_o]
    r = [round_shr(v[k + 1] - v[k], f.q_v - f.qv) for k in range(3)]
    c0 = I[0] if (after_on_first and I[0] >= f.i_min) else 0
    if u:
        X = [[-c0, 0, -t0], [0, 0, -t1], [I[3], round_shr((I[2] + I[3]) * t2, f.s1), -t2]]
        keep = (True, True, I[3] >= f.i_min)
    else:
        X = [[I[1] - c0, round_shr((I[0] + I[1]) * t0, f.s1), -t0],
             [I[2] - I[1], round_shr((I[1] + I[2]) * t1, f.s1), -t1],
             [-(I[2] if I[2] >= f.i_min else 0), 0, -t2]]
        keep = (I[1] >= f.i_min or I[0] < f.i_min, I[2] >= f.i_min or I[1] < f.i_min, True)
    W = W12[keep[0] + 2 * keep[1] + 4 * keep[2]]
    WX = [[sum(int(W[k][l]) * X[l][j] for l in range(3)) for j in range(3)] for k in range(3)]
    for n, (i, j) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        s.A[n] += sum(X[k][i] * WX[k][j] for k in range(3))
    for i in range(3):
        s.g[i] += sum(WX[k][i] * r[k] for k in range(3))
    s.i_half[int(2 * s.n >= f.window)] += I[0]
    s.n += 1
    if s.n < f.window:
        return None
    out = estimate(f, s)
    s.A, s.g, s.i_half, s.n = [0] * 6, [0] * 3, [0, 0], 0
    return out


def estimate(f: HealthFormats, s: HealthState) -> dict:
    """The window's solve (the C's static health_estimate)."""
    k = f.consts
    A = [xf_norm(a, 0) for a in s.A]
    M00, M01, M02 = xf_add(A[0], k["eps"]), A[1], A[2]
    M11, M12, M22 = xf_add(A[3], k["prior"]), A[4], A[5]
    r0, r1, r2 = xf_norm(s.g[0], 0), xf_add(xf_norm(s.g[1], 0), k["prior_rhs"]), xf_norm(s.g[2], 0)
    c00 = xf_sub(xf_mul(M11, M22), xf_mul(M12, M12))
    c01 = xf_sub(xf_mul(M02, M12), xf_mul(M01, M22))
    c02 = xf_sub(xf_mul(M01, M12), xf_mul(M02, M11))
    c11 = xf_sub(xf_mul(M00, M22), xf_mul(M02, M02))
    c12 = xf_sub(xf_mul(M01, M02), xf_mul(M00, M12))
    det = xf_add(xf_add(xf_mul(M00, c00), xf_mul(M01, c01)), xf_mul(M02, c02))
    th0 = xf_div(xf_add(xf_add(xf_mul(c00, r0), xf_mul(c01, r1)), xf_mul(c02, r2)), det)
    th1 = xf_div(xf_add(xf_add(xf_mul(c01, r0), xf_mul(c11, r1)), xf_mul(c12, r2)), det)
    esr = xf_mul(th0, k["esr"])
    esr_sigma = xf_sqrt(xf_mul(xf_div(c00, det), k["var_esr"]))
    positive = th1.m > 0
    c_ratio = xf_div(k["c"], th1) if positive else None
    c_sigma = xf_div(xf_mul(xf_sqrt(xf_div(c11, det)), k["sigma_c"]), xf_mul(th1, th1)) if positive else None
    i1, i2 = s.i_half
    steady = int(20 * abs(i2 - i1) <= max(abs(i1), abs(i2), f.i_min * f.window // 2))
    if steady and xf_gt(esr, k["ESR_max"]) and xf_gt(k["ESR_margin"], esr_sigma):
        s.ESR_high = 1
    if steady and positive and xf_gt(k["C_min"], c_ratio) and xf_gt(k["C_margin"], c_sigma):
        s.C_low = 1
    big = 2 ** 31 - 1
    return {"ESR_ratio": xf_to_iq(esr, Q_OUT), "ESR_sigma": xf_to_iq(esr_sigma, Q_OUT),
            "C_ratio": xf_to_iq(c_ratio, Q_OUT) if positive else big,
            "C_sigma": xf_to_iq(c_sigma, Q_OUT) if positive else big,
            "steady": steady, "C_low": s.C_low, "ESR_high": s.ESR_high}


# --- what it costs (pecgen audit) ---------------------------------------------------------
# Worst paths as counts of the target's cost classes (codegen/targets/c28x/cost.yaml), read off the
# C of templates/health.c.j2 and pecgen_xf.h.j2; tests/test_health_codegen.py checks the
# structure these counts assume against the rendered C. A cost is a list of blocks (the
# classes of one pass, the passes on the worst path): the cycles count every pass, the code
# words each block once. Loops are priced as loops; an xf primitive, with its loops, is
# priced as a called function: its code once, a call per call site.

def _function_text(c_text: str, signature: str) -> str:
    start = c_text.index(signature)
    return c_text[start:c_text.index("\n}\n", start)]


def xf_calls(c_text: str) -> Counter:
    """The software-float operations ``health_estimate`` calls, counted in its C (both arms of
    its one if: the worst path takes the C ratio's)."""
    body = _function_text(c_text, "static void health_estimate(")
    return Counter({op: body.count(f"pec_xf_{op}(") for op in XF_COST if body.count(f"pec_xf_{op}(")})


def observe_inventory() -> Cost:
    """``<spec>_health_observe`` on a period that does not close its window, worst path (off
    first: two trapezoid columns and the two diode tests)."""
    return (_c(call=1, compare=2)                                   # the call; 0 < n_on < N
            + _c(select=1, shift=2, add=3)                          # first, t0, t1, t2
            + _c(4, loop_iteration=1, sat=2, add__int64=1, shift__int64=1, store=2)   # 4 samples: clamp, grid
            + _c(3, loop_iteration=1, add__int64=2, shift__int64=1, store=1)          # 3 differences r
            + _c(compare=2, select=1, branch=1)                      # c0; the pattern's if
            + _c(add=4, mul__int64=2, add__int64=2, shift__int64=2, neg=4, select=1, store=9)   # X, off first
            + _c(compare=4, add=2)                                   # the kept differences' mask
            + _c(table_load=27, mul__int32=27, add=18, store=9)      # WX = (12 W) X, written out
            + _c(mac__int64=27)                                      # A += X' WX, g += WX' r
            + _c(compare=2, add__int64=1, shift=1, add=1))           # i_half, n, the window's end


def estimate_inventory(c_text: str) -> Cost:
    """The window's end: ``health_estimate`` (its software float, counted in the C, plus the
    steady test and the outputs) and the sums' reset."""
    out = _c(call=1, compare__int64=6, add__int64=3, mul__int64=1, select=3, compare=5, store=7)
    for op, n in sorted(xf_calls(c_text).items()):   # each a call (the compiler keeps the loops out of line)
        out += _c(call=n) + [(body, passes * n) for body, passes in XF_COST[op]]
    return out + _c(9, loop_iteration=1, store=2) + _c(store=2)     # the window's sums to 0


# --- the C ---------------------------------------------------------------------------------

class CState(ctypes.Structure):
    """``<spec>_health_t`` (templates/health.h.j2)."""
    _fields_ = [("A", ctypes.c_int64 * 6), ("g", ctypes.c_int64 * 3), ("i_half", ctypes.c_int64 * 2),
                ("n", ctypes.c_int32), ("C_low", ctypes.c_int16),
                ("ESR_high", ctypes.c_int16)]


class COut(ctypes.Structure):
    """``<spec>_health_out_t``."""
    _fields_ = [("ESR_ratio", ctypes.c_int32), ("ESR_sigma", ctypes.c_int32), ("C_ratio", ctypes.c_int32),
                ("C_sigma", ctypes.c_int32), ("steady", ctypes.c_int16), ("C_low", ctypes.c_int16),
                ("ESR_high", ctypes.c_int16)]


class CMonitor:
    """The compiled monitor, loaded with ctypes from a library that holds ``<spec>_health.c``."""

    def __init__(self, lib: ctypes.CDLL, name: str):
        self._observe = getattr(lib, f"{name}_health_observe")
        self._observe.argtypes = [ctypes.POINTER(CState), ctypes.POINTER(ctypes.c_int32 * 4),
                                  ctypes.POINTER(ctypes.c_int32 * 4), ctypes.c_int32, ctypes.c_int16,
                                  ctypes.c_int16, ctypes.POINTER(COut)]
        self._observe.restype = ctypes.c_int16
        init = getattr(lib, f"{name}_health_init")
        init.argtypes = [ctypes.POINTER(CState)]
        self.state, self.out = CState(), COut()
        init(ctypes.byref(self.state))

    def observe(self, i_L, v_o, n_on: int, u: int, u_prev: int) -> dict | None:
        """One period (ints in the step's IQ formats); the window's outputs where it closed one."""
        if not self._observe(ctypes.byref(self.state), (ctypes.c_int32 * 4)(*i_L), (ctypes.c_int32 * 4)(*v_o),
                             n_on, u, u_prev, ctypes.byref(self.out)):
            return None
        return {k: getattr(self.out, k) for k, _ in COut._fields_}


def render(spec: Spec, f: HealthFormats) -> dict[str, str]:
    """``<spec>_health.c/.h`` and the runtime kernel ``pecgen_xf.h``."""
    env = emit.template_env()
    w12 = ", ".join("{ " + ", ".join("{ " + ", ".join(str(int(v)) for v in row) + " }" for row in m) + " }"
                    for m in W12)
    ctx = dict(name=f.name, NAME=f.name.upper(), version=__version__, spec_sha=spec.source_sha256[:16], f=f,
               Q_OUT=Q_OUT, XBITS=XBITS, w12=w12, i_shift=f.q_i - f.qi, v_shift=f.q_v - f.qv,
               consts={k: xf.literal(v) for k, v in f.consts.items()}, h=spec.health)
    return {f"{f.name}_health.h": env.get_template("health.h.j2").render(**ctx),
            f"{f.name}_health.c": env.get_template("health.c.j2").render(**ctx),
            "pecgen_xf.h": xf.render_header()}
