"""The converter and its FCS-MPC controller, stated once, symbolically (sympy).

Everything downstream (docs, CasADi reference, IR, C, emulator) is derived from the objects
built here. Equation numbers are the paper's (``../shared/seed``); DESIGN.md §2-3 states
where we read the paper differently.

The controller step is a straight-line program of named :class:`Binding` s: a *prologue*
(what does not depend on the candidate), one *candidate* program per switch state u
(functions of the candidate duty ``d``), and the state update.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import sympy as sp

from codegen.core import contract
from codegen.spec import formulas as design
from codegen.spec.schema import Spec

# ---------------------------------------------------------------------------------------
# Symbols. Names follow the paper and DESIGN.md.
# ---------------------------------------------------------------------------------------
i_L, v_C, V_in = sp.symbols("i_L v_C V_in", real=True)
L, C, R, R_L, R_C, T_s = sp.symbols("L C R R_L R_C T_s", positive=True)
tau, u, d = sp.symbols("tau u d", real=True)
R_t = R + R_C


class ratio01(sp.Function):
    """``min(1, n/m)`` for ``n >= 0`` and ``m > 0``: the conduction fraction tau (Eq. 20-21).

    A function of its own so that range analysis knows its result lies in [0, 1] and the
    C computes it with a guarded division (no quotient above 1 is ever formed).
    """

    nargs = 2

    def _eval_rewrite_as_Min(self, n, m, **kwargs):
        return sp.Min(1, n / m)

    def _latex(self, printer):
        n, m = (printer._print(a) for a in self.args)
        return r"\min\left(1, \frac{%s}{%s}\right)" % (n, m)


class ge(sp.Function):
    """``1 if x >= y else 0``: a protection flag (ratings)."""

    nargs = 2

    def _eval_rewrite_as_Min(self, x, y, **kwargs):
        return sp.Piecewise((1, sp.Ge(x, y)), (0, True))

    def _latex(self, printer):
        x, y = (printer._print(a) for a in self.args)
        return r"[%s \geq %s]" % (x, y)


class select(sp.Function):
    """``a if c else b`` for a flag c in {0, 1}: the protection's latch and lockout."""

    nargs = 3

    def _eval_rewrite_as_Min(self, c, a, b, **kwargs):
        return sp.Piecewise((a, sp.Gt(c, sp.Rational(1, 2))), (b, True))

    def _latex(self, printer):
        c, a, b = (printer._print(x) for x in self.args)
        return r"\begin{cases} %s & %s \\ %s & \text{otherwise} \end{cases}" % (a, c, b)


def huber(e, c):
    """e^2 for |e| <= c, else 2 c |e| - c^2: the square continued by its tangent, convex (so
    the locator's bisection on the slope's sign still finds the minimiser) and growing only
    linearly where the error lies far out; written as clamp(e)^2 + 2 c (|e| - c)+ so that the
    range analysis sees that too."""
    e_c = clamp(e, -c, c)
    return e_c ** 2 + 2 * c * sp.Max(sp.Max(e, -e) - c, 0)


def clamp(x, lo, hi):
    """Saturation, ``_IQsat(x, hi, lo)``. (Unevaluated: sympy would otherwise spend most of
    the model's build time trying to simplify every Min/Max through its assumptions.)"""
    return sp.Min(sp.Max(x, lo, evaluate=False), hi, evaluate=False)


# ---------------------------------------------------------------------------------------
# Plant (DESIGN §2): the three conduction modes, dx/dt = A x + b V_in, v_o = c x.
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Mode:
    name: str
    A: sp.Matrix
    b: sp.Matrix
    c_out: sp.Matrix   # v_o = c_out . x


def modes(R_=R) -> dict[str, Mode]:
    """The switched model with parasitics: Q on, Q off with i_L > 0, Q off in DCM."""
    Rt = R_ + R_C
    A_on = sp.Matrix([[-R_L / L, 0], [0, -1 / (Rt * C)]])
    A_off = sp.Matrix([[-(R_L + R_ * R_C / Rt) / L, -(R_ / Rt) / L], [R_ / (Rt * C), -1 / (Rt * C)]])
    A_dcm = sp.Matrix([[0, 0], [0, -1 / (Rt * C)]])
    b = sp.Matrix([1 / L, 0])
    zero = sp.Matrix([0, 0])
    return {
        "on": Mode("on", A_on, b, sp.Matrix([[0, R_ / Rt]])),
        "off": Mode("off", A_off, b, sp.Matrix([[R_ * R_C / Rt, R_ / Rt]])),
        "dcm": Mode("dcm", A_dcm, zero, sp.Matrix([[0, R_ / Rt]])),
    }


def eq19_matrices(tau_=tau, x=None):
    """Eq. 19 as the paper writes it: Phi(tau), Gamma(x), Xi(tau), Upsilon(tau), Pi(x)."""
    i, v = (i_L, v_C) if x is None else x
    P, Q, Re, S, T = T_s / R_t, R / L, 1 / C, R_C / R_t, R / C
    Phi = sp.Matrix([[1 - tau_ * T_s * (R_L / L + Q * S), -tau_ * P * Q], [tau_ * T * P, 1 - Re * P]])
    Gamma = P * sp.Matrix([Q * (R_C * i + v), -T * i])
    Xi = (tau_ * T_s / L) * sp.Matrix([1, 0])
    Upsilon = sp.diag(1, 0) + R * sp.Matrix([0, 1]) * sp.Matrix([[tau_ * S, 1 / R_t]])
    Pi = sp.Matrix([0, -S * R * i])
    return Phi, Gamma, Xi, Upsilon, Pi


def euler_step(mode: Mode, x: sp.Matrix, h) -> sp.Matrix:
    """Forward Euler over h (Eq. 1)."""
    return x + h * (mode.A * x + mode.b * V_in)


def heun_step(A: sp.Matrix, b: sp.Matrix, x: sp.Matrix, V, h) -> sp.Matrix:
    """Heun's method (Eq. 3): predictor x_hat = x + h f(x), corrector x_hat + (h/2) A (x_hat - x)."""
    x_hat = x + h * (A * x + b * V)
    return x_hat + (h / 2) * A * (x_hat - x)


def tau_star_time(x: sp.Matrix, V, h, R_=R):
    """tau* (Eq. 20-21, re-derived): the time in [0, h] at which the off-mode i_L reaches zero.

    The off-mode rate is di/dt = (A_off x + b V)_0; if it is negative and i_L would cross
    zero within h, tau* = i_L / (-di/dt), else h. (The paper's Eq. 21 is garbled.)
    """
    rate = (modes(R_)["off"].A * x + modes(R_)["off"].b * V)[0]
    crossing = x[0] / (-rate)
    return sp.Piecewise((h, sp.Or(rate >= 0, crossing >= h)), (sp.Max(crossing, 0), True))


def steady_state_duty(V_in_, V_o_, R_, R_L_=R_L, R_C_=R_C):
    """d_ss(R) (Eq. 26), symbolic by default (codegen.spec.formulas states it)."""
    return design.steady_state_duty(V_in_, V_o_, R_, R_L_, R_C_)


# ---------------------------------------------------------------------------------------
# Controller (DESIGN §3): the straight-line step program.
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Binding:
    name: str
    expr: sp.Expr
    doc: str

    @property
    def symbol(self) -> sp.Symbol:
        return sp.Symbol(self.name, real=True)


@dataclass
class StepProgram:
    """The controller step. ``inputs``/``state`` are leaf symbols; ``params`` maps each
    parameter symbol to its spec value; ``candidates[u]`` binds the per-candidate quantities
    (functions of ``d``), which must include the outputs named in ``PAYLOAD``."""
    inputs: tuple[str, ...]
    state: tuple[str, ...]
    params: dict[sp.Symbol, float]
    prologue: list[Binding]
    candidates: dict[int, list[Binding]]
    duty_set: tuple[float, ...]
    state_update: dict[str, str] = field(default_factory=dict)   # state name -> binding (or payload) name
    model_params: tuple[str, ...] = ()      # runtime model coefficients (the PINN updates them)
    intervals: dict[str, tuple[float, float]] = field(default_factory=dict)   # leaf ranges
    update_every: int = 1                   # rates.update_every: N > 1 splits off <spec>_update()
    slow_state: tuple[str, ...] = ()        # state the slow task reads (the window's snapshot, G_hat)
    update_owned: tuple[str, ...] = ()      # state the slow task writes (applied when a window ends)
    solver_window: int = 0                  # controller.solver 'structured': K (0: enumerate all of D)
    stages: dict[str, str] = field(default_factory=dict)   # prologue binding -> its stage (STAGES; the audit's breakdown)
    cost_shift: int = 0                     # every weight of Eq. 27 times 2^-cost_shift (codegen.pipeline)

    def all_bindings(self):
        yield from self.prologue
        for u_ in sorted(self.candidates):
            yield from self.candidates[u_]


PAYLOAD = contract.names(contract.PAYLOAD)
INPUTS = contract.names(contract.STEP_INPUTS)
STATE = contract.names(contract.STEP_STATE)
PROTECTION_STATE = contract.names(contract.PROTECTION_STATE)
WINDOW_STATE = contract.names(contract.WINDOW_STATE)
FROZEN_STATE = contract.names(contract.FROZEN_STATE)
ESR_STATE = contract.names(contract.ESR_STATE)
OBSERVER_STATE = contract.names(contract.OBSERVER_STATE)

# controller parameters as symbols, so the docs show the equations, not the numbers
V_o, beta, w_v, w_i, lam_u, lam_d, lam_dd, lam_di = sp.symbols("V_o beta w_v w_i lambda_u lambda_d lambda_dd lambda_di",
                                                                positive=True)
LAMBDA_DI_K = "lambda_di_k"     # the step's weight of the current-change term (controller.weights.lambda_di)
k_p, k_i, I_int, i_ref_max = sp.symbols("k_p k_i I_int i_Lref_max", positive=True)
G_min, G_max, d_min, d_max = sp.symbols("G_min G_max d_min d_max", positive=True)
i_lo, i_hi, vC_lo, vC_hi, Vin_lo, Vin_hi = sp.symbols("i_L_lo i_L_hi v_C_lo v_C_hi V_in_lo V_in_hi", real=True)
v_floor, eps_tau, dv_max = sp.symbols("v_C_floor epsilon_tau dv_max", positive=True)
K_obs = sp.Symbol("K_obs", positive=True)      # controller.observer_gain
e_fine, k_pf, k_if = sp.symbols("e_fine k_p_fine k_i_fine", positive=True)   # voltage_loop.fine_band
d_hold = sp.Symbol("d_hold", positive=True)   # a d_prev below it was a period held off (_dyadic_below)
i_pk, v_ov, uv_off, uv_on = sp.symbols("i_L_peak v_o_max V_uvlo_off V_uvlo_on", positive=True)

EPS_TAU = 2.0 ** -10      # A per period: below it the tau* division uses this floor (DESIGN §3.1)
EPS_TAU_FRACTION = 2.0 ** -14   # ... or this fraction of the i_L envelope's top, if larger


def eps_tau_value(spec: Spec) -> float:
    """The tau* division's floor: 2^-10 A, or 2^-14 of the i_L envelope's top where that is
    larger. A floor fixed in amperes is below the proven error of the chord's denominator
    once currents reach hundreds of amperes (a 48 V -> 400 V, 500 W design: 18 mA of
    error against 1 mA), and the range analysis then cannot prove the division safe; the
    shipped design's 16 A gives exactly 2^-10."""
    return max(EPS_TAU, EPS_TAU_FRACTION * spec.envelope.i_L[1])
V_C_FLOOR_FRACTION = 0.5  # the estimator divides by max(v_C, 0.5 V_in,min)


def _S(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def on_interval(x, h, a_on_ii, a_vv, b_v):
    """Heun step (Eq. 3) of the Q-on mode over h periods; coefficients already times T_s."""
    i, v = x
    f_i = a_on_ii * i + b_v
    f_v = a_vv * v
    # A_on is diagonal: x + h f + (h^2/2) A f = x + (h + h^2/2 A) f, row by row
    i1 = i + (h + h ** 2 / 2 * a_on_ii) * f_i
    v1 = v + (h + h ** 2 / 2 * a_vv) * f_v
    return i1, v1


def off_interval(x, h, a_ii, a_iv, a_vi, a_vv, b_v, tau_name: str, fixed_start: bool = False):
    """Heun step of the Q-off interval over h periods, the diode turning off where i_L reaches
    zero (DCM; Eq. 19-21 re-derived, DESIGN §3.5). Coefficients are per period.

    With the diode conducting throughout, Heun's end current is i_lin = i + h r + (h^2/2) g,
    r = (A_off x + b V_in)_0 the rate and g = (A_off (A_off x + b V_in))_0 its change. CCM or
    DCM is the sign of i_lin, a comparison: i_L at the end is max(i_lin, 0). The diode's
    conduction time t_D <= h then gives v_C and the diode charge, Heun's terms with the
    diode current integrated over [0, t_D]:

    * the start depends on d (on first): t_D = tau h, tau the zero of the chord of Heun's
      parabola over the interval, i/(i - i_lin) where i_lin < 0, else 1: one guarded ratio,
      whose numerator max(i, i_lin) reaches its denominator in CCM (the C skips the
      division there);
    * ``fixed_start`` (off first: the start is the period's, the same for every d): t* the
      same chord's zero over one whole period, bound as ``tau_name`` (periods) before the
      candidate loop, and t_D = min(h, t*): no division per candidate. (At h = 1 the two
      are one expression, so the pwm model at d in {0, 1} is the switched model exactly.)

    Returns (bindings, i, v, average diode current over the period, i_lin, v's change):
    ``bindings`` are (name, expr, doc) for the caller to bind first, in order."""
    i, v = x
    i_pos = sp.Max(i, 0)
    rate = a_ii * i + a_iv * v + b_v                          # di/dt per period while the diode conducts
    curv = a_ii * rate + a_iv * (a_vi * i + a_vv * v)         # d2i/dt2 per period^2 (Heun's corrector)

    def heun_end(hh):          # i_L after hh periods with the diode conducting throughout
        return i + hh * rate + hh ** 2 / 2 * curv

    def chord_zero(end):       # where the chord from (0, i) to (hh, end) crosses zero, over hh, in [0, 1]
        return ratio01(sp.Max(i_pos, end), sp.Max(i_pos - sp.Min(end, 0), eps_tau))
    i_lin = heun_end(h)
    binds = []
    t = _S(tau_name)
    if fixed_start:
        binds.append((tau_name, chord_zero(heun_end(sp.Integer(1))),
                      "t*: when i_L reaches zero with the switch off, periods, capped at 1 (Eq. 20-21): "
                      "the zero of the chord of Heun's parabola over one period"))
        t_D = _S(tau_name + "_D")
        binds.append((tau_name + "_D", sp.Min(h, t, evaluate=False), "diode conduction time min(h_off, t*), periods"))
    else:
        binds.append((tau_name, chord_zero(i_lin),
                      "DCM indicator tau = t_D/h_off (Eq. 20-21), in [0, 1]: the zero of the chord of Heun's parabola"))
        t_D = t * h
    i2 = sp.Max(i_lin, 0)
    # v2 is v + dv; dv is also kept as its own expression, so that k times it (sampling.pwm_periods)
    # has the range of the change, not of v's interval minus itself; v2 keeps the form verified before
    dv = v * (h * a_vv + (h * a_vv) ** 2 / 2) + t_D * a_vi * (i + h / 2 * a_vv * i + t_D / 2 * rate)
    v2 = (v * (1 + h * a_vv + (h * a_vv) ** 2 / 2)
          + t_D * a_vi * (i + h / 2 * a_vv * i + t_D / 2 * rate))
    i_d = t_D * (i_pos + _S("__i_end")) / 2
    return binds, i2, v2, i_d, i_lin, dv


MODEL_PARAMS = contract.names(contract.MODEL_PARAMS)


def model_param_intervals(spec: Spec) -> dict[str, tuple[float, float]]:
    """Ranges of the runtime coefficients: the spec's nominal values times the PINN's drift
    ranges (the estimates are saturated to them before the step sees them)."""
    r, T = contract.drift_ranges(spec), spec.T_s
    return {
        "TsL": (T / r["L"][1], T / r["L"][0]),
        "TsC": (T / r["C"][1], T / r["C"][0]),
        "CTs": (r["C"][0] / T, r["C"][1] / T),
        "R_L_hat": r["R_L"],
        "R_C_hat": r["R_C"],
    }


def nominal_model_params(spec: Spec) -> dict[str, float]:
    c, T = spec.converter, spec.T_s
    return {"TsL": T / c.L, "TsC": T / c.C, "CTs": c.C / T, "R_L_hat": c.R_L, "R_C_hat": c.R_C}


def period_prediction(let, suffix: str, x0, u_: int, d_, model: str, coeffs) -> dict:
    """One period under (u, d) (DESIGN §3.5), as bindings made with ``let``: the end state
    ``i_p``, ``v_p``, the average diode current ``i_d``, the on interval's share of the
    period-average inductor current ``i_on`` (trapezoid; the off interval's share is i_d), the
    current after the off interval ``i_off`` (0 where the diode current ended; the switched
    model's on period: its end) and, for the pwm model, ``i_short``: how far below 0 Heun's
    off interval ended (0 in CCM)."""
    a_on_ii, a_vv, a_ii, a_iv, a_vi, b_v, b_off = coeffs

    steps = {"di": [], "dv": []}    # each interval's change of i_L (continued below 0) and v_C, from its own start

    def off(x, h, fixed_start=False):
        binds, i2, v2, i_d, i_lin, dv = off_interval(x, h, a_ii, a_iv, a_vi, a_vv, b_off,
                                                     ("t_star" if fixed_start else "tau") + suffix, fixed_start)
        for name, expr, doc in binds:
            let(name, expr, doc)
        i_end = let("i_L_off" + suffix, i2, "i_L after the off interval (Heun, Eq. 3; 0 where the diode turned off)")
        v_end = let("v_C_off" + suffix, v2, "v_C after the off interval")
        steps["di"].append(i_lin - x[0])
        steps["dv"].append(dv)
        # Heun's end below 0 where the diode current ends (DCM), else 0
        return i_end, v_end, i_d.subs(_S("__i_end"), i_end), sp.Min(i_lin, 0)

    def on(x, h):
        i1, v1 = on_interval(x, h, a_on_ii, a_vv, b_v)
        steps["di"].append(i1 - x[0])
        steps["dv"].append(v1 - x[1])
        return (let("i_L_on" + suffix, i1, "i_L after the on interval (Heun, Eq. 3)"),
                let("v_C_on" + suffix, v1, "v_C after the on interval"))

    i0 = sp.Max(x0[0], 0)

    def changes() -> dict:         # the period's change of i_L (Heun's, continued below 0) and of v_C
        return {"di_lin": sum(steps["di"]), "dv": sum(steps["dv"])}
    if model == "switched":
        if u_ == 1:
            i_p, v_p = on(x0, 1)
            return {"i_p": i_p, "v_p": v_p, "i_d": sp.Integer(0), "i_on": (i0 + i_p) / 2, "i_off": i_p, **changes()}
        i_p, v_p, i_d, _ = off(x0, 1)
        return {"i_p": i_p, "v_p": v_p, "i_d": i_d, "i_on": sp.Integer(0), "i_off": i_p, **changes()}
    if u_ == 1:                                    # pwm, on-first
        i1, v1 = on(x0, d_)
        i_p, v_p, i_d, short = off((i1, v1), 1 - d_)
        return {"i_p": i_p, "v_p": v_p, "i_d": i_d, "i_on": d_ * (i0 + i1) / 2, "i_off": i_p, "i_short": short,
                **changes()}
    i1, v1, i_d, short = off(x0, 1 - d_, fixed_start=d_ == d)   # pwm, off-first (a candidate: t* once per u)
    i_p, v_p = on((i1, v1), d_)
    return {"i_p": i_p, "v_p": v_p, "i_d": i_d, "i_on": d_ * (i1 + i_p) / 2, "i_off": i1, "i_short": short,
            **changes()}


def control_period_prediction(let, suffix: str, x0, u_: int, d_, model: str, coeffs, k: int) -> dict:
    """The prediction over one control period of ``k`` = sampling.pwm_periods switching
    periods under the same (u, d) (docs/timing.md, "Above the ISR's own rate"). The first
    switching period is :func:`period_prediction`'s (its coefficients are per switching
    period); the other k - 1 repeat its change of the state (Euler over the control period
    on the switching-period map): i_L^{k+1} = max(i_0 + k Delta i, 0), v_C^{k+1} = v_0 +
    k Delta v. The tracked period-average current gains the drift (k - 1)/2 Delta i
    (``i_drift``, Delta i no lower than -i_0; a current that would reach zero within the
    control period is continued linearly, so there the average is too low), and Heun's end below
    zero (``i_short``) is continued the same way, so J's current-change term stays continuous.
    The changes are summed from each interval's own start, not taken as end minus start, so
    the range analysis bounds k times the change, not k times the envelope's width. k = 1 is
    :func:`period_prediction` itself."""
    pr = period_prediction(let, suffix, x0, u_, d_, model, coeffs)
    if k == 1:
        return {**pr, "i_drift": sp.Integer(0)}
    i0 = sp.Max(x0[0], 0)
    di = let("di_L_sw" + suffix, pr["di_lin"], "i_L's change over the first switching period, continued below zero")
    dv = let("dv_C_sw" + suffix, pr["dv"], "v_C's change over the first switching period")
    i_lin = let("i_L_lin" + suffix, x0[0] + k * di, "i_L after the control period, continued below zero")
    return {**pr,
            "i_p": sp.Max(i_lin, 0),
            "v_p": x0[1] + k * dv,
            "i_short": sp.Min(i_lin, 0),
            "i_drift": sp.Rational(k - 1, 2) * sp.Max(di, -i0)}


def prediction_functions(spec: Spec) -> dict:
    """The one-period prediction in float (numpy), per u: [f_i, f_v, f_avg] with f(i_L, v_C,
    V_in, G, d) -> i_L, v_C after the period and the period-average i_L, with the spec's L, C, R_L, R_C (bench_prediction.py
    and tests/test_model.py compare it with the exact piecewise-linear period). The period is
    the control period: sampling.pwm_periods switching periods (control_period_prediction)."""
    c, T = spec.converter, spec.T_pwm
    i, v, vin, G = sp.symbols("i v vin G", real=True)     # d: the candidate duty (off first: t* once per u)
    k_R = 1 / (1 + c.R_C * G)
    coeffs = (-T * c.R_L / c.L, -T * G * k_R / c.C, -T * (c.R_L + c.R_C * k_R) / c.L, -T * k_R / c.L,
              T * k_R / c.C, T * vin / c.L, T * vin / c.L)
    out = {}
    for u_ in (0, 1):
        binds = {}

        def let(name, expr, doc, binds=binds):
            s = sp.Symbol(name, real=True)
            binds[s] = expr
            return s
        pr = control_period_prediction(let, "", (i, v), u_, d, spec.controller.model, coeffs, spec.pwm_periods)
        fns = []
        for key in ("i_p", "v_p", "i_avg"):
            e = sp.sympify(pr["i_on"] + pr["i_d"] + pr["i_drift"] if key == "i_avg" else pr[key])
            while e.free_symbols & set(binds):
                e = e.subs(binds)
            e = e.subs(eps_tau, eps_tau_value(spec)).replace(lambda x: isinstance(x, ratio01),
                                                     lambda x: sp.Min(1, x.args[0] / x.args[1]))
            fns.append(sp.lambdify((i, v, vin, G, d), e, "numpy"))
        out[u_] = fns
    return out


# The step's stages, in the order it runs them (DESIGN §3): the audit says what each costs.
STAGES = ("protection", "conditioning", "load estimator", "references", "model coefficients",
          "delay compensation", "locator")


class _Prologue:
    """The prologue being built: ``let`` appends a binding and returns its symbol, and records
    the stage it belongs to (``stage``, one of STAGES)."""

    def __init__(self):
        self.bindings: list[Binding] = []
        self.stage = STAGES[0]
        self.stages: dict[str, str] = {}

    def let(self, name, expr, doc):
        self.bindings.append(Binding(name, expr, doc))
        self.stages[name] = self.stage
        return _S(name)


def _ended_off(spec: Spec, x_in):
    """1 where the period that (u_prev, d_prev) decided ends with the switch off: on first
    (u = 1, d < 1), or held off by the protection (d = 0); 0 for off first (it ends on)."""
    return select(x_in["u_prev"], 1, 1 - ge(x_in["d_prev"], d_hold))     # exact: both arms and the flag are


def _conditioning(let, spec: Spec, x_in):
    """0. Input conditioning: every measurement saturated to the envelope (range analysis holds).

    With ``controller.esr_compensation``: the sample is v_o = v_C + R_C (i_D - i_R). The diode
    current i_D is i_L where the diode conducted at the sampling instant, that is where the
    period that ended there ended with the switch off, and 0 where it ended on. That step of
    R_C i_L follows the decision pattern: uncorrected, it reads as a jump of v_C and, through
    Eq. 23, of the load. The load's R_C i_R is a steady offset between the sample and v_C."""
    iL = let("i_L_k", clamp(x_in["i_L"], i_lo, i_hi), "measured i_L, saturated to the envelope")
    if not spec.controller.esr_compensation:
        vC = let("v_C_k", clamp(x_in["v_C"], vC_lo, vC_hi), "measured v_C (output voltage), saturated")
    else:
        v_meas = let("v_C_meas", clamp(x_in["v_C"], vC_lo, vC_hi), "measured v_o, saturated")
        off = x_in["off_last"] if spec.controller.delay_compensation else _ended_off(spec, x_in)
        # v_o = v_C + R_C (i_D - i_R); i_R is taken as the last period's average diode current
        # (exact in steady state; off by R_C C dv_C/dt in a transient)
        vC = let("v_C_k", clamp(v_meas + R_C * x_in["i_D_avg"] - select(off, R_C * sp.Max(iL, 0), 0), vC_lo, vC_hi),
                 "v_C: the v_o sample less its ESR drop R_C (i_D - i_R), i_D = i_L where the diode conducted, saturated")
    vin = let("v_in_k", clamp(x_in["v_in"], Vin_lo, Vin_hi), "measured V_in, saturated")
    return iL, vC, vin


def _observer(let, x_in, vC):
    """controller.observer_gain K < 1: the v_C the outer loop and the delay compensation start
    from is the last step's prediction of this sample (v_C_prior, the delay compensation's
    v_C^{k+1}) plus K times the sample's innovation. The sample's noise (0.5 LSB rms) reaches
    the MPC scaled by sqrt(K / (2 - K)); the load estimator (Eq. 23) keeps the sample itself."""
    prior = x_in["v_C_prior"]
    return let("v_C_obs", clamp(prior + K_obs * (vC - prior), vC_lo, vC_hi),
               "v_C the MPC starts from: the prior plus K times the sample's innovation (observer)")


def _protection(let, spec: Spec, x_in):
    """Ratings (issue 11): the raw measurements against the trips, before anything else.

    An over-current (i_L >= i_L_peak) or over-voltage (v_C >= v_o_max) trip holds the switch
    off for ``retry_after`` (then retries; 'never': until init()); the under-voltage lockout
    holds it off while V_in is below the 'off' level, and until it rises above the 'on' level
    (hysteresis). ``protect`` > 0: the decision is the switch off for the whole period."""
    oc = let("over_current", ge(x_in["i_L"], i_pk), "i_L at or above the switch's peak rating")
    ov = let("over_voltage", ge(x_in["v_C"], v_ov), "v_C at or above the over-voltage trip")
    fault = sp.Max(oc, ov)
    nf = spec.ratings.frozen_after
    if nf:
        # a sensor that repeats its sample: with the ADC's noise an unchanged code for nf periods
        # does not happen in operation (docs/protection.md); v_C_prev is the last saturated sample
        # the raw sample's: v_C_prev is per window with a rate split, and ESR-corrected with esr_compensation
        last = x_in["v_C_seen"] if contract.frozen_seen_state(spec) else x_in["v_C_prev"]
        same = sp.Min(ge(x_in["v_C"], last), ge(last, x_in["v_C"]))
        count = let("frozen_next", select(same, sp.Min(x_in["frozen"] + 1, nf), 0),
                    "periods v_C's sample has not changed, up to frozen_after")
        stuck = let("frozen_sensor", ge(count, nf), "v_C's sensor frozen: its sample unchanged for frozen_after periods")
        fault = sp.Max(oc, ov, stuck)
    n = contract.retry_periods(spec)
    held = sp.Max(x_in["trip"] - 1, 0) if n is not None else x_in["trip"]
    trip = let("trip_next", select(fault, n if n is not None else 1, held),
               "periods the switch stays off: set by a trip, counting down to the retry")
    uv = let("uvlo_next", select(x_in["uvlo"], 1 - ge(x_in["v_in"], uv_on), 1 - ge(x_in["v_in"], uv_off)),
             "under-voltage lockout with hysteresis: engage below 'off', release above 'on'")
    b = contract.PROTECT_BITS
    let("protect", b["over_current"] * oc + b["over_voltage"] * ov + b["uvlo"] * uv + b["latched"] * ge(trip, 1)
        + (b["frozen_sensor"] * stuck if nf else 0), "why the switch is held off (0: it is not)")


def _estimator_current(spec: Spec, x_in, iL):
    """The current Eq. 23 balances against C dv_C/dt: the model's average diode current, or i_L."""
    return x_in["i_D_avg"] if spec.controller.estimator_current == "diode_average" else iL


_ESTIMATOR_DOCS = {       # N = 1: Eq. 23-25 per period; N > 1: over the window (rates.update_every)
    1: ("v_C^k - v_C^{k-1}, saturated to +-dv_max (one ADC glitch cannot swing the estimate)",
        "load current from the output-node balance (Eq. 23); i_D_avg: model's average diode current",
        "instantaneous load conductance 1/R^k (Eq. 24)", "filtered conductance 1/R^{k+1} (Eq. 25)"),
    "window": ("v_C change over the window, saturated to +-N dv_max",
               "mean load current over the window from the output-node balance (Eq. 23)",
               "the window's load conductance 1/R (Eq. 24)",
               "filtered conductance (Eq. 25), beta_N = 1 - (1 - beta)^N per window"),
}


def _load_estimator(let, spec: Spec, x_in, i_sum, vC, N: int = 1):
    """1.-2. Load estimate (Eq. 23-24) as a conductance G = 1/R (the division is by
    v_C >= v_floor), and its recursive filter (Eq. 25), saturated to the envelope's loads.

    Over N periods (rates.update_every, issue 9): ``i_sum`` is the window's sum of the
    estimator's current, ``vC`` the v_C at its end, ``v_C_prev`` the one before; the load
    current is the window's mean current less C dv_C/dt over the window, and beta_N =
    1 - (1 - beta)^N keeps the filter's time constant. N = 1 is Eq. 23-25 as stated."""
    C_over_Ts = _S("CTs") if _adaptive(spec) else C / T_s
    beta_N = 1 - (1 - beta) ** N
    doc_dv, doc_iR, doc_Gk, doc_Gf = _ESTIMATOR_DOCS[1 if N == 1 else "window"]
    dv = let("dv_C", clamp(vC - x_in["v_C_prev"], -N * dv_max, N * dv_max), doc_dv)
    i_R = let("i_R", i_sum / N - C_over_Ts / N * dv, doc_iR)
    G_k = let("G_k", i_R / sp.Max(vC, v_floor), doc_Gk)
    G_f = let("G_f", clamp(beta_N * G_k + (1 - beta_N) * x_in["G_hat"], G_min, G_max), doc_Gf)
    k_R = let("k_R", 1 / (1 + R_C * G_f), "R / R_t (DESIGN §2)")
    g_t = let("g_t", G_f * k_R, "1 / R_t (DESIGN §2)")
    return G_f, k_R, g_t


def _window(let, N: int, x_in, i_now, vC, vin):
    """The ISR's share of the estimator over a window of N periods (issue 9): accumulate the
    estimator's current (``i_now``: this period's), and at the window's last period hand the slow task a snapshot
    (the window's sum, v_C and V_in) and start a new window. Stated with select(), so the
    step stays straight-line."""
    end = let("update_due", ge(x_in["n_win"], N - sp.Rational(3, 2)), "this period ends an update window (n_win = N - 1)")
    let("n_win_next", select(end, 0, x_in["n_win"] + 1), "periods into the next window")
    acc = let("i_D_acc", x_in["i_D_sum"] + i_now, "window sum of the estimator's current, this period included")
    let("i_D_sum_next", select(end, 0, acc), "the running sum (restarted at a window end)")
    let("i_D_win_next", select(end, acc, x_in["i_D_win"]), "the complete window's sum, for the slow task")
    let("v_C_win_next", select(end, vC, x_in["v_C_win"]), "v_C at the window end, for the slow task")
    let("v_C_prev_next", select(end, x_in["v_C_win"], x_in["v_C_prev"]), "v_C at the window end before")
    let("v_in_win_next", select(end, vin, x_in["v_in_win"]), "V_in at the window end, for the slow task")


def _references(let, x_in, vC, vin, G_f, vin_slow=None, fine: bool = False, V_F=0):
    """3.-4. Steady-state duty (Eq. 26; with controller.model_diode the diode's drop V_F adds to
    the output the inductor sees with the switch off), and the references with the outer voltage loop."""
    d_ss = let("d_ss", clamp(steady_state_duty(vin if vin_slow is None else vin_slow, V_o + V_F, 1 / G_f), d_min, d_max),
               "steady-state duty d_ss(R^{k+1}) (Eq. 26), clamped to [d_min, d_max]")
    e_v = let("e_v", V_o - vC, "voltage error v_C,ref - v_C with v_C,ref = V_o,ref (Eq. 27)")
    p_v, i_v = k_p * e_v, k_i * T_s * e_v
    if fine:                 # voltage_loop.fine_band: the fine PI inside the band, continuous at its edge
        e_in = let("e_v_fine", clamp(e_v, -e_fine, e_fine), "the error's part inside the fine band (voltage_loop.fine_band)")
        p_v = k_p * e_v - (k_p - k_pf) * e_in
        i_v = k_i * T_s * e_v - (k_i - k_if) * T_s * e_in
    integ = let("integ_next", clamp(x_in["integ"] + i_v, -I_int, I_int), "PI integrator, clamped")
    if vin_slow is None:
        i_ff = V_o ** 2 * G_f / vin
    else:                    # rates.update_every > 1: the feed-forward from the slow task's sample
        i_ff = let("i_L_ff", V_o ** 2 * G_f / vin_slow, "power-balance feed-forward V_o^2/(R V_in)")
    i_ref = let("i_L_ref", clamp(i_ff + p_v + integ, 0, i_ref_max),
                "i_L,ref: power balance V_o^2/(R V_in) plus PI correction")
    return d_ss, i_ref


def _coefficients(let, vin, k_R, g_t, k: int = 1, diode: tuple | None = None):
    """The switched model's coefficients (Eq. 19), each times the switching period T_s / k
    (k = sampling.pwm_periods; 1: the control period, the paper's). ``diode`` (V_F, R_D, R_on:
    :func:`model_diode`): the diode's drop and resistance in the off mode's input and damping,
    the switch's resistance in the on mode's; None: the paper's model (b_off is b_v)."""
    T = T_s / k
    V_F, R_D, R_on = diode if diode is not None else (0, 0, 0)
    a_on_ii = -T * (R_L + R_on) / L
    a_vv = let("a_vv", -T * g_t / C, "T_s A_vv (both modes, Eq. 19)")
    a_ii = let("a_off_ii", -T * (R_L + R_D + R_C * k_R) / L, "T_s A_off,ii (Eq. 19)")
    a_iv = let("a_off_iv", -T * k_R / L, "T_s A_off,iv (Eq. 19)")
    a_vi = let("a_off_vi", T * k_R / C, "T_s A_off,vi (Eq. 19)")
    b_v = let("b_v", T * vin / L, "T_s V_in / L (Eq. 19)")
    b_off = b_v if diode is None else let("b_off", T * (vin - V_F) / L, "T_s (V_in - V_F) / L: the off mode's input")
    return a_on_ii, a_vv, a_ii, a_iv, a_vi, b_v, b_off


def model_diode(spec: Spec) -> tuple | None:
    """(V_F, R_D, R_on) from the plant section, for the controller's model where
    ``controller.model_diode`` asks for them; None: the paper's model, which has neither."""
    if not spec.controller.model_diode or spec.plant is None:
        return None
    p = spec.plant
    return sp.Float(p.V_F), sp.Float(p.R_D), sp.Float(p.R_on)


def _delay_compensation(let, ctl, x_in, x0, coeffs, k: int = 1):
    """The decision (u_prev, d_prev) computed last sample is being applied now: predict where
    it takes the state and optimise from there. (u_prev is 0 or 1 and selects one of the
    two predictions, on-first or off-first; saturating to the envelope keeps the candidates' start state inside
    the analysed ranges.) Returns that state and the period's current after its off interval
    (0 where the diode current ended: DCM)."""
    preds = {u_: control_period_prediction(let, f"_dc{u_}", x0, u_, x_in["d_prev"], ctl.model, coeffs, k)
             for u_ in (0, 1)}
    up = x_in["u_prev"]

    def blend(key):            # a select: the C computes only the prediction u_prev picks (codegen.core.branches)
        return select(up, preds[1][key], preds[0][key])
    x_dc = (let("i_L_dc", clamp(blend("i_p"), i_lo, i_hi),
                "i_L^{k+1} under the decision being applied (delay compensation), saturated"),
            let("v_C_dc", clamp(blend("v_p"), vC_lo, vC_hi), "v_C^{k+1} under the decision being applied, saturated"))
    let("i_D_avg_dc", clamp(blend("i_d"), 0, i_hi), "average diode current of the period under way")
    return x_dc, blend("i_off")


DI_RAMP = sp.Rational(1, 100)   # lambda_di's weight is full once i_off reaches this share of envelope.i_L's high end


def _current_change_weight(let, i_off) -> None:
    """controller.weights.lambda_di's weight for this step. Tracking the period average alone,
    the end current mirrors the start's error: a period-to-period alternation in CCM that
    lambda_di (i_L^{k+2} - i_L^{k+1})^2 damps (zero on the periodic orbit). Where the diode
    current of the period under way reaches 0 (DCM; ``i_off``, its current after the off
    interval, is 0), the next period has no memory of this one and the term would only hold
    the duty: the weight is 0 there, and rises linearly to lambda_di as i_off reaches
    DI_RAMP i_L,hi. One weight per step keeps J continuous in d; a ramp rather than a step
    keeps it continuous in i_off, so a rounding of i_off cannot switch the term."""
    let(LAMBDA_DI_K, sp.Min(lam_di, lam_di * i_off / (DI_RAMP * i_hi)),
        "lambda_di, less where the period under way nearly ends its diode current, 0 where it does (DCM)")


def _candidate(ctl, x_in, x0, u_: int, coeffs, d_ss, i_ref, k: int = 1, delta_v: bool = False) -> list[Binding]:
    """5.-6. One switch state's program: the prediction over the period (Eq. 22) and the cost (Eq. 27).
    ``delta_v``: Eq. 27's voltage error formed as (V_o - v_C^k) - Delta v_C, the predicted change
    summed from each interval's own start, instead of V_o - v_C^{k+1}: the same number, but a
    float's resolution is relative, and Delta v_C (a few mV) keeps it where v_C^{k+1} (24 V) would
    round to 1.9 uV (docs/float32.md). A Q format's resolution is absolute: it gains nothing."""
    cb: list[Binding] = []

    def clet(name, expr, doc):
        cb.append(Binding(name, expr, doc))
        return _S(name)

    pr = control_period_prediction(clet, "", x0, u_, d, ctl.model, coeffs, k)
    clet("i_L_pred", pr["i_p"], "predicted i_L^{k+1}(u, d) (Eq. 22)")
    clet("v_C_pred", pr["v_p"], "predicted v_C^{k+1}(u, d) (Eq. 22)")
    i_D = clet("i_D_avg_pred", clamp(pr["i_d"], 0, i_hi), "average diode current over the period")
    if ctl.current_term == "average":
        i_track = clet("i_L_avg_pred", pr["i_on"] + i_D + pr["i_drift"],
                       "predicted period-average i_L: what the power-balance i_L,ref describes")
    else:
        i_track = _S("i_L_pred")
    e_i = i_ref - i_track
    if k > 1:      # k switching periods' change reaches far past the envelope: saturated at +-i_L,hi, the
        e_i = clamp(e_i, -i_hi, i_hi)      # error keeps J's range (and its Q format) that of the envelope
    if delta_v:
        # w_v (e_0 - dv)^2 = w_v e_0^2 + w_v dv (dv - 2 e_0): the first term is the same for every
        # candidate (both patterns start from x0) and is left out; J is then the cost less it
        e_0 = clet("e_v_start", V_o - x0[1], "V_o - v_C at the period's start (the prediction's)")
        dv = clet("dv_C_pred", k * pr["dv"], "predicted change of v_C over the control period")
        v_term = w_v * dv * (dv - 2 * e_0)
    else:
        v_term = w_v * (V_o - _S("v_C_pred")) ** 2
    J = (v_term + w_i * e_i ** 2
         + lam_u * (u_ - x_in["u_prev"]) ** 2 + lam_d * (d - d_ss) ** 2)
    if ctl.lambda_dd:
        J += lam_dd * (d - x_in["d_prev"]) ** 2        # optional duty-change penalty (not in Eq. 27)
    if ctl.lambda_di:
        # optional penalty on the change of the period-start current (not in Eq. 27), its weight
        # lambda_di_k from the period under way (0 in DCM). A candidate whose diode current would
        # end (DCM) counts Heun's end below zero too ("i_short"): the CCM formula continued, so
        # J has no kink where the candidate enters DCM (the locator's first-order model of the
        # slope cannot place such a kink exactly).
        e_di = _S("i_L_pred") + pr.get("i_short", 0) - sp.Max(x0[0], 0)
        J += _S(LAMBDA_DI_K) * (huber(e_di, i_hi) if k > 1 else e_di ** 2)
    clet("J", J, "cost J(u, d) (Eq. 27)")
    return cb


class _Poly:
    """A polynomial in the duty d, coefficients from d^0 up (sympy expressions): the
    locator's slope is built from products of low-degree pieces, each bound once."""

    def __init__(self, c):
        self.c = [sp.sympify(x) for x in c] or [sp.Integer(0)]

    def _lift(self, o):
        return o if isinstance(o, _Poly) else _Poly([o])

    def __add__(self, o):
        o = self._lift(o)
        n = max(len(self.c), len(o.c))
        return _Poly([(self.c[k] if k < len(self.c) else 0) + (o.c[k] if k < len(o.c) else 0) for k in range(n)])

    def __sub__(self, o):
        return self + self._lift(o) * -1

    def __mul__(self, o):
        if not isinstance(o, _Poly):
            return _Poly([x * o for x in self.c])
        out = [sp.Integer(0)] * (len(self.c) + len(o.c) - 1)
        for i_, a in enumerate(self.c):
            for j_, b in enumerate(o.c):
                out[i_ + j_] += a * b
        return _Poly(out)


def window_start_name(u_: int) -> str:
    return f"j_lo_u{u_}"


def _locate(let, ctl, u_: int, x0, coeffs, i_ref, d_ss, d_prev, pwm_periods: int = 1) -> None:
    """The structured solver's locator (controller.solver, issue 9): a bisection on D for the
    duty where the cost stops falling, and from it the first index of the window of
    K = solver_window duties that the candidate loop evaluates. Branch-free: log2(M) levels
    of select(); no division. An odd K is centred on the located index j*; an even K takes
    one more test, of the slope at d_j* itself: falling there, the window reaches right of
    j* (K = 2: j*, j* + 1), else left (j* - 1, j*).

    Each level tests the sign of dJ/dd (Eq. 27) half a step below the tried duty d_t, on a
    first-order model of the period from its start (Euler slopes, per period): m = T_s (V_in
    - R_L i_L)/L with the switch on, s = -T_s (A_off x + b V_in)_0 the fall with it off.
    u = 1 (on first): i_1 = i_0 + d m, CCM when i_1 >= s h (h = 1 - d); u = 0 (off first): CCM
    when i_0 >= s h. Per mode, the diode charge Q_off(d) (CCM: the trapezoid, DCM: the
    triangle i^2/(2 s)) gives v_C^{k+1} = v_C (1 + a_vv) + a_vi Q_off and, with the on
    interval's share, the period-average current; dJ/dd/2 = -w_i (i_ref - i_avg) i_avg'
    - w_v (V_o - v_C^{k+1}) a_vi Q_off' + lambda_d (d - d_ss) (+ lambda_dd (d - d_prev)).
    CCM or DCM is decided by a comparison; the DCM slope is multiplied by s^2 > 0 (u = 1)
    or 2 s (u = 0) to clear the division by s. ``current_term: sample`` tracks the
    period-end current instead."""
    slope = _locator_slope(let, ctl, u_, x0, coeffs, i_ref, d_ss, d_prev, pwm_periods)
    lo = _bisect_slope(let, ctl.duty_set, u_, slope)
    _window_start(let, ctl, u_, lo, slope)


class _Binder:
    """Names each coefficient of a locator polynomial once (``loc<k>_u<u>_d<n>``)."""

    def __init__(self, let, u_: int):
        self.let, self.u_, self.k = let, u_, 0

    def __call__(self, p: "_Poly", what: str) -> "_Poly":
        k, self.k = self.k, self.k + 1
        return _Poly([self.let(f"loc{k}_u{self.u_}_d{n}", c_, f"locator: the d^{n} coefficient of {what}")
                      for n, c_ in enumerate(p.c)])


def _horner(p: "_Poly", d_):
    acc = p.c[-1]
    for c_ in reversed(p.c[:-1]):
        acc = acc * d_ + c_
    return acc


@dataclass(frozen=True)
class _LocatorTerms:
    """What the slope polynomials of one pattern are built from (see :func:`_locate`)."""
    i0: object
    m: object                 # i_L rise per period, switch on
    s: object                 # i_L fall per period, switch off
    e_0: object               # V_o - v_C^{k+1} without the diode's charge
    i_ref: object
    pen: "_Poly"              # the duty penalties' slope
    k: int                    # sampling.pwm_periods
    average: bool             # controller.current_term: average (else the period-end sample)


def _locator_slope(let, ctl, u_: int, x0, coeffs, i_ref, d_ss, d_prev, pwm_periods: int):
    """dJ/dd (Eq. 27) as a function of the tried duty, on the locator's first-order model:
    the CCM test and the CCM and DCM slope polynomials, bound once, evaluated by Horner."""
    a_on_ii, a_vv, a_ii, a_iv, a_vi, b_v, b_off = coeffs
    i0 = sp.Max(x0[0], 0)
    m = let(f"m_on_u{u_}", a_on_ii * i0 + b_v, "locator: i_L rise per period, switch on (Euler)")
    s = let(f"s_off_u{u_}", -(a_ii * i0 + a_iv * x0[1] + b_off), "locator: i_L fall per period, switch off (Euler)")
    # k = sampling.pwm_periods switching periods per control period (control_period_prediction):
    # v_C^{k+1} = v_0 (1 + k a_vv) + k a_vi Q_off, the tracked average gains (k - 1)/2 (i_end - i_0)
    # and the current change k (i_end - i_0); k = 1 is the paper's one period
    k = pwm_periods
    e_0 = let(f"e_0_u{u_}", V_o - x0[1] * (1 + k * a_vv), "locator: V_o - v_C^{k+1} without the diode's charge")
    D_ = _Poly([0, 1])
    pen = (D_ - d_ss) * lam_d + ((D_ - d_prev) * lam_dd if ctl.lambda_dd else _Poly([0]))
    x = _LocatorTerms(i0, m, s, e_0, i_ref, pen, k, ctl.current_term == "average")
    bind = _Binder(let, u_)
    if u_ == 1:
        ccm, J_ccm, J_dcm, e_end = _on_first_polys(bind, x, a_vi, bool(ctl.lambda_di))
    else:
        ccm, J_ccm, J_dcm, e_end = _off_first_polys(bind, x, a_vi, bool(ctl.lambda_di))
    polys = [bind(ccm, "the CCM test (>= 0: CCM)"), bind(J_ccm, "dJ/dd in CCM"), bind(J_dcm, "dJ/dd in DCM, scaled")]
    lam_k = _S(LAMBDA_DI_K)

    def slope(d_):                  # dJ/dd at d_ (DCM: scaled), CCM or DCM by the test
        if k == 1 or not ctl.lambda_di:
            return select(ge(_horner(polys[0], d_), 0), _horner(polys[1], d_), _horner(polys[2], d_))
        # huber's slope: lambda_di times the error clamped to +-i_L,hi, times its own slope k (m + s)
        di_t = clamp(_horner(e_end, d_), -i_hi, i_hi) * (lam_k * k * (m + s))
        return select(ge(_horner(polys[0], d_), 0), _horner(polys[1], d_) + di_t,
                      _horner(polys[2], d_) + di_t * s ** 2)
    return slope


def _on_first_polys(bind: _Binder, x: _LocatorTerms, a_vi, lambda_di: bool):
    """u = 1 (on first): i_1 = i_0 + d m, CCM when i_1 >= s h. Returns the CCM test, the CCM
    and DCM slopes and, with k > 1 and lambda_di, k (i_end - i_0) for huber's slope."""
    D_, one = _Poly([0, 1]), _Poly([1])
    H = one - D_                                             # h = 1 - d
    i0, m, s, e_0, i_ref, k = x.i0, x.m, x.s, x.e_0, x.i_ref, x.k
    drift = sp.Rational(k - 1, 2)
    a_vi_k = a_vi * k
    lam_k = _S(LAMBDA_DI_K)
    di_ccm, e_end = _Poly([0]), None        # lambda_di (i_end - i_0) i_end', i_end continued into DCM as in the cost
    i1 = bind(one * i0 + D_ * m, "i_1 = i_0 + d m")
    ccm = i1 - H * s
    q_off = bind(H * (i1 - H * (s / 2)), "the diode charge in CCM")
    if k == 1:
        r, di = ((bind(one * i_ref - D_ * (i1 + one * i0) * sp.Rational(1, 2) - q_off, "i_ref - i_avg"),
                  H * (m + s)) if x.average else (bind(one * i_ref - i1 + H * s, "i_ref - i_end"), one * (m + s)))
    elif x.average:
        r = bind(one * i_ref - D_ * (i1 + one * i0) * sp.Rational(1, 2) - q_off - (i1 - H * s - one * i0) * drift,
                 "i_ref - i_avg")
        di = H * (m + s) + one * (drift * (m + s))
    else:
        r, di = bind(one * (i_ref - i0) - (i1 - H * s - one * i0) * k, "i_ref - i_end"), one * (k * (m + s))
    if lambda_di and k == 1:                                 # i_end = i_1 - h s, continued below 0 in DCM
        di_ccm = bind(i1 - H * s - one * i0, "i_end - i_0") * (lam_k * (m + s))
    elif lambda_di:             # k (i_end - i_0) enters J through huber(): its slope is added at each tried duty
        e_end = bind((i1 - H * s - one * i0) * k, "k (i_end - i_0), continued below 0 in DCM")
    J_ccm = r * di * (-w_i) - (one * e_0 - q_off * a_vi_k) * (H * (m + s) - i1) * (w_v * a_vi_k) + x.pen + di_ccm
    s_e = bind(one * (s * e_0) - i1 * i1 * (a_vi_k / 2), "s (V_o - v_C^{k+1}) in DCM")
    dcm_i = (bind((one * i_ref - D_ * (i1 + one * i0) * sp.Rational(1, 2)) * s - i1 * i1 * sp.Rational(1, 2)
                  + one * (drift * s * i0), "s (i_ref - i_avg) in DCM") * i1 * (-w_i * (s + m))
             ) if x.average else _Poly([0])
    J_dcm = dcm_i - s_e * i1 * (w_v * a_vi_k * m) + (x.pen + di_ccm) * s ** 2
    return ccm, J_ccm, J_dcm, e_end


def _off_first_polys(bind: _Binder, x: _LocatorTerms, a_vi, lambda_di: bool):
    """u = 0 (off first): CCM when i_0 >= s h; in DCM Q_off = i_0^2/(2 s) has no slope in d."""
    assert x.k == 1, "the off-first locator models one switching period (codegen.spec.parse._solver refuses k > 1)"
    D_, one = _Poly([0, 1]), _Poly([1])
    H = one - D_
    i0, m, s, e_0, i_ref = x.i0, x.m, x.s, x.e_0, x.i_ref
    di_ccm = _Poly([0])
    ccm = one * i0 - H * s
    q_off = bind(H * (one * i0 - H * (s / 2)), "the diode charge in CCM")
    if x.average:
        r, di = bind(one * (i_ref - i0 + s / 2) - D_ * D_ * ((s + m) / 2), "i_ref - i_avg"), D_ * (s + m)
        r_dcm, di_dcm = bind(one * (2 * s * i_ref - i0 ** 2) - D_ * D_ * (s * m), "2 s (i_ref - i_avg) in DCM"), D_ * m
    else:
        r, di = bind(one * (i_ref - i0) + H * s - D_ * m, "i_ref - i_end"), one * (s + m)
        r_dcm, di_dcm = bind(one * (2 * s * i_ref) - D_ * (2 * s * m), "2 s (i_ref - i_end) in DCM"), one * m
    if lambda_di:                                            # i_end = i_0 - h s + d m, continued in DCM
        di_ccm = bind(D_ * m - H * s, "i_end - i_0") * (_S(LAMBDA_DI_K) * (m + s))
    J_ccm = r * di * (-w_i) - (one * e_0 - q_off * a_vi) * (H * s - one * i0) * (w_v * a_vi) + x.pen + di_ccm
    J_dcm = r_dcm * di_dcm * (-w_i) + (x.pen + di_ccm) * (2 * s)
    return ccm, J_ccm, J_dcm, None


def _bisect_slope(let, D, u_: int, slope):
    """log2(M) levels of select(): the last index the cost is known to fall to."""
    M = len(D)
    step = (D[-1] - D[0]) / (M - 1)
    lo = sp.Integer(0)
    b = 1 << ((M - 1).bit_length() - 1)
    level = 0
    while b:
        t = (sp.Integer(min(lo + b, M - 1)) if lo.is_Integer else
             let(f"j_try_u{u_}_{level}", sp.Min(lo + b, M - 1, evaluate=False), "locator: the index this level tries"))
        d_t = let(f"d_try_u{u_}_{level}", D[0] + step * (t - sp.Rational(1, 2)),
                  "locator: half a step below the tried duty")
        g = let(f"dJ_u{u_}_{level}", slope(d_t), "locator: dJ/dd there (DCM: times s^2 or 2 s), by Horner")
        lo = let(f"j_best_u{u_}_{level}", select(ge(g, 0), lo, t),
                 "locator: the last index the cost is known to fall to")
        b >>= 1
        level += 1
    return lo


def _window_start(let, ctl, u_: int, lo, slope) -> None:
    """The first index of the K = solver_window duties the candidate loop evaluates."""
    D = ctl.duty_set
    M = len(D)
    K = ctl.solver_window
    if K % 2:                # odd K: the window is centred on the located index
        start = lo - (K - 1) // 2
    else:                    # even K: one more test, at the located duty itself, says on which side
        d_lo = let(f"d_lo_u{u_}", D[0] + (D[-1] - D[0]) / (M - 1) * lo, "locator: the located duty")
        g = let(f"dJ_lo_u{u_}", slope(d_lo), "locator: dJ/dd at the located duty (DCM: times s^2 or 2 s)")
        start = lo - K // 2 + 1 - ge(g, 0)       # still falling there: the window reaches right of it
    let(window_start_name(u_), clamp(start, 0, M - K),
        f"first index of the {K} duties evaluated around the located minimiser")


def _adaptive(spec: Spec) -> bool:
    return spec.pinn is not None and spec.pinn.enabled


def _dyadic_below(x: float) -> float:
    """The largest power of two <= x (0 for x <= 0): a threshold exact in any Q format, so a
    comparison of exact values with it is exact too (the range analysis proves that)."""
    return 2.0 ** math.floor(math.log2(x)) if x > 0 else 0.0


def _parameter_values(spec: Spec, cost_shift: int = 0) -> dict[sp.Symbol, float]:
    """Every controller parameter symbol's value from the spec; Eq. 27's weights times
    2^-cost_shift (the arg-min is the same for any common positive factor)."""
    conv, ctl, env = spec.converter, spec.controller, spec.envelope
    G_lo, G_hi = 1.0 / env.R_load[1], 1.0 / env.R_load[0]
    k = 2.0 ** -cost_shift
    return {
        L: conv.L, C: conv.C, R_L: conv.R_L, R_C: conv.R_C, T_s: spec.T_s, V_o: conv.V_o_ref,
        beta: ctl.beta, w_v: ctl.w_v * k, w_i: ctl.w_i * k, lam_u: ctl.lambda_u * k, lam_d: ctl.lambda_d * k,
        lam_dd: ctl.lambda_dd * k, lam_di: ctl.lambda_di * k, K_obs: ctl.observer_gain,
        e_fine: ctl.fine_band, k_pf: ctl.k_p_fine, k_if: ctl.k_i_fine,
        k_p: ctl.k_p, k_i: ctl.k_i, I_int: ctl.integrator_limit, i_ref_max: ctl.i_ref_max,
        G_min: G_lo, G_max: G_hi, d_min: ctl.d_min, d_max: ctl.d_max,
        i_lo: env.i_L[0], i_hi: env.i_L[1], vC_lo: env.v_C[0], vC_hi: env.v_C[1],
        Vin_lo: env.V_in[0], Vin_hi: env.V_in[1],
        v_floor: V_C_FLOOR_FRACTION * env.V_in[0], eps_tau: eps_tau_value(spec), dv_max: ctl.dv_max,
        d_hold: _dyadic_below(0.5 * min(ctl.duty_set)),
        **({i_pk: spec.ratings.i_L_peak, v_ov: spec.ratings.v_o_max, uv_off: spec.ratings.uvlo[0],
            uv_on: spec.ratings.uvlo[1]} if spec.ratings is not None else {}),
    }


def leaf_intervals(spec: Spec) -> dict[str, tuple[float, float]]:
    """Ranges of the step's leaves. Raw measurements may lie beyond the envelope, anywhere
    their Q format holds (the step saturates them first); the state lies in the envelope."""
    env, ctl = spec.envelope, spec.controller
    margin = 1.25
    out = {
        "i_L": (env.i_L[0] * margin - 1, env.i_L[1] * margin),
        "v_C": (-env.v_C[1] * 0.25 - 1, env.v_C[1] * margin),
        "v_in": (-env.V_in[1] * 0.25 - 1, env.V_in[1] * margin),
        "u_prev": (0.0, 1.0),
        "d_prev": (min(ctl.duty_set), max(ctl.duty_set)),
        "G_hat": (1.0 / env.R_load[1], 1.0 / env.R_load[0]),
        "v_C_prev": env.v_C,
        "i_D_avg": (0.0, env.i_L[1]),
        "integ": (-ctl.integrator_limit, ctl.integrator_limit),
        "d": (min(ctl.duty_set), max(ctl.duty_set)),
    }
    if spec.ratings is not None:       # held off by the protection, the period's duty is 0
        out.update(trip=(0.0, float(contract.retry_periods(spec) or 1)), uvlo=(0.0, 1.0),
                   d_prev=(0.0, max(ctl.duty_set)))
        if spec.ratings.frozen_after:
            out.update(frozen=(0.0, float(spec.ratings.frozen_after)), v_C_seen=env.v_C)
    if contract.esr_state(spec):
        out["off_last"] = (0.0, 1.0)
    if contract.observer_state(spec):
        out["v_C_prior"] = env.v_C
    N = spec.update_every
    if N > 1:
        out.update(n_win=(0.0, float(N)), i_D_sum=(0.0, N * env.i_L[1]), i_D_win=(0.0, N * env.i_L[1]),
                   v_C_win=env.v_C, v_in_win=env.V_in)
    return out


def _with_runtime_coefficients(prog: StepProgram, spec: Spec) -> StepProgram:
    """The PINN's estimates replace the spec's L, C, R_L, R_C: the step reads them as the
    per-period coefficients T_s/L, T_s/C, C/T_s, R_L, R_C (no division in the step)."""
    sub = {L: T_s / _S("TsL"), C: T_s / _S("TsC"), R_L: _S("R_L_hat"), R_C: _S("R_C_hat")}
    prog.prologue = [Binding(b.name, b.expr.subs(sub), b.doc) for b in prog.prologue]
    prog.candidates = {u_: [Binding(b.name, b.expr.subs(sub), b.doc) for b in bs] for u_, bs in prog.candidates.items()}
    for sym in (L, C, R_L, R_C):
        prog.params.pop(sym)
    prog.model_params = MODEL_PARAMS
    prog.intervals.update(model_param_intervals(spec))
    return prog


def build_step(spec: Spec, cost_shift: int = 0, delta_v: bool = False) -> StepProgram:
    """The controller step of DESIGN §3 for ``spec``, as named bindings; ``cost_shift`` scales
    every weight of Eq. 27 by 2^-cost_shift (codegen.pipeline picks it where J would not fit);
    ``delta_v``: Eq. 27's voltage error from the predicted change of v_C (:func:`_candidate`; the
    number format asks for it, codegen.pipeline)."""
    ctl = spec.controller
    N = spec.update_every
    frozen = spec.ratings is not None and bool(spec.ratings.frozen_after)
    frozen_state = (FROZEN_STATE if contract.frozen_seen_state(spec) else FROZEN_STATE[:1]) if frozen else ()
    esr_state = ESR_STATE if contract.esr_state(spec) else ()
    observer = OBSERVER_STATE if contract.observer_state(spec) else ()
    state = (STATE + esr_state + observer + (PROTECTION_STATE if spec.ratings is not None else ()) + frozen_state
             + (WINDOW_STATE if N > 1 else ()))
    x_in = {n: _S(n) for n in INPUTS + state}
    pro = _Prologue()
    if spec.ratings is not None:
        _protection(pro.let, spec, x_in)
    pro.stage = "conditioning"
    diode = model_diode(spec)
    iL, vC, vin = _conditioning(pro.let, spec, x_in)
    if esr_state:
        pro.let("off_last_next", _ended_off(spec, x_in), "1: the period under way ends with the switch off")
    vC_mpc = _observer(pro.let, x_in, vC) if observer else vC      # the estimator keeps the sample
    fine = ctl.fine_band > 0
    pro.stage = "load estimator"
    if N == 1:
        G_f, k_R, g_t = _load_estimator(pro.let, spec, x_in, _estimator_current(spec, x_in, iL), vC)
        pro.stage = "references"
        d_ss, i_ref = _references(pro.let, x_in, vC_mpc, vin, G_f, fine=fine, V_F=diode[0] if diode else 0)
        pro.stage = "model coefficients"
        coeffs = _coefficients(pro.let, vin, k_R, g_t, spec.pwm_periods, diode)
    else:                    # the rate split (codegen.core.rates) moves what reads only the snapshot to <spec>_update()
        _window(pro.let, N, x_in, _estimator_current(spec, x_in, iL), vC, vin)
        G_f, k_R, g_t = _load_estimator(pro.let, spec, x_in, x_in["i_D_win"], x_in["v_C_win"], N)
        pro.stage = "references"
        d_ss, i_ref = _references(pro.let, x_in, vC_mpc, vin, G_f, vin_slow=x_in["v_in_win"], fine=fine,
                                  V_F=diode[0] if diode else 0)
        pro.stage = "model coefficients"
        coeffs = _coefficients(pro.let, x_in["v_in_win"], k_R, g_t, spec.pwm_periods, diode)
    pro.stage = "delay compensation"
    x0, i_off = (iL, vC_mpc), sp.Max(iL, 0)    # without the delay compensation: the sample's current
    if ctl.delay_compensation:
        x0, i_off = _delay_compensation(pro.let, ctl, x_in, x0, coeffs, spec.pwm_periods)
    if ctl.lambda_di:
        _current_change_weight(pro.let, i_off)
    structured = ctl.solver == "structured"
    pro.stage = "locator"
    if structured:
        for u_ in ctl.patterns:
            _locate(pro.let, ctl, u_, x0, coeffs, i_ref, d_ss, x_in["d_prev"], spec.pwm_periods)
    candidates = {u_: _candidate(ctl, x_in, x0, u_, coeffs, d_ss, i_ref, spec.pwm_periods, delta_v)
                  for u_ in ctl.patterns}
    window = {"v_C_prev": "v_C_prev_next", **{n: f"{n}_next" for n in WINDOW_STATE}} if N > 1 else {}
    prog = StepProgram(
        inputs=INPUTS, state=state, params=_parameter_values(spec, cost_shift), prologue=pro.bindings, candidates=candidates,
        duty_set=ctl.duty_set,
        state_update={"u_prev": "u", "d_prev": "d", "G_hat": "G_f", "v_C_prev": "v_C_k",
                      "i_D_avg": "i_D_avg_dc" if ctl.delay_compensation else "i_D_avg_pred",
                      "integ": "integ_next",
                      **({"trip": "trip_next", "uvlo": "uvlo_next"} if spec.ratings is not None else {}),
                      **({"frozen": "frozen_next"} if frozen else {}),
                      **({"v_C_seen": "v_C_meas" if ctl.esr_compensation else "v_C_k"}
                         if frozen and contract.frozen_seen_state(spec) else {}),
                      **({"off_last": "off_last_next"} if esr_state else {}),
                      **({"v_C_prior": "v_C_dc"} if observer else {}),
                      **window},
        intervals=leaf_intervals(spec),
        update_every=N,
        slow_state=("G_hat", "i_D_win", "v_C_win", "v_C_prev", "v_in_win") if N > 1 else (),
        update_owned=("G_hat",) if N > 1 else (),
        solver_window=ctl.solver_window if structured else 0,
        stages=pro.stages,
        cost_shift=cost_shift,
    )
    return _with_runtime_coefficients(prog, spec) if _adaptive(spec) else prog
