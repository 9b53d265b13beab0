"""The interfaces the compiler, the emulator, verify, sim/ and pinn/ share: each stated once.

* the step's inputs, state (with its initial value) and outputs, with their C types and docs;
* the runtime model coefficients the step reads (fed by the PINN);
* the PINN's window and outputs;
* the ePWM period (TBPRD) of a spec;
* the CCM/DCM boundary of the ideal boost;
* the drift ranges of the estimated parameters.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from codegen.core.numformat import FLAG, INDEX, REGISTER, VALUE
from codegen.spec import formulas as design
from codegen.spec.schema import Interval, Spec


@dataclass(frozen=True)
class Signal:
    """One field of a generated struct: its name, its kind (codegen.core.numformat: a value in
    the number format, a flag, an index or a register; the format gives its C type), and what
    it holds."""
    name: str
    kind: str
    doc: str


# --- the step: <spec>_step(state, [params,] in, out) ---------------------------------------
STEP_INPUTS = (
    Signal("i_L", VALUE, "inductor current, A"),
    Signal("v_C", VALUE, "output (capacitor) voltage, V"),
    Signal("v_in", VALUE, "input voltage, V"),
)
STEP_STATE = (
    Signal("u_prev", FLAG, "switch state decided last period (0/1)"),
    Signal("d_prev", VALUE, "duty decided last period"),
    Signal("G_hat", VALUE, "filtered load conductance 1/R, S (Eq. 25)"),
    Signal("v_C_prev", VALUE, "v_C at the estimator's previous sample, V (Eq. 23)"),
    Signal("i_D_avg", VALUE, "model's average diode current over the last period, A"),
    Signal("integ", VALUE, "outer voltage-loop integrator, A"),
)
# with ``controller.esr_compensation`` and the delay compensation: whether the period that ended
# at this sample (decided two samples back) ended with the switch off, the diode then conducting
ESR_STATE = (
    Signal("off_last", VALUE, "1: the period that ended at this sample ended with the switch off"),
)
# with ``controller.observer_gain`` < 1: the observer's prior, v_C at this sample as the last
# step predicted it (the delay compensation's v_C^{k+1})
OBSERVER_STATE = (
    Signal("v_C_prior", VALUE, "v_C at this sample as the last step predicted it, V (the observer's prior)"),
)
# with ``ratings:`` (issue 11): the protection's state, and why the switch is held off
PROTECTION_STATE = (
    Signal("trip", VALUE, "periods the switch stays off after an over-current/over-voltage trip"),
    Signal("uvlo", VALUE, "under-voltage lockout engaged (1) or not (0)"),
)
# with ``ratings.frozen_after``: the frozen-sensor detector's count
FROZEN_STATE = (
    Signal("frozen", VALUE, "consecutive periods v_C's sample equalled the last one (frozen-sensor detector)"),
    Signal("v_C_seen", VALUE, "the last period's v_C sample, saturated (the detector's, with a rate split)"),
)
# with ``rates.update_every`` N > 1 (issue 9): the ISR's window accumulators, which
# <spec>_update() reads, and the flag that tells the caller a window has ended
WINDOW_STATE = (
    Signal("n_win", VALUE, "periods into the update window"),
    Signal("i_D_sum", VALUE, "sum of the average diode current over the window so far, A"),
    Signal("i_D_win", VALUE, "the last complete window's sum of the average diode current, A"),
    Signal("v_C_win", VALUE, "v_C at the last window end, V"),
    Signal("v_in_win", VALUE, "V_in at the last window end, V"),
)
# every state field a step may keep, in the state struct's order (a spec keeps those its graph uses)
ALL_STATE = STEP_STATE + ESR_STATE + OBSERVER_STATE + PROTECTION_STATE + FROZEN_STATE + WINDOW_STATE
RATE_OUTPUTS = (
    Signal("update_due", FLAG, "1: a window ended this period, run <spec>_update() (its result is used from "
           "the next period)"),
)
PROTECTION_OUTPUTS = (
    Signal("protect", FLAG, "why the switch is held off: 1 over-current, 2 over-voltage, 4 UVLO, 8 latched, 16 frozen v_C sensor; 0 none"),
)
HELD_OFF = {"u": 0, "d_index": -1, "d": 0.0, "cmpa": 0}     # the decision while protect != 0
PROTECT_BITS = {"over_current": 1, "over_voltage": 2, "uvlo": 4, "latched": 8, "frozen_sensor": 16}
# the arg-min's payload: what each candidate yields and the chosen one's values are output
PAYLOAD = (
    Signal("J", VALUE, "cost of the chosen candidate (Eq. 27)"),
    Signal("i_L_pred", VALUE, "predicted i_L^{k+1}, A (Eq. 22)"),
    Signal("v_C_pred", VALUE, "predicted v_C^{k+1}, V (Eq. 22)"),
    Signal("i_D_avg_pred", VALUE, "predicted average diode current, A"),
)
DECISION = (
    Signal("u", FLAG, "optimal switch state u^{k,opt} (Eq. 28)"),
    Signal("d_index", INDEX, "index of d^{k,opt} in D"),
    Signal("d", VALUE, "optimal duty d^{k,opt}"),
    Signal("cmpa", REGISTER, "ePWM CMPA for d^{k,opt}"),
)
# prologue values the step also outputs, for logging and the report
DIAGNOSTICS = (
    Signal("d_ss", VALUE, "steady-state duty d_ss (Eq. 26)"),
    Signal("i_L_ref", VALUE, "inductor-current reference, A"),
    Signal("G_f", VALUE, "load conductance used this period, S"),
)
STEP_OUTPUTS = DECISION + PAYLOAD + DIAGNOSTICS
# the model coefficients the step reads at run time (the PINN's estimates, converted)
MODEL_PARAMS = (
    Signal("TsL", VALUE, "T_s / L, A per V per period"),
    Signal("TsC", VALUE, "T_s / C, V per A per period"),
    Signal("CTs", VALUE, "C / T_s, A per V"),
    Signal("R_L_hat", VALUE, "inductor DCR R_L, ohm"),
    Signal("R_C_hat", VALUE, "capacitor ESR R_C, ohm"),
)


def kind_of(name: str) -> str:
    """The kind of a step input, state or parameter field (a value where none is declared)."""
    return {s.name: s.kind for s in STEP_INPUTS + ALL_STATE + MODEL_PARAMS}.get(name, VALUE)


def names(signals) -> tuple[str, ...]:
    return tuple(s.name for s in signals)


# the state fields <spec>_init() sets to the present sample v_C_now (saturated to the envelope)
V_C_NOW_STATE = ("v_C_prev", "v_C_win", "v_C_seen", "v_C_prior")


def initial_state(spec: Spec, v_C_now: float) -> dict[str, float]:
    """The step's state after ``<spec>_init(s, v_C_now)``, in SI units: switch off, the
    smallest duty, the nominal load, and v_C_prev = the present sample (no first-step jump),
    saturated to the envelope (a bad first sample cannot put the state outside it)."""
    lo, hi = spec.envelope.v_C
    state = {"u_prev": 0.0, "d_prev": spec.controller.duty_set[0], "G_hat": 1.0 / spec.converter.R_load,
             "v_C_prev": min(max(v_C_now, lo), hi), "i_D_avg": 0.0, "integ": 0.0}
    if esr_state(spec):
        state["off_last"] = 0.0
    if observer_state(spec):
        state["v_C_prior"] = state["v_C_prev"]
    if spec.ratings is not None:
        state.update(trip=0.0, uvlo=1.0)     # locked out until the first sample shows V_in above the 'on' level
        if spec.ratings.frozen_after:
            state.update(frozen=0.0, **({"v_C_seen": state["v_C_prev"]} if frozen_seen_state(spec) else {}))
    if spec.update_every > 1:                # an empty window that starts now
        state.update(n_win=0.0, i_D_sum=0.0, i_D_win=0.0, v_C_win=state["v_C_prev"], v_in_win=spec.converter.V_in)
    return state


def esr_state(spec: Spec) -> bool:
    """Whether the step keeps ``off_last``: the ESR compensation with the delay compensation.
    Without the delay, the period that ended at the sample is the one u_prev and d_prev decided."""
    return spec.controller.esr_compensation and spec.controller.delay_compensation


def observer_state(spec: Spec) -> bool:
    """Whether the step keeps ``v_C_prior``: an observer gain below 1 (controller.observer_gain)."""
    return spec.controller.observer_gain < 1.0


def frozen_seen_state(spec: Spec) -> bool:
    """Whether the frozen-sensor detector keeps the last raw sample in ``v_C_seen``: with a rate
    split (v_C_prev is per window then) or the ESR compensation (v_C_prev is corrected)."""
    return spec.update_every > 1 or spec.controller.esr_compensation


def retry_periods(spec: Spec) -> int | None:
    """An OC/OV trip holds the switch off for this many periods (None: until init())."""
    r = spec.ratings.retry_after
    return None if r is None else max(1, round(r / spec.T_s))


# --- the PINN's tie to its design -----------------------------------------------------------
SPEC_HASH_KEY = "pecgen_spec_hash"      # ONNX metadata_props key
# the windowed identifier (issue 12): the range of each input feature over its training
# windows, in its ONNX metadata (JSON [[name, lo, hi], ...]); the compiled C saturates to it
FEATURE_BOUNDS_KEY = "pecgen_feature_bounds"


def _plant_fields(spec: Spec) -> dict | None:
    """The plant as training sees it: the ADC's full scales are in plant.adc; which pins and
    front ends give them (plant.sensors) does not change the data."""
    import dataclasses
    if spec.plant is None:
        return None
    d = dataclasses.asdict(spec.plant)
    d.pop("sensors", None)
    for key in ("gains", "offsets"):   # one board's sense chains (a sweep's sample): training sees the nominal
        d["adc"].pop(key, None)
    if not d["L_saturation"]:          # a linear inductor: the hash of a spec from before the field
        d.pop("L_saturation")
    return d


def training_hash(spec: Spec) -> str:
    """A hash of the spec fields the PINN's training depends on: the converter, the sampling,
    the duty set, the envelope, the plant and the PINN's data ranges and architecture (not
    the training's own settings such as epochs or seed). A model stamped with another hash
    was trained for another design."""
    import dataclasses
    import hashlib
    import json
    p = spec.pinn
    fields = {
        "converter": dataclasses.asdict(spec.converter), "T_s": spec.T_s, "duty_set": list(spec.controller.duty_set),
        "envelope": dataclasses.asdict(spec.envelope), "plant": _plant_fields(spec),
        "pinn": {k: getattr(p, k) for k in ("hidden", "L_range", "C_range", "R_L_range", "R_C_range", "V_in_range",
                                             "R_range", "I_cc_range", "cc_fraction", "synthetic_backward")},
    }
    text = json.dumps(fields, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- the PINN: <spec>_pinn(window, estimate) --------------------------------------------------
PINN_FEATURES = ("i_L", "v_C", "u", "d", "v_in")     # one sample of the window
PINN_WINDOW = 4                                      # samples, oldest first
PINN_PARAMS = ("L", "C", "R", "R_L", "R_C")          # Psi (Eq. 15)
PINN_OUTPUTS = ("i_L_next", "v_C_next", "u_next") + PINN_PARAMS
PINN_N_IN = PINN_WINDOW * len(PINN_FEATURES)
PINN_N_OUT = len(PINN_OUTPUTS)
PINN_ESTIMATES_USED = ("L", "C", "R_L", "R_C")      # what params_from_pinn turns into MODEL_PARAMS
# the windowed identifier's network (pinn/identifier.py): ln(theta / theta_0), then ln sigma
IDENTIFIER_OUTPUTS = tuple(f"ln_{p}" for p in PINN_PARAMS) + tuple(f"ln_sigma_{p}" for p in PINN_PARAMS)
# its gate (issue 12, item 3): an estimate is taken where its sigma is at most this (the issue's
# absolute targets), else the last taken value is held
IDENTIFIER_GATE = {"L": 0.01, "C": 0.01, "R": 0.02, "R_L": 0.10, "R_C": 0.10}
# its L and R_L guesses from the two slopes (pinn.identifier.two_slope) apply where the current
# flows at mid-off in every period: the mid-off mean, less this many times its spread with the duty,
# above this share of the on-interval rise (the features' C tests the same)
TWO_SLOPE_SPREADS = 3.0
TWO_SLOPE_FLOOR = 0.1
# the R_L and R_C guesses, R_L / R_L0 and R_C / R_C0, saturated to these ranges (noise on short
# windows, and near a small determinant)
R_L_GUESS_RANGE = (-4.0, 6.0)
R_C_GUESS_RANGE = (-4.0, 6.0)
# the R guess's fall (pinn.identifier.diode_R): passes for its mean current's resistive drop
R_GUESS_PASSES = 2


def identifier_losses(spec: Spec) -> tuple[float, float, float]:
    """R_on, R_D and V_F as the identifier's L guess accounts for them: the plant's where its
    network trains with ``pinn.identifier.physics: plant``, else none."""
    s = spec.pinn.identifier if spec.pinn is not None else None
    if s is not None and s.physics == "plant":
        return spec.plant.R_on, spec.plant.R_D, spec.plant.V_F
    return 0.0, 0.0, 0.0


def nominal_theta(spec: Spec) -> tuple[float, ...]:
    """theta_0, in PINN_PARAMS order: the converter section's L, C, R_load, R_L and R_C (the
    identifier's outputs are ln(theta / theta_0))."""
    c = spec.converter
    return c.L, c.C, c.R_load, c.R_L, c.R_C


def pinn_window_names() -> list[str]:
    """The network's inputs in order: ``i_L_0, v_C_0, ..., v_in_3`` (sample 0 the oldest)."""
    return [f"{f}_{j}" for j in range(PINN_WINDOW) for f in PINN_FEATURES]


def drift_ranges(spec: Spec) -> dict[str, Interval]:
    """The absolute ranges of L, C, R_L and R_C that estimates are saturated to: the spec's
    nominal values times its ``pinn.*_range`` drift factors."""
    c, p = spec.converter, spec.pinn
    return {"L": (c.L * p.L_range[0], c.L * p.L_range[1]), "C": (c.C * p.C_range[0], c.C * p.C_range[1]),
            "R_L": (c.R_L * p.R_L_range[0], c.R_L * p.R_L_range[1]),
            "R_C": (c.R_C * p.R_C_range[0], c.R_C * p.R_C_range[1])}


# --- the ePWM -----------------------------------------------------------------------------------
def pwm_period_ticks(spec: Spec) -> int:
    """TBPRD + 1 in up-count mode: the EPWMCLK ticks of one switching period, nearest to
    T_s / sampling.pwm_periods."""
    return max(2, round(spec.target.pwm_clock_hz / spec.f_sw))


def control_tbprd(spec: Spec) -> int:
    """The control time base's period register (sampling.pwm_periods > 1: ePWM1 counts
    pwm_periods switching periods, codegen.targets.c28x.firmware)."""
    return spec.pwm_periods * pwm_period_ticks(spec) - 1


def tbprd(spec: Spec) -> int:
    """The ePWM period register: f_pwm = EPWMCLK / (TBPRD + 1)."""
    return pwm_period_ticks(spec) - 1


def pwm_frequency_hz(spec: Spec) -> float:
    return spec.target.pwm_clock_hz / pwm_period_ticks(spec)


def cmpa_table(spec: Spec, duties) -> list[int]:
    """ePWM compare values round(d * (TBPRD + 1)) for the duties D."""
    period = pwm_period_ticks(spec)
    return [round(dv * period) for dv in duties]


# --- the CCM/DCM boundary ---------------------------------------------------------------------
def ccm_boundary(V_in: float, V_o: float, T_s: float, L: float) -> tuple[float, float]:
    """(K_crit, R_crit) of the ideal boost (:func:`codegen.spec.formulas.ccm_boundary`)."""
    return design.ccm_boundary(V_in, V_o, T_s, L)


# the identifier's features as pinn.identifier.features forms them: a network trained on other
# features reads these wrongly. 2: the L guess from the two slopes (before: the rise alone);
# 3: and their R_L guess, the R guess's fall with the losses and the R_C guess
IDENTIFIER_FEATURES_VERSION = 3


def identifier_hash(spec: Spec) -> str:
    """What a windowed identifier's training depends on: the PINN's design hash (converter,
    sampling, duty set, envelope, plant, drift ranges), the identifier's own architecture
    and physics (pinn/identifier.py) and its features' version."""
    import hashlib
    s = spec.pinn.identifier
    text = (f"{training_hash(spec)}|{s.samples_per_period}|{list(s.hidden)}|{s.physics}"
            f"|features {IDENTIFIER_FEATURES_VERSION}") if s else ""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- the capacitor health monitor (pinn/health.py; its C: codegen/estimators/health.py) -------
HEALTH_I_MIN = 0.05       # A: a diode current below this carries no ESR step (DCM)
HEALTH_Z_FLAG = 4.0       # a flag's threshold lies this many sigmas from the nominal value
HEALTH_PRIOR_B = 0.3      # relative sigma of the prior on 1/C (the PINN's drift range C x[0.7, 1.1])


def adc_sigma(spec: Spec) -> tuple[float, float]:
    """rms noise of an i_L and a v_o sample: the spec's Gaussian noise plus quantisation."""
    adc = spec.plant.adc
    out = []
    for lo, hi in (adc.i_L_range, adc.v_C_range):
        lsb = (hi - lo) / 2 ** adc.bits
        out.append(math.sqrt((adc.noise_lsb * lsb) ** 2 + lsb ** 2 / 12))
    return out[0], out[1]
