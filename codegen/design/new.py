"""``pecgen new``: a complete starting spec from four numbers (issue 10, item 2).

Every value is derived from V_in, V_o, the rated power and the switching frequency, and the
spec says how in its comments. It is a starting point for a real design: the parasitics are
assumed, and the passives should be checked against the parts that are bought.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from codegen import targets
from codegen.design.rules import TBPRD_MAX
from codegen.errors import SpecError
from codegen.spec import formulas as design
from codegen.spec.formulas import RIPPLE_I, RIPPLE_V, STEP_DEV
from codegen.spec.parse import DEFAULT_DIODE_V_F, ENVELOPE_V_IN_MARGIN, MAX_PWM_PERIODS, derived_envelope
from codegen.spec.schema import Converter, Envelope

DCR_LOSS = 0.005        # the assumed inductor DCR loses this fraction of the rated power
ESR_MAX = 5e-3          # the assumed capacitor ESR, ohm, and at most 0.5 % of the rated load
MAX_DUTY = 0.94         # the highest ideal d_ss a design may need (at V_in - 20 %): the derived duty set tops at 0.95
PWM_CLOCK_HZ = targets.get(targets.DEFAULT).pwm_clock_hz   # the default target's PWM clock (the F28379D's ePWM)
LOAD_RANGE = (0.05, 1.25)   # the envelope's loads, per unit of the rated power: 5 % to 125 %
I_REF_MAX_FRACTION = 0.7    # the outer loop's current limit: 0.7 of i_L's top (room for the ripple)
W_I = 0.5                   # Eq. 27's current weight, 1/A^2 (the shipped design's)
W_V_MAX = 1.0               # Eq. 27's voltage weight, 1/V^2, where the design allows it (the shipped design's)
W_V_MAX_MULTIRATE = 0.25    # ... and with sampling.pwm_periods > 1 (cost_weights)
W_RATIO_MARGIN = 10.0       # w_i / w_v at least this many times 2 L / C
# one decision per switching period up to the target's first design rate (Target.design_rates;
# c28x: pecgen new's ISR of about 2,715 cycles fits up to about 72 kHz: 70 kHz). Above it the PWM
# runs sampling.pwm_periods periods per decision, at a control rate of at most the second (c28x:
# that ISR, about 3,500 cycles with more duties and a finer locator, fits up to about 56 kHz: 50 kHz)
F_SINGLE_RATE_MAX, F_CONTROL_MAX = targets.get(targets.DEFAULT).design_rates


@dataclass(frozen=True)
class Design:
    name: str
    V_in: float
    V_o: float
    P: float
    f_s: float
    R_load: float
    D: float
    L: float
    C: float
    L_why: str
    C_why: str
    pwm_periods: int = 1     # sampling.pwm_periods: switching periods per control period
    target: str = targets.DEFAULT   # target.name

    @property
    def model_diode(self) -> bool:
        """controller.model_diode: the diode's drop is a share of V_in the model cannot leave out
        (at 3.3 V, 0.45 V is 14 %: without it the step over-predicts the off interval's current
        and the start-up stops short of V_o)."""
        return self.diode_V_F / self.V_in >= MODEL_DIODE_SHARE

    @property
    def diode_V_F(self) -> float:
        """The diode's drop the written spec's plant gets (plant.diode_V_F's default)."""
        return DEFAULT_DIODE_V_F

    @property
    def f_ctl(self) -> float:
        """The control (sampling) rate: f_s / pwm_periods (f_s here is the switching frequency)."""
        return self.f_s / self.pwm_periods


MODEL_DIODE_SHARE = 0.05  # the diode's V_F from this share of V_in up: controller.model_diode
L_FLOOR = 10e-9         # H: about what a power stage's layout adds; no design can rely on less


def _three_places(x: float) -> float:
    """Three decimals, or three significant digits below 0.01 (a 0.1 W, 400 V design's 0.64 mA
    current limit rounded to 1 mA, above the envelope's 0.91 mA)."""
    return round(x, 3) if abs(x) >= 0.01 else float(f"{x:.3g}")


def _round2(x: float) -> float:
    """Two significant digits: what a parts catalogue offers."""
    e = math.floor(math.log10(x))
    return round(x / 10 ** e, 1) * 10 ** e


def control_periods(f_sw: float, target: str = targets.DEFAULT) -> int:
    """sampling.pwm_periods for a switching frequency: 1 (one decision per switching period)
    up to the target's single-rate limit, else the fewest periods that bring the control rate
    down to its control-rate limit (Target.design_rates)."""
    single, control = design_rates(target)
    return 1 if f_sw <= single else math.ceil(f_sw / control - 1e-9)


def design_rates(target: str) -> tuple[float, float]:
    """The target's (single-rate, control-rate) limits for pecgen new's designs; a target without
    them is refused on --target."""
    rates = targets.get(target).design_rates
    if rates is None:
        raise SpecError("--target", f"pecgen new does not design for target {target!r} (an audit-only target)",
                        f"use one of: {', '.join(n for n in targets.names() if targets.get(n).design_rates)}")
    return rates


def derive(name: str, V_in: float, V_o: float, P: float, f_s: float, pwm_periods: int | None = None,
           target: str = targets.DEFAULT) -> Design:
    for field, v, unit, example in (("--vin", V_in, "V", "5V"), ("--vout", V_o, "V", "12V"), ("--power", P, "W", "10W"),
                                    ("--fsw", f_s, "Hz", "100kHz")):
        if not v > 0:
            raise SpecError(field, f"{v:g} {unit} is not positive", f"give a positive value with its unit, e.g. {example}")
    if V_o <= V_in:
        raise SpecError("--vout", f"{V_o:g} V is not above V_in = {V_in:g} V; a boost only steps up", "raise --vout")
    v_in_hi, v_in_lo = V_in * (1 + ENVELOPE_V_IN_MARGIN), V_in * (1 - ENVELOPE_V_IN_MARGIN)
    if V_o <= v_in_hi:
        raise SpecError("--vout", f"{V_o:g} V is within the envelope's input range (V_in +-20 % reaches {v_in_hi:g} V): "
                                  "a boost cannot regulate an input at or above its output",
                        f"raise --vout above {v_in_hi:g} V")
    d_top = 1 - v_in_lo / V_o
    if d_top > MAX_DUTY:
        raise SpecError("--vout", f"{V_o / V_in:.3g}x needs a duty of {d_top:.3f} at V_in - 20 %, above the {MAX_DUTY} "
                                  "a derived duty set covers (its top is 0.95; the losses grow as 1 / (1 - D)^2)",
                        f"keep V_o below {v_in_lo / (1 - MAX_DUTY):.4g} V, or use two stages or a coupled-inductor topology")
    f_lo = PWM_CLOCK_HZ / (TBPRD_MAX + 1)
    if f_s < f_lo:
        raise SpecError("--fsw", f"{f_s:g} Hz: the ePWM's 16-bit TBPRD at {PWM_CLOCK_HZ / 1e6:g} MHz reaches "
                                 f"down to {f_lo:.4g} Hz", f"give --fsw of at least {math.ceil(f_lo):d} Hz")
    D = 1 - V_in / V_o
    I_in = P / V_in
    L = _round2(design.inductor_for_ripple(V_in, V_o, P, f_s))
    if L < L_FLOOR:
        raise SpecError("--power", f"{P:g} W from {V_in:g} V is {I_in:.3g} A of input current, for which the ripple rule "
                                   f"gives L = {L * 1e9:.2g} nH: below the {L_FLOOR * 1e9:g} nH a board's own wiring adds",
                        "lower --power or --fsw, or raise --vin")
    k = control_periods(f_s, target) if pwm_periods is None else pwm_periods
    f_control = design_rates(target)[1]
    if k > MAX_PWM_PERIODS:
        raise SpecError("--fsw", f"{f_s / 1e6:g} MHz needs {k} switching periods per decision at {f_control / 1e3:g} kHz, "
                                 f"more than the {MAX_PWM_PERIODS} the control time base counts",
                        f"give --fsw of at most {MAX_PWM_PERIODS * f_control / 1e6:g} MHz")
    f_c = f_s / k / 150
    C_ripple, C_step = design.capacitor_for(V_in, V_o, P, f_s, f_c)
    C = _round2(max(C_ripple, C_step))
    return Design(name, V_in, V_o, P, f_s, V_o ** 2 / P, D, L, C, pwm_periods=k, target=target, L_why=
                  f"V_in D T / ({RIPPLE_I:g} I_in): {RIPPLE_I * 100:g} % ripple of the {I_in:.3g} A input current",
                  C_why=f"the larger of {RIPPLE_V * 100:g} % output ripple ({C_ripple * 1e6:.3g} uF) and a {STEP_DEV * 100:g} % "
                  f"deviation for a full-load step at the {f_c / 1e3:.3g} kHz outer loop ({C_step * 1e6:.3g} uF)")


def parasitics(d: Design) -> tuple[float, float]:
    """Assumed R_L and R_C, ohm (three significant digits): a DCR that loses 0.5 % of the
    rated power at the input current, V_in^2 DCR_LOSS / P, and an ESR of 5 mohm or 0.5 % of
    the rated load. (A fixed 20 mohm DCR lost 14 % of a 12 V, 1 kW design's power, whose
    d_ss then lay beyond its derived duty set.)"""
    R_L = DCR_LOSS * d.V_in ** 2 / d.P
    R_C = min(ESR_MAX, 0.005 * d.R_load)
    return float(f"{R_L:.3g}"), float(f"{R_C:.3g}")


def plant_resistances(d: Design) -> tuple[float, float]:
    """The simulated plant's switch R_on and diode R_D, ohm: each losing 0.5 % of the rated
    power at the input current, as the DCR (the plant's defaults, 15 and 20 mohm, lost 27 %
    and 36 % of a 3.3 V, 200 W design's power at its 60 A)."""
    r = parasitics(d)[0]
    return r, r


def envelope(d: Design) -> Envelope:
    """The operating envelope a new design states: the derived one (V_in +-20 %, i_L up to
    twice the input current at the heaviest load plus a period's rise, v_C up to 2 V_o) with
    loads from 5 % to 125 % of the rated power. (An envelope left out of a spec has loads a
    decade either side of R_load, 10x the rated power at the top: for a new design that set
    the current limit, the ratings and the start-up current at 26x the input current.)"""
    conv = Converter(V_in=d.V_in, V_o_ref=d.V_o, L=d.L, C=d.C, R_load=d.R_load, R_L=0.0, R_C=0.0)
    return derived_envelope(conv, 1 / d.f_s, LOAD_RANGE, derived=False)


M_DEFAULT = 10          # the duty set's size (at least)
STEP_RIPPLES = 2.0      # with pwm_periods > 1: one step of duty moves i_L over a control period by about this
                        # many of the switching period's ripple (codegen.spec.formulas.tick_duty_set puts them on ticks)


def duty_count(d: Design) -> int:
    """controller.M: 10, or with pwm_periods = k > 1 enough duties that one step of duty
    moves i_L over a control period by about STEP_RIPPLES switching ripples: a step of Delta d
    moves it by about k V_o Delta d T / L, the ripple is V_in D T / L, so Delta d = STEP_RIPPLES
    V_in D / (k V_o). (At 1 MHz and k = 25, M = 10 moved i_L by 22 A a step, about 11 ripples, on
    a 12 V -> 48 V, 100 W design, whose start-up swung between 10 and 30 A and tripped its 31 A
    limit; 16 duties, 5 ripples, missed the light load's band; 24, 3.5 ripples, regulated.)"""
    if d.pwm_periods == 1:
        return M_DEFAULT
    env = envelope(d)
    R_L, R_C = parasitics(d)
    d_lo, d_hi = design.required_duty_range(env.V_in, d.V_o, env.R_load, d.L, 1 / d.f_s, R_L, R_C)
    lo, hi = design.derived_duty_set(d_lo, d_hi, 2)
    ticks = round(PWM_CLOCK_HZ / d.f_s)
    step = max(1, round(STEP_RIPPLES * d.V_in * d.D / (d.pwm_periods * d.V_o) * ticks))     # in ticks
    span = math.ceil(hi * ticks - 1e-9) - max(1, math.ceil(lo * ticks - 1e-9))
    return max(M_DEFAULT, span // step + 1)         # the most that fit the range at that step


def cost_weights(d: Design) -> tuple[float, float]:
    """Eq. 27's w_v and w_i for this L and C. A one-period prediction sees the boost's right
    half-plane zero: more duty raises i_L by about V_o dT / 2L and lowers v_C by about
    i_L dT / C, so with a voltage error e_v as large as the current error e_i is in amperes
    (a start-up: e_v ~ V_o, e_i ~ i_L) the voltage term pulls the duty down and the current
    never rises, unless w_i / w_v >> 2 L / C. The shipped design has 26x that (10 uH,
    1030 uF); a 48 V -> 400 V, 270 uH / 150 uF design with the same weights has 0.14x and
    its start-up stalls at 200 V. Keep w_i and take w_v = min(1, w_i C / (W_RATIO_MARGIN 2 L)).
    With pwm_periods > 1 the cap is W_V_MAX_MULTIRATE: the voltage term's range (the
    envelope's v_C, 0 to 2 V_o) then sets J's Q format, and a finer duty set has closer
    costs (codegen.check.verify's near-ties: 0.149 % of the 1 MHz example's vectors at 1, 0.053 %
    at 0.25, against a limit of 0.1 %)."""
    cap = W_V_MAX if d.pwm_periods == 1 else W_V_MAX_MULTIRATE
    w_v = min(cap, W_I * d.C / (W_RATIO_MARGIN * 2 * d.L))
    return float(f"{w_v:.3g}"), W_I


LAMBDA_D = 0.02         # Eq. 27's lambda_d (the shipped design's), for an input current of I_BASE or more
LAMBDA_DI_SHARE = 0.5   # lambda_di = this times w_i, as the shipped spec (docs/simulation.md)
I_BASE = 1.0            # A


def duty_weight(d: Design) -> float:
    """Eq. 27's lambda_d, scaled down with the input current squared below 1 A. The current
    term w_i (i_ref - i)^2 is in amperes squared, lambda_d (d - d_ss)^2 is not, and d_ss is
    the CCM duty (Eq. 26): at a tenth of a 5 W, 48 V design's load (2 mA of input current)
    the duty term outweighed the current term 16 to 1 and held the duty near the CCM
    d_ss = 0.6, and v_o ran away upwards."""
    I_in = d.P / d.V_in
    return float(f"{LAMBDA_D * min(1.0, (I_in / I_BASE) ** 2):.3g}")


I_REF_MAX_FRACTION_MULTIRATE = 0.6   # ... with pwm_periods > 1: the current moves k switching periods between decisions


def current_limit(d: Design, env: Envelope) -> float:
    """controller.voltage_loop.i_ref_max: 0.7 of the envelope's i_L top, 0.6 where the PWM runs
    pwm_periods > 1 periods per decision (the current then moves further between two samples:
    at 0.7, a 12 V -> 48 V, 100 W, 1 MHz design's start-up reached 33.3 A against its 31 A)."""
    return (I_REF_MAX_FRACTION if d.pwm_periods == 1 else I_REF_MAX_FRACTION_MULTIRATE) * env.i_L[1]


def startup_duration(d: Design, env: Envelope) -> float:
    """The start-up scenario's length, s: the time to charge C from V_in to V_o at the
    outer loop's current limit (input power at that current less the rated load's), twice,
    plus 3 ms to settle; whole milliseconds, at least 8."""
    i_lim = current_limit(d, env)
    net = max(d.V_in * i_lim - d.P, 0.1 * d.V_in * i_lim)
    t = 2 * 0.5 * d.C * (d.V_o ** 2 - d.V_in ** 2) / net + 3e-3
    return max(8e-3, math.ceil(t * 1e3) / 1e3)


PI_FRACTIONS = (1 / 3, 1 / 5, 1 / 10, 1 / 20, 1 / 2, 2 / 3, 1.0, 1.5, 2.0, 3.0)   # crossover / resonance, best first
PI_MARGINS = (85, 75, 65, 55, 45, 88, 89.5)     # phase margin, deg, best first (near 90: where the plant's phase is ~0)


def baseline_candidates(d: Design) -> list[tuple[float, float]]:
    """(crossover Hz, phase margin deg) for the PI baseline, best first: a third of the output
    filter's resonance down to a twentieth, then above it, each with a margin of 85 deg down
    to 45, then near 90. Well below the resonance the duty-to-v_o plant's phase nears 0 deg
    and a PI (k_p, k_i >= 0) reaches only a margin near 90; where it can depends on the
    design, so the caller tunes each in turn (sim.tuning.tune_pi) and keeps the first that a
    PI can give."""
    f0 = design.boost_resonance(d.V_in, d.V_o, d.L, d.C)
    return [(float(f"{f0 * k:.3g}"), pm) for k in PI_FRACTIONS for pm in PI_MARGINS]


def step_duration(d: Design, baseline: tuple[float, float]) -> float:
    """A load-step scenario's length, s: the step at 1 ms, then 8 time constants of the
    slower loop (the MPC's outer loop at f_s / 150, or the PI baseline's crossover), at least
    5 ms; whole milliseconds. (A fixed 6 ms left a 77 Hz PI baseline unsettled.)"""
    f_slow = min(d.f_ctl / 150, baseline[0])
    return 1e-3 + max(5e-3, math.ceil(8 / (2 * math.pi * f_slow) * 1e3) / 1e3)


WINDOW_VECTORS = 100_000   # pecgen verify's (and build's) default: the window is sized on the vectors build checks
WINDOW_MAX = 7             # the largest window tried before the spec falls back to enumerating D


@dataclass(frozen=True)
class Window:
    """controller.solver_window as sized by :func:`size_window`: ``K`` the smallest window whose
    decisions equal the enumeration's (None: none up to K_max did), ``tried`` what each
    smaller one missed, one line each for the spec's comment."""
    K: int | None
    K_max: int
    vectors: int
    tried: tuple[str, ...]


def size_window(data: dict, name: str, progress=None, n: int = WINDOW_VECTORS) -> Window:
    """The smallest controller.solver_window, from 2 up, whose decisions equal the float
    enumeration's (near-ties within 0.1 % allowed) on verify's ``n`` vectors, by
    :func:`codegen.check.verify.window_check` on the spec ``data`` (issue 9: a window of 2 is the
    cheapest; the locator's first-order model can miss by more on another design). The same
    vectors as `pecgen verify`'s and `pecgen build`'s defaults: a spec written with this
    window passes their decision check."""
    import copy

    from codegen.check.verify import window_check
    from codegen.pipeline import compile_spec
    from codegen.spec.parse import parse_spec
    M = int(data["controller"].get("M", 10))
    notes = []
    for K in range(2, min(WINDOW_MAX, M - 1) + 1):
        trial = copy.deepcopy(data)
        trial["controller"]["solver_window"] = K
        res = window_check(compile_spec(parse_spec(trial, default_name=name), with_pinn=False), n=n)
        if progress is not None:
            progress(K, res)
        if res["mismatch"] == 0:
            return Window(K, WINDOW_MAX, n, tuple(notes))
        notes.append(f"a window of {K} missed {res['mismatch']} of {res['vectors']:,} decisions, "
                     f"the worst {100 * res['worst_excess']:.2g} % above the best cost")
    return Window(None, min(WINDOW_MAX, M - 1), n, tuple(notes))


def _hz(f: float) -> str:
    """A frequency to three significant digits, in Hz below 1 kHz, else kHz (a spec value)."""
    return f"{f:.3g} Hz" if f < 1e3 else f"{f / 1e3:.3g} kHz"


def render(d: Design, baseline: tuple[float, float] | None = None, window: Window | None = None) -> str:
    """The spec's text; ``window`` None leaves controller.solver_window to its default."""
    from codegen.emit.printer import template_env
    env = envelope(d)
    baseline = baseline or baseline_candidates(d)[0]
    _, R_crit = design.ccm_boundary(d.V_in, d.V_o, 1 / d.f_s, d.L)
    single = d.pwm_periods == 1
    return template_env().get_template("new_spec.yaml.j2").render(
        window=window, d=d, env=env, R_crit=R_crit, crossover=_hz(d.f_ctl / 150), i_peak=env.i_L[1], load_range=LOAD_RANGE,
        f_single_rate_max=design_rates(d.target)[0], M=duty_count(d), ticks=round(PWM_CLOCK_HZ / d.f_s),
        target=targets.get(d.target), default_target=d.target == targets.DEFAULT,
        slow_core=targets.get(d.target).cost_model.placement["update"]["core"],
        task="ISR" if targets.get(d.target).cost_model.placement["step"]["core"] == "CPU1" else "CLA task",
        step_ripples=STEP_RIPPLES, i_ref_fraction=I_REF_MAX_FRACTION if single else I_REF_MAX_FRACTION_MULTIRATE,
        w_v_cap=f"{W_V_MAX if single else W_V_MAX_MULTIRATE:g}",
        t_startup=startup_duration(d, env), t_step=step_duration(d, baseline), baseline=baseline,
        weights=cost_weights(d), lambda_d=duty_weight(d), parasitics=parasitics(d), plant_r=plant_resistances(d),
        lambda_di=float(f"{LAMBDA_DI_SHARE * W_I / d.pwm_periods:.3g}"),    # w_i / 2 per switching period of a decision
        i_ref_max=_three_places(current_limit(d, env)), beta=min(1.0, round((1 / d.f_ctl) / 1e-3, 6)),
        v_ov=round(1.25 * d.V_o, 3), v_cmax=round(1.5 * d.V_o, 3), uvlo=(round(0.7 * d.V_in, 3), round(0.75 * d.V_in, 3)))
