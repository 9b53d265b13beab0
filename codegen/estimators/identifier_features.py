"""The windowed identifier's features (issue 12 item 5, pinn/identifier.py) as C:
``<spec>_ident_observe()`` once per on-first period it reads, which at the window's end writes
the network's inputs for ``<spec>_identifier()`` (codegen/estimators/identifier.py).

Per period the four (i_L, v_o) samples, in the step's IQ formats, and V_in's sample become
integers on fixed grids (2^-qi A, 2^-qv V, 2^-qn V, rounded), the duty its on-time in EPWMCLK
ticks and the period its index k since the window's first read. The window's sums (of y, d y,
k y, d, d^2, k, k^2 and V_in, pinn.identifier.accumulate's) are then exact in int64, and so are
the moments the features need: n s_dy - s_d s_y, n s_dd - s_d^2 and their k twins, with no
cancellation. At the window's end the features (pinn.identifier.features: means, the slopes
against the duty and over the window, the duty's spread, ln N, the physics guesses of L, R,
R_L and R_C) are formed in the software floating point of ``pecgen_xf.h`` (codegen/emit/xf.py) and
written in the network's IQ input formats. The emulator here follows the C operation for operation, so
the two agree bit for bit; against the float64 features of the same samples they agree to
rounding (tests/test_identifier_features.py).
"""
from __future__ import annotations

import ctypes
import math
import re
from collections import Counter
from dataclasses import dataclass, field

from codegen import __version__
from codegen.core import contract
from codegen.emit import printer as emit
from codegen.emit import xf
from codegen.emit.xf import (
    XF,
    XF_COST,
    Cost,
    _c,
    times,
    xf_add,
    xf_const,
    xf_div,
    xf_gt,
    xf_ln,
    xf_mul,
    xf_norm,
    xf_sqrt,
    xf_sub,
    xf_to_iq,
)
from codegen.errors import PecgenError
from codegen.estimators.health import round_shr
from codegen.spec.schema import Spec

INSTANTS = ("start", "mid_on", "turn_off", "mid_off")
SAMPLE_NAMES = [f"{ch}_{inst}" for inst in INSTANTS for ch in ("i_L", "v_o")]   # y_j, j = 2 instant + channel
N_SAMPLES = len(SAMPLE_NAMES)
FEATURE_NAMES = ([f"mean_{s}" for s in SAMPLE_NAMES] + [f"duty_slope_{s}" for s in SAMPLE_NAMES]
                 + [f"change_{s}" for s in SAMPLE_NAMES]
                 + ["d_mean", "d_spread", "V_in", "ln_N", "ln_L_guess", "ln_R_guess", "R_L_guess",
                    "R_C_guess"])                                                      # pinn.identifier's
YBITS = 17                 # |y| < 2^YBITS on its grid
Q_MAX = 12                 # the finest grid, 2^-12 A or V (below a 12-bit ADC's LSB)
K_MAX = 1 << 16            # a read this many periods or more after the window's first starts a new window
# |n s_dy - s_d s_y| < n^2 2^(YBITS + 17) (d <= 2^16 ticks, and k < 2^16 for the k twin): below 2^63
# for n <= 2^14
MAX_WINDOW = 1 << 14
I_START, I_MID_ON, I_OFF, I_MID_OFF = 0, 2, 4, 6   # y_j: i_L at the period's start, mid-on, turn-off, mid-off
V_OFF, V_MID_OFF = 5, 7     # y_j: v_o at turn-off and mid-off
V_O = (3, 5, 7)            # v_o at mid-on, turn-off, mid-off: pinn.identifier.features' v_o


def _grid(lo: float, hi: float) -> int:
    """The finest grid 2^-q (q <= Q_MAX) on which the range's values stay below 2^YBITS."""
    return min(Q_MAX, YBITS - 1 - math.ceil(math.log2(max(abs(lo), abs(hi), 1e-6))))


@dataclass(frozen=True)
class FeatureFormats:
    """Everything the C and the emulator need, from the spec, the step's input formats and the
    network's."""
    name: str
    q_in: tuple[int, int, int]           # the step's IQ formats of i_L, v_C (the v_o samples) and v_in
    q_grid: tuple[int, int, int]         # their grids, 2^-q A or V
    clamp: tuple[tuple[int, int], ...]   # the envelope in the inputs' IQ formats: samples are saturated to it
    ticks: int                           # the PWM period in EPWMCLK ticks
    window: int                          # reads per window (pinn.identifier.window_periods)
    h_shift: int                         # s_h sums (ticks - n_on) >> h_shift: the mid-off instant's offset
    order: tuple[int, ...]               # the FEATURE_NAMES index of each network input
    q_out: tuple[int, ...]               # and its IQ format
    consts: dict = field(default_factory=dict)   # name -> XF


def formats(spec: Spec, q_step: dict[str, int], net_inputs: dict[str, int]) -> FeatureFormats:
    """``q_step`` the step's input IQ formats (i_L, v_C, v_in), ``net_inputs`` the identifier
    network's inputs in order, each with its IQ format."""
    s = spec.pinn.identifier
    if not 2 <= s.window_periods <= MAX_WINDOW:
        raise PecgenError(f"pinn.identifier.window_periods: {s.window_periods} periods; the features need 2 to "
                          f"{MAX_WINDOW} (their 64-bit moments); fix: e.g. 256")
    env = spec.envelope
    ranges = (env.i_L, env.v_C, env.V_in)
    q_in = (q_step["i_L"], q_step["v_C"], q_step["v_in"])
    q_grid = tuple(_grid(*r) for r in ranges)
    if any(a < b for a, b in zip(q_in, q_grid)):
        raise PecgenError("pinn.identifier: a step input's IQ format is coarser than the features' grid; "
                          "fix: narrow the envelope")
    ticks = contract.pwm_period_ticks(spec)
    if ticks > 1 << 16:
        raise PecgenError(f"pinn.identifier: a PWM period of {ticks} EPWMCLK ticks is beyond the features' "
                          "16-bit duty; fix: raise sampling.f_s or lower target.pwm_clock")
    unknown = sorted(set(net_inputs) - set(FEATURE_NAMES))
    if unknown:
        raise PecgenError(f"{s.model}: the identifier's inputs {unknown} are not features pecgen forms; "
                          "fix: pecgen train SPEC --identifier --force")
    plant = s.physics == "plant"          # the tick grid: mid-off at (ticks - n_on) // 2 ticks after turn-off
    T = ticks / spec.target.pwm_clock_hz if plant else spec.T_s
    qi, qv, qn = q_grid
    c = spec.converter
    R_on, R_D, V_F = contract.identifier_losses(spec)     # the losses the L guess accounts for
    consts = {"u_i": 2.0 ** -qi, "u_v": 2.0 ** -qv, "u_n": 2.0 ** -qn, "u_v3": 2.0 ** -qv / 3, "T": T,
              "min_rise": 1e-3, "min_dv": 0.1, "min_i": 1e-3, "half_per_T": 0.5 / T, "one": 1.0,
              "var_min": 1e-12, "inv_L0": 1.0 / c.L, "inv_R0": 1.0 / c.R_load, "inv_R_L0": 1.0 / c.R_L,
              "R_L_lo": contract.R_L_GUESS_RANGE[0], "R_L_hi": contract.R_L_GUESS_RANGE[1],
              "h_unit": 1.0 if plant else 0.5, "half": 0.5, "spreads": contract.TWO_SLOPE_SPREADS,
              "floor": contract.TWO_SLOPE_FLOOR,
              "R_on": R_on, "R_D": R_D, "V_F": V_F, "R_C0": c.R_C, "R_L0": c.R_L, "R_DC": R_D + c.R_C,
              "T_per_C0": T / c.C, "inv_R_C0": 1.0 / c.R_C, "R_C_lo": contract.R_C_GUESS_RANGE[0],
              "R_C_hi": contract.R_C_GUESS_RANGE[1]}
    clamp = tuple((math.ceil(lo * 2 ** q), math.floor(hi * 2 ** q)) for (lo, hi), q in zip(ranges, q_in))
    return FeatureFormats(spec.c_prefix, q_in, q_grid, clamp, ticks, s.window_periods, 1 if plant else 0,
                          tuple(FEATURE_NAMES.index(n) for n in net_inputs), tuple(net_inputs.values()),
                          {k: xf_const(v) for k, v in consts.items()})


# --- the emulator ------------------------------------------------------------------------

@dataclass
class FeatureSums:
    """``<spec>_ident_acc_t``: the window's sums on the grids, exact."""
    s_y: list
    s_dy: list
    s_ky: list
    s_d: int = 0
    s_dd: int = 0
    s_k: int = 0
    s_kk: int = 0
    s_vin: int = 0
    s_h: int = 0
    k0: int = 0
    n: int = 0

    @staticmethod
    def new() -> "FeatureSums":
        return FeatureSums([0] * N_SAMPLES, [0] * N_SAMPLES, [0] * N_SAMPLES)


def _sample(f: FeatureFormats, ch: int, x: int) -> int:
    lo, hi = f.clamp[ch]
    return round_shr(min(max(int(x), lo), hi), f.q_in[ch] - f.q_grid[ch])


def observe(f: FeatureFormats, s: FeatureSums, i_L, v_o, v_in: int, n_on: int, period: int):
    """One on-first period read (the C's <spec>_ident_observe): i_L, v_o the four samples and
    v_in as ints in the step's IQ formats, n_on the on-time in ticks, period a free-running
    period counter (uint32). Returns the network's inputs (ints) where the read closed a window,
    else None. A period with n_on outside (0, ticks) is not read."""
    if not 0 < n_on < f.ticks:
        return None
    k = (period - s.k0) & 0xFFFFFFFF
    if s.n == 0 or k >= K_MAX:           # the window's first read, or a window left too long: a new one
        s.__dict__.update(FeatureSums.new().__dict__)
        s.k0, k = period & 0xFFFFFFFF, 0
    for j in range(N_SAMPLES):
        y = _sample(f, j % 2, (i_L, v_o)[j % 2][j // 2])
        s.s_y[j] += y
        s.s_dy[j] += n_on * y
        s.s_ky[j] += k * y
    s.s_d += n_on
    s.s_dd += n_on * n_on
    s.s_k += k
    s.s_kk += k * k
    s.s_vin += _sample(f, 2, v_in)
    s.s_h += (f.ticks - n_on) >> f.h_shift
    s.n += 1
    if s.n < f.window:
        return None
    out = features(f, s)
    s.n = 0
    return out


def _max(a: XF, b: XF) -> XF:
    return a if xf_gt(a, b) else b


def _min(a: XF, b: XF) -> XF:
    return b if xf_gt(a, b) else a


def feature_values(f: FeatureFormats, s: FeatureSums) -> list[XF]:
    """pinn.identifier.features from the window's sums, in FEATURE_NAMES order (the C's static
    ident_features, operation for operation)."""
    k = f.consts
    n = s.n
    nx = xf_norm(n, 0)
    inv_n = xf_div(k["one"], nx)                        # one division by n, N T and each moment's scale
    inv_nt = xf_div(k["one"], xf_norm(n * f.ticks, 0))
    unit = [k["u_i"] if j % 2 == 0 else k["u_v"] for j in range(N_SAMPLES)]
    unit_n = [xf_mul(inv_n, k["u_i"]), xf_mul(inv_n, k["u_v"])]
    var_d = n * s.s_dd - s.s_d * s.s_d                  # n^2 ticks^2 var(d), exact
    var_k = n * s.s_kk - s.s_k * s.s_k
    sd = xf_sqrt(xf_norm(var_d, 0))
    spread = xf_gt(xf_norm(var_d, 0), xf_mul(xf_norm(n * f.ticks * n * f.ticks, 0), k["var_min"]))
    scale_d = xf_div(k["one"], xf_mul(nx, sd)) if spread else XF(0, 0)      # slope: cov / sd
    scale_k = xf_div(nx, xf_norm(var_k, 0)) if var_k > 0 else XF(0, 0)     # change: N cov / var
    mean, slope, change = [], [], []
    for j in range(N_SAMPLES):
        cov_d = n * s.s_dy[j] - s.s_d * s.s_y[j]
        cov_k = n * s.s_ky[j] - s.s_k * s.s_y[j]
        mean.append(xf_mul(xf_norm(s.s_y[j], 0), unit_n[j % 2]))
        slope.append(xf_mul(xf_mul(xf_norm(cov_d, 0), unit[j]), scale_d))
        change.append(xf_mul(xf_mul(xf_norm(cov_k, 0), unit[j]), scale_k))
    d_mean = xf_mul(xf_norm(s.s_d, 0), inv_nt)
    d_spread = xf_mul(sd, inv_nt)
    V_in = xf_mul(xf_norm(s.s_vin, 0), xf_mul(inv_n, k["u_n"]))
    i_off = mean[I_OFF]
    rise = _max(xf_mul(xf_norm(s.s_y[I_OFF] - s.s_y[I_START], 0), unit_n[0]), k["min_rise"])
    v_o = xf_mul(xf_norm(sum(s.s_y[j] for j in V_O), 0), xf_mul(inv_n, k["u_v3"]))
    L = xf_div(xf_mul(xf_mul(V_in, d_mean), k["T"]), rise)          # the on-interval rise: V_in d T / di
    # the two slopes (pinn.identifier.two_slope), where the current flows at mid-off: L and R_L
    i_mid_on, i_mid_off = mean[I_MID_ON], mean[I_MID_OFF]
    h_mean = xf_mul(xf_mul(xf_norm(s.s_h, 0), inv_nt), k["h_unit"])
    fall = xf_sub(i_mid_off, i_off)
    i_b = xf_mul(xf_add(i_off, i_mid_off), k["half"])
    v_b = xf_add(mean[V_MID_OFF], xf_mul(k["R_C0"], xf_sub(i_b, i_mid_off)))
    r1 = xf_sub(V_in, xf_mul(k["R_on"], i_mid_on))
    r2 = xf_sub(xf_sub(xf_sub(V_in, xf_mul(k["R_D"], i_b)), k["V_F"]), v_b)
    den = xf_sub(xf_mul(xf_mul(rise, i_b), h_mean), xf_mul(xf_mul(fall, i_mid_on), d_mean))
    margin = xf_mul(k["spreads"], slope[I_MID_OFF])
    floor = xf_mul(k["floor"], rise)
    above_lo = xf_gt(xf_sub(i_mid_off, margin), floor)
    above_hi = xf_gt(xf_add(i_mid_off, margin), floor)
    den_pos = xf_gt(den, XF(0, 0))
    R_L = k["one"]                                                  # R_L / R_L0: no information
    flows = above_lo and above_hi and den_pos
    if flows:
        L = xf_div(xf_mul(xf_mul(xf_mul(k["T"], xf_sub(xf_mul(r1, i_b), xf_mul(r2, i_mid_on))), d_mean), h_mean), den)
        R_L = xf_mul(xf_div(xf_sub(xf_mul(xf_mul(r2, rise), h_mean), xf_mul(xf_mul(r1, fall), d_mean)), den),
                     k["inv_R_L0"])
        R_L = _min(_max(R_L, k["R_L_lo"]), k["R_L_hi"])
    # the power balance on the diode's current (pinn.identifier.diode_R), its fall with the losses
    r_fall = xf_add(xf_mul(R_L, k["R_L0"]), k["R_DC"])
    dv0 = xf_add(xf_sub(v_o, V_in), k["V_F"])
    t_off = xf_mul(xf_sub(k["one"], d_mean), k["T"])
    t_off_per_L = xf_div(t_off, L)
    i_end = XF(0, 0)
    for _ in range(contract.R_GUESS_PASSES):
        dv = _max(xf_add(dv0, xf_mul(xf_mul(r_fall, xf_add(i_off, i_end)), k["half"])), k["min_dv"])
        i_end = _max(xf_sub(i_off, xf_mul(dv, t_off_per_L)), XF(0, 0))      # 0 where the current stops (DCM)
    t_fall = _min(xf_div(xf_mul(L, i_off), dv), t_off)
    i_diode = xf_mul(xf_mul(xf_add(i_off, i_end), k["half_per_T"]), t_fall)
    i_R = _max(i_diode, k["min_i"])
    R = xf_div(v_o, i_R)
    # the ESR's step from turn-off to mid-off, less what C0 gained (pinn.identifier.esr_R_C)
    R_C = k["one"]
    if flows:
        v_step = xf_mul(xf_norm(s.s_y[V_MID_OFF] - s.s_y[V_OFF], 0), unit_n[1])
        gained = xf_mul(xf_mul(xf_sub(xf_mul(xf_add(i_off, i_mid_off), k["half"]), i_R), h_mean), k["T_per_C0"])
        R_C = xf_mul(xf_div(xf_sub(v_step, gained), i_mid_off), k["inv_R_C0"])
        R_C = _min(_max(R_C, k["R_C_lo"]), k["R_C_hi"])
    return (mean + slope + change
            + [d_mean, d_spread, V_in, xf_ln(nx), xf_ln(xf_mul(L, k["inv_L0"])), xf_ln(xf_mul(R, k["inv_R0"])),
               R_L, R_C])


def features(f: FeatureFormats, s: FeatureSums) -> list[int]:
    """The network's inputs, in its order and IQ formats."""
    v = feature_values(f, s)
    return [xf_to_iq(v[i], q) for i, q in zip(f.order, f.q_out)]


# --- what it costs (pecgen audit) ---------------------------------------------------------
# Worst paths as counts of the target's cost classes (codegen/targets/c28x/cost.yaml), read off
# templates/ident_features.c.j2; tests/test_identifier_features.py checks the software-float
# calls counted here against the rendered C.

def xf_calls(c_text: str) -> Counter:
    """The software-float operations ``ident_features`` calls (each xf_max and xf_min one
    pec_xf_gt), counted in its C: the sample loop's body once per sample."""
    start = c_text.index("static void ident_features(")
    body = c_text[start:c_text.index("\n}\n", start)]
    loop = body[body.index("for (j = 0; j < "):body.index("d_mean = ")]
    minmax = body.count(" xf_max(") + body.count(" xf_min(") + body.count("(xf_max(") + body.count("(xf_min(")
    calls = Counter()
    for op in XF_COST:
        once = body.count(f"pec_xf_{op}(") - loop.count(f"pec_xf_{op}(")
        n = once + N_SAMPLES * loop.count(f"pec_xf_{op}(")
        if op == "gt":
            n += minmax             # each xf_max / xf_min is one pec_xf_gt
        if n:
            calls[op] = n
    out_loop = re.search(r"for \(j = 0; j < (\d+); \+\+j\) \{\s+features\[j\] = pec_xf_to_iq", body)
    calls["to_iq"] = int(out_loop.group(1))   # the output loop: one per network input
    return calls


def observe_inventory() -> Cost:
    """``<spec>_ident_observe`` on a read that does not close its window."""
    return (_c(call=1, compare=4, add=1, store=1)                                  # the test of n_on, k, a new window?
            + _c(4, loop_iteration=1, sat=2, shift__int64=2, add__int64=2,         # 4 instants, two samples each:
                 mac__int64=4, store=2)                                             # the grid; y, n_on y, k y summed
            + _c(add__int64=2, mac__int64=2, sat=1, shift__int64=1, store=2)       # d, d^2, k, k^2, V_in
            + _c(add=1, shift=1, add__int64=1, store=1)                            # the mid-off offset
            + _c(add=1, compare=1))                                                # n, the window's end


def features_inventory(c_text: str) -> Cost:
    """The window's end: ``ident_features`` (its software float, counted in the C, and the
    exact moments: 64 x 64-bit products, 4 per sample and 5 more) and the reset of n."""
    calls = xf_calls(c_text)
    n_out = calls["to_iq"]                # the network's inputs, written in its order and formats
    out = _c(call=1, mul__int64x64=4 * N_SAMPLES + 5, mul__int64=3, add__int64=2 + 2 * N_SAMPLES + 1,
             compare=3 * N_SAMPLES,
             select=2 * N_SAMPLES, store=len(FEATURE_NAMES) + n_out, table_load=2 * n_out)
    out += _c(compare=6, add__int64=1)    # the two slopes' three tests, twice (R_C's); its v_o step
    out += _c(N_SAMPLES + n_out, loop_iteration=1)
    for op, n in sorted(calls.items()):
        out += _c(call=n) + times(XF_COST[op], n)
    return out


# --- the C ---------------------------------------------------------------------------------

class CSums(ctypes.Structure):
    """``<spec>_ident_acc_t`` (templates/ident_features.h.j2)."""
    _fields_ = [("s_y", ctypes.c_int64 * N_SAMPLES), ("s_dy", ctypes.c_int64 * N_SAMPLES),
                ("s_ky", ctypes.c_int64 * N_SAMPLES), ("s_d", ctypes.c_int64), ("s_dd", ctypes.c_int64),
                ("s_k", ctypes.c_int64), ("s_kk", ctypes.c_int64), ("s_vin", ctypes.c_int64),
                ("s_h", ctypes.c_int64), ("k0", ctypes.c_uint32), ("n", ctypes.c_int32)]


class CFeatures:
    """The compiled features, loaded with ctypes from a library that holds
    ``<spec>_ident_features.c``."""

    def __init__(self, lib: ctypes.CDLL, name: str, n_features: int):
        self._observe = getattr(lib, f"{name}_ident_observe")
        self._out_t = ctypes.c_int32 * n_features
        self._observe.argtypes = [ctypes.POINTER(CSums), ctypes.POINTER(ctypes.c_int32 * 4),
                                  ctypes.POINTER(ctypes.c_int32 * 4), ctypes.c_int32, ctypes.c_int32,
                                  ctypes.c_uint32, ctypes.POINTER(self._out_t)]
        self._observe.restype = ctypes.c_int16
        self._init = getattr(lib, f"{name}_ident_init")
        self._init.argtypes = [ctypes.POINTER(CSums)]
        self.sums, self.out = CSums(), self._out_t()
        self.reset()

    def reset(self) -> None:
        """``<spec>_ident_init``: an empty window."""
        self._init(ctypes.byref(self.sums))

    def observe(self, i_L, v_o, v_in: int, n_on: int, period: int) -> list[int] | None:
        """One read (ints in the step's IQ formats); the network's inputs where it closed a window."""
        if not self._observe(ctypes.byref(self.sums), (ctypes.c_int32 * 4)(*i_L), (ctypes.c_int32 * 4)(*v_o),
                             v_in, n_on, period & 0xFFFFFFFF, ctypes.byref(self.out)):
            return None
        return list(self.out)


def render(spec: Spec, f: FeatureFormats) -> dict[str, str]:
    """``<spec>_ident_features.c/.h`` and the runtime kernel ``pecgen_xf.h``."""
    env = emit.template_env()
    ctx = dict(name=f.name, NAME=f.name.upper(), version=__version__, spec_sha=spec.source_sha256[:16], f=f,
               n_y=N_SAMPLES, n_feat=len(f.order), n_all=len(FEATURE_NAMES), k_max=K_MAX, ybits=YBITS,
               every=spec.pinn.identifier.every,
               consts={k: xf.literal(v) for k, v in f.consts.items()},
               order=", ".join(str(i) for i in f.order), q_out=", ".join(str(q) for q in f.q_out),
               r_guess_passes=contract.R_GUESS_PASSES,
               i_off=I_OFF, i_start=I_START, i_mid_on=I_MID_ON, i_mid_off=I_MID_OFF, v_off=V_OFF, v_mid_off=V_MID_OFF,
               v_o_sum=" + ".join(f"a->s_y[{j}]" for j in V_O))
    return {f"{f.name}_ident_features.h": env.get_template("ident_features.h.j2").render(**ctx),
            f"{f.name}_ident_features.c": env.get_template("ident_features.c.j2").render(**ctx),
            "pecgen_xf.h": xf.render_header()}
