"""Load and validate a pecgen spec (YAML) into a typed, immutable :class:`Spec`.

Every failure raises :class:`SpecError` naming the field and the fix; nothing is written
before validation passes. Values accept SI numbers or strings with units (``"10 uH"``).
"""
from __future__ import annotations

import difflib
import hashlib
import math
from pathlib import Path

import yaml

from codegen import targets
from codegen.errors import SpecError
from codegen.spec import formulas as design
from codegen.spec.schema import (
    ADCSpec,
    BaselinePI,
    Controller,
    Converter,
    Envelope,
    Health,
    IdentifierSpec,
    Interval,
    Metrics,
    PinnSpec,
    PlantSpec,
    Ratings,
    Scenario,
    Sensor,
    Sensors,
    Spec,
    Target,
)
from codegen.spec.tolerances import Tolerances, parse_tolerances
from codegen.spec.units import parse_quantity

SCHEMA = {
    "name": None, "description": None,
    "converter": {"V_in": "V", "V_o_ref": "V", "L": "H", "C": "F", "R_load": "ohm", "R_L": "ohm", "R_C": "ohm"},
    "sampling": {"f_s": "Hz", "T_s": "s", "f_sw": "Hz", "pwm_periods": ""},
    "controller": {
        "model": None, "duty_set": None, "current_term": None, "delay_compensation": None, "esr_compensation": None,
        "model_diode": None,
        "weights": {"w_v": "1/V^2", "w_i": "1/A^2", "lambda_u": "", "lambda_d": "", "lambda_dd": "",
                    "lambda_di": "1/A^2"},
        "load_estimator": {"beta": "", "current": None, "dv_max": "V"},
        "voltage_loop": {"k_p": "A/V", "k_i": "A/(V*s)", "crossover": "Hz", "phase_margin": "deg",
                         "integrator_limit": "A", "i_ref_max": "A", "fine_band": "V", "fine_crossover": "Hz"},
        "d_min": "", "d_max": "", "M": "", "solver": None, "solver_window": "", "patterns": None,
        "observer_gain": "",
    },
    "envelope": {"V_in": "V", "i_L": "A", "v_C": "V", "R_load": "ohm"},
    "target": {"name": None, "chip": None, "clock": "Hz", "pwm_clock": "Hz", "unroll": None},
    "plant": {
        "R_on": "ohm", "rectifier": None, "diode_V_F": "V", "diode_R_D": "ohm", "dead_time": "s",
        "computation_delay": None, "L_saturation": None,
        "adc": {"enabled": None, "bits": "", "i_L_range": "A", "v_C_range": "V", "v_in_range": "V",
                "noise_lsb": "", "seed": ""},
    },
    "sensors": {"reference": "V", "comparator_reference": "V",
                "i_L": {"pin": None, "gain": "V/A", "offset": "V", "source_impedance": "ohm"},
                "v_C": {"pin": None, "gain": "", "offset": "V", "source_impedance": "ohm"},
                "v_in": {"pin": None, "gain": "", "offset": "V", "source_impedance": "ohm"}},
    "baseline_pi": {"crossover": "Hz", "phase_margin": "deg"},
    "metrics": {"settling_band_pct": "", "steady_window": "s"},
    "pinn": {
        "enabled": None, "model": None, "hidden": None, "samples": "", "seed": "", "max_epochs": "",
        "batch_size": "", "patience": "", "learning_rate": "", "w_d": "", "w_f": "", "w_u": "",
        "synthetic_backward": None, "update_every": "", "L_range": "", "C_range": "", "R_L_range": "",
        "R_C_range": "", "V_in_range": "V", "R_range": "ohm", "I_cc_range": "A", "cc_fraction": "",
        "identifier": {"enabled": None, "model": None, "samples_per_period": "", "window_periods": "", "every": "",
                       "physics": None, "hidden": None, "epochs": "", "windows": "", "seed": ""},
    },
    "rates": {"update_every": ""},
    "health": {"C_min": "", "ESR_max": "", "window_periods": "", "every": ""},
    "ratings": {"i_L_peak": "A", "v_o_max": "V", "v_C_max": "V", "uvlo": "V", "retry_after": "s", "frozen_after": ""},
    "scenarios": None,
    "tolerances": None,         # codegen.spec.tolerances validates it
}
SCENARIO_KEYS = {"load": None, "value": None, "steps": None, "vin_steps": None, "duration": "s", "start": None,
                 "plant_scale": None, "description": None, "v_C_stuck": "s", "accept": None,
                 "v_C_stuck_value": "V", "L_saturation": None, "plant_ramp": None}
ACCEPTANCE = ("regulate", "protect")

MODELS = ("pwm", "switched")
ESTIMATOR_CURRENTS = ("diode_average", "inductor")

# Margins used when the spec leaves the envelope out (stated in docs/spec.md).
ENVELOPE_V_IN_MARGIN = 0.2      # V_in nominal +-20 %
ENVELOPE_R_DECADE = 10.0        # R_load from R/10 to 10 R
ENVELOPE_V_C_FACTOR = 2.0       # v_C from 0 to 2 V_o_ref (start-up and overshoot)
ENVELOPE_I_L_FACTOR = 2.0       # i_L up to 2x the worst-case average current plus one period's rise


def _check_keys(data: dict, schema: dict, where: str) -> None:
    for key in data:
        if key not in schema:
            close = difflib.get_close_matches(str(key), list(schema), n=1, cutoff=0.5)
            fix = f"did you mean '{close[0]}'?" if close else f"allowed keys: {', '.join(schema)}"
            raise SpecError(f"{where}{key}", "unknown key", fix)


def _section(data: dict, key: str, where: str, required: bool = True) -> dict:
    if key not in data:
        if required:
            raise SpecError(f"{where}{key}", "missing section", f"add a '{key}:' mapping (see spec/pmlkboostevm.yaml)")
        return {}
    value = data[key]
    if not isinstance(value, dict):
        raise SpecError(f"{where}{key}", f"expected a mapping, got {type(value).__name__}",
                        f"write '{key}:' followed by indented 'field: value' lines")
    _check_keys(value, SCHEMA_AT[where + key], f"{where}{key}.")
    return value


def _walk(schema: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in schema.items():
        if isinstance(v, dict):
            out[prefix + k] = v
            out.update(_walk(v, prefix + k + "."))
    return out


SCHEMA_AT = _walk(SCHEMA)


def _quantity(section: dict, key: str, unit: str, where: str, default: float | None = None) -> float:
    if key not in section:
        if default is not None:
            return default
        raise SpecError(f"{where}{key}", "missing field", f"add '{key}: <value> {unit}'".rstrip())
    value = parse_quantity(section[key], unit, f"{where}{key}")
    if not math.isfinite(value):
        raise SpecError(f"{where}{key}", f"{section[key]!r} is not a finite number", "write a finite value")
    return value


def _flag(section: dict, key: str, where: str, default: bool) -> bool:
    value = section.get(key, default)
    if not isinstance(value, bool):
        raise SpecError(f"{where}{key}", f"expected true or false, got {value!r}", f"write '{key}: true' or '{key}: false'")
    return value


MAX_COUNT = 10_000_000      # a count above this (samples, epochs, periods) is a typo, and would run for days


def _whole(section: dict, key: str, where: str, default: int, lo: int = 1, hi: int = MAX_COUNT) -> int:
    """A whole-number field in [lo, hi] (a count: samples, epochs, periods)."""
    v = _quantity(section, key, "", where, default=default)
    if v != int(v) or v < lo:
        raise SpecError(where + key, f"expected a whole number >= {lo}, got {v:g}", f"give '{key}: {int(default)}'")
    if v > hi:
        raise SpecError(where + key, f"{v:g} is more than the {hi:,} this field takes", f"give '{key}: {int(default)}'")
    return int(v)


def _widths(section: dict, where: str, default: list[int]) -> tuple[int, ...]:
    """``hidden``: a network's hidden-layer widths, 1 to 256 each."""
    hidden = section.get("hidden", default)
    if not isinstance(hidden, list) or not hidden or not all(isinstance(h, int) and 1 <= h <= 256 for h in hidden):
        raise SpecError(where + "hidden", f"expected a list of layer widths, got {hidden!r}",
                        f"write e.g. 'hidden: {default}'")
    return tuple(hidden)


def _positive(value: float, field: str, unit: str) -> float:
    if value <= 0:
        raise SpecError(field, f"must be positive, got {value:g}", f"give a positive value in {unit}")
    return value


def _interval(section: dict, key: str, unit: str, where: str) -> Interval:
    field = f"{where}{key}"
    value = section[key]
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise SpecError(field, f"expected [low, high], got {value!r}", f"write '{key}: [low, high]' in {unit}")
    lo, hi = (parse_quantity(v, unit, field) for v in value)
    if not lo < hi:
        raise SpecError(field, f"low {lo:g} is not below high {hi:g}", "write [low, high] with low < high")
    return (lo, hi)


def _ceil2(x: float) -> float:
    """x rounded up to two significant digits (whole amperes made a 0.1 W design's current
    envelope, limit and trip 1 A against its 21 mA of input current)."""
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return float(f"{math.ceil(x / step - 1e-9) * step:.12g}")


def derived_envelope(conv: Converter, T_s: float,
                     power: tuple[float, float] = (1 / ENVELOPE_R_DECADE, ENVELOPE_R_DECADE),
                     derived: bool = True) -> Envelope:
    """The envelope a spec gets when it states none: nominal design with the margins above;
    ``power``: the loads' range per unit of the rated power (a decade either side when the
    spec states none; `pecgen new` writes 5 % to 125 %). i_L reaches twice the input current
    at the heaviest load and the lowest V_in, plus one period's rise."""
    v_in = (conv.V_in * (1 - ENVELOPE_V_IN_MARGIN), conv.V_in * (1 + ENVELOPE_V_IN_MARGIN))
    r = (conv.R_load / power[1], conv.R_load / power[0])
    i_avg_max = conv.V_o_ref ** 2 / (r[0] * v_in[0])
    i_max = _ceil2(ENVELOPE_I_L_FACTOR * i_avg_max + v_in[1] * T_s / conv.L)
    return Envelope(V_in=v_in, i_L=(-0.1 * i_max, float(i_max)), v_C=(0.0, ENVELOPE_V_C_FACTOR * conv.V_o_ref),
                    R_load=r, derived=derived)


def load_spec(path: str | Path) -> Spec:
    path = Path(path)
    if not path.exists():
        raise SpecError(str(path), "spec file not found", "give the path of a spec YAML, e.g. spec/pmlkboostevm.yaml")
    if not path.is_file():
        raise SpecError(str(path), "is a folder, not a spec file", "give the path of a spec YAML, e.g. spec/pmlkboostevm.yaml")
    raw = path.read_bytes()
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError(str(path), "is not a text file (not UTF-8): a spec is YAML text",
                        "give the path of a spec YAML, e.g. spec/pmlkboostevm.yaml") from None
    try:
        data = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "file"
        raise SpecError(f"{path.name} ({where})", "not valid YAML", "fix the indentation or quoting there") from None
    return parse_spec(data, default_name=path.stem, source=raw, spec_dir=str(path.parent))


def parse_spec(data: object, default_name: str = "spec", source: bytes = b"", spec_dir: str = ".") -> Spec:
    """Validate a parsed YAML document into a :class:`Spec`, section by section."""
    if not isinstance(data, dict):
        raise SpecError("spec", "the top level must be a mapping", "start the file with 'name:', 'converter:', ...")
    _check_keys(data, SCHEMA, "")
    name = str(data.get("name", default_name))
    if not name.isidentifier():
        raise SpecError("name", f"{name!r} is not a valid C identifier", "use letters, digits and '_' only")
    conv = _converter(data)
    T_s, pwm_periods = _sampling(data)
    ctl = _section(data, "controller", "")
    duty_set = _duty_set(ctl)
    T_pwm = T_s / pwm_periods           # what the ripple and the DCM boundary depend on
    env = _envelope(data, conv, T_pwm)
    if env.V_in[1] >= conv.V_o_ref:
        field = "converter.V_in" if env.derived else "envelope.V_in"
        raise SpecError(field, f"the input reaches {env.V_in[1]:g} V, not below V_o_ref = {conv.V_o_ref:g} V: a boost "
                               "cannot regulate an input at or above its output",
                        "keep the highest input below V_o_ref (a derived envelope spans V_in +-20 %), or raise V_o_ref")
    target = _target(data)
    if not duty_set:
        # k switching periods per decision: a duty the ePWM rounds moves i_L k times its error,
        # so the derived duties lie on its ticks
        ticks = round(target.pwm_clock_hz * T_pwm) if pwm_periods > 1 else None
        if ticks is not None and ticks < 2:
            raise SpecError("sampling.f_sw", f"{1 / T_pwm:g} Hz leaves {ticks} ticks of the ePWM's "
                            f"{target.pwm_clock_hz / 1e6:g} MHz clock in a switching period",
                            "give a switching frequency of at most a tenth of target.pwm_clock")
        duty_set = _derived_duty_set(ctl, conv, env, T_pwm, ticks)
    plant = _plant(data, env, conv, target)
    return Spec(name=name, description=str(data.get("description", "")), converter=conv, T_s=T_s,
                controller=_controller(ctl, duty_set, env, conv, T_s, pwm_periods), envelope=env, target=target,
                source_sha256=hashlib.sha256(source).hexdigest(),
                plant=plant, baseline_pi=_baseline_pi(data), metrics=_metrics(data),
                scenarios=_scenarios(data, conv), pinn=_pinn(data, name, spec_dir), ratings=_ratings(data, conv, env, T_s),
                update_every=_update_every(data), health=_health(data, conv), pwm_periods=pwm_periods,
                tolerances=_tolerances(data, conv, plant, env))


def _tolerances(data: dict, conv: Converter, plant: PlantSpec, env: Envelope) -> Tolerances:
    """``tolerances:`` (optional; codegen.spec.tolerances): the board's spread, for `pecgen sweep`."""
    nominal = {"L": conv.L, "C": conv.C, "R_C": conv.R_C, "R_L": conv.R_L, "V_in": conv.V_in,
               "R_on": plant.R_on, "V_F": plant.V_F, "R_D": plant.R_D, "load": 1.0,
               **{f"gain_{ch}": 1.0 for ch in SENSOR_CHANNELS}, **{f"offset_{ch}": 0.0 for ch in SENSOR_CHANNELS}}
    return parse_tolerances(data, nominal, {ch: plant.sensors.lsb(ch) for ch in SENSOR_CHANNELS}, env.V_in)


MAX_UPDATE_EVERY = 1000
MAX_SCENARIO_S = 10.0       # s: 6 million periods at 600 kHz, about 5 minutes per controller in SIL


def _update_every(data: dict) -> int:
    """``rates.update_every`` (DESIGN §8): the load estimate, d_ss and the model coefficients
    are computed by ``<spec>_update()`` every N periods; 1 keeps today's single-rate step."""
    r = _section(data, "rates", "", required=False)
    v = _quantity(r, "update_every", "", "rates.", default=1)
    if v != int(v) or not 1 <= v <= MAX_UPDATE_EVERY:
        raise SpecError("rates.update_every", f"expected a whole number of periods in [1, {MAX_UPDATE_EVERY}], got {v:g}",
                        "give e.g. 'update_every: 10' (1: single rate)")
    return int(v)


def _converter(data: dict) -> Converter:
    c = _section(data, "converter", "")
    w = "converter."
    conv = Converter(
        V_in=_positive(_quantity(c, "V_in", "V", w), w + "V_in", "V"),
        V_o_ref=_positive(_quantity(c, "V_o_ref", "V", w), w + "V_o_ref", "V"),
        L=_positive(_quantity(c, "L", "H", w), w + "L", "H"),
        C=_positive(_quantity(c, "C", "F", w), w + "C", "F"),
        R_load=_positive(_quantity(c, "R_load", "ohm", w), w + "R_load", "ohm"),
        R_L=_quantity(c, "R_L", "ohm", w, default=0.0),
        R_C=_quantity(c, "R_C", "ohm", w, default=0.0),
    )
    for key in ("R_L", "R_C"):
        if getattr(conv, key) < 0:
            raise SpecError(w + key, "must not be negative", "give a parasitic resistance >= 0 ohm")
    if conv.V_o_ref <= conv.V_in:
        raise SpecError(w + "V_o_ref", f"{conv.V_o_ref:g} V is not above V_in = {conv.V_in:g} V; a boost converter only steps up",
                        "set V_o_ref above V_in")
    return conv


MAX_PWM_PERIODS = 64     # sampling.pwm_periods: the control time base's TBPRD stays within 16 bits at 1 MHz


def _sampling(data: dict) -> tuple[float, int]:
    """(T_s, pwm_periods): the control period and the switching periods in it. One of f_s, T_s
    (the control period) or f_sw (the switching frequency); ``pwm_periods: k`` runs the PWM k
    times faster than the control (f_sw = k f_s), for a switching frequency the step cannot
    follow period by period (docs/timing.md)."""
    s = _section(data, "sampling", "")
    given = [k for k in ("f_s", "T_s", "f_sw") if k in s]
    if len(given) != 1:
        raise SpecError("sampling", "give exactly one of f_s, T_s and f_sw", "write e.g. 'f_s: 600 kHz'")
    k = s.get("pwm_periods", 1)
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_PWM_PERIODS:
        raise SpecError("sampling.pwm_periods", f"{k!r} is not a whole number of PWM periods from 1 to {MAX_PWM_PERIODS}",
                        "give how many switching periods one control period holds, e.g. 'pwm_periods: 15'")
    if "f_sw" in s:
        return k / _positive(_quantity(s, "f_sw", "Hz", "sampling."), "sampling.f_sw", "Hz"), k
    if "f_s" in s:
        return 1.0 / _positive(_quantity(s, "f_s", "Hz", "sampling."), "sampling.f_s", "Hz"), k
    return _positive(_quantity(s, "T_s", "s", "sampling."), "sampling.T_s", "s"), k


def _duty_set(ctl: dict) -> tuple[float, ...]:
    ctl_ = "controller."
    model = ctl.get("model", "pwm")
    if model not in MODELS:
        raise SpecError(ctl_ + "model", f"unknown prediction model {model!r}", f"use one of: {', '.join(MODELS)}")
    if "duty_set" not in ctl:
        return ()                                      # derived once the envelope is known
    if "M" in ctl:
        raise SpecError(ctl_ + "M", "given with duty_set", "give duty_set, or M to derive the duty set, not both")
    duties = ctl["duty_set"]
    if not isinstance(duties, (list, tuple)) or len(duties) == 0:
        raise SpecError(ctl_ + "duty_set", "the duty set D is empty", "list at least one duty in [0, 1]")
    duty_set = tuple(parse_quantity(d, "", f"{ctl_}duty_set[{i}]") for i, d in enumerate(duties))
    for i, d in enumerate(duty_set):
        if not 0.0 <= d <= 1.0:
            raise SpecError(f"{ctl_}duty_set[{i}]", f"duty {d:g} is outside [0, 1]", "give duties between 0 and 1")
    if len(set(duty_set)) != len(duty_set):
        raise SpecError(ctl_ + "duty_set", "contains repeated duties", "list each duty once")
    return duty_set


def _derived_duty_set(ctl: dict, conv: Converter, env: Envelope, T_pwm: float,
                      ticks: int | None = None) -> tuple[float, ...]:
    """``duty_set`` omitted: M duties (``controller.M``, default 10) over the range the
    envelope needs, from the lightest load's duty to above the heaviest load's d_ss; with
    ``ticks`` (the PWM period's), on whole ticks (:func:`codegen.spec.formulas.tick_duty_set`)."""
    M = int(_quantity(ctl, "M", "", "controller.", default=10))
    if not 1 <= M <= 1024:
        raise SpecError("controller.M", f"M = {M} duties is outside 1..1024", "give M between 1 and 1024, e.g. 10")
    d_lo, d_hi = design.required_duty_range(env.V_in, conv.V_o_ref, env.R_load, conv.L, T_pwm, conv.R_L, conv.R_C)
    if ticks is not None:
        duties = design.tick_duty_set(d_lo, d_hi, M, ticks)
        if duties[-1] > 1 - 1 / ticks:
            raise SpecError("controller.M", f"{M} duties a tick or more apart do not fit below 100 % on the "
                            f"{ticks}-tick PWM period", f"give M of at most {max(1, ticks // 2)}, or a lower f_sw")
        return duties
    return design.derived_duty_set(d_lo, d_hi, M)


SOLVERS = ("enumerate", "structured")
PATTERNS = {"both": (0, 1), "on_first": (1,)}


def _patterns(ctl: dict) -> tuple[int, ...]:
    """``controller.patterns``: 'both' (the paper's 2M candidates: a period starts with the
    switch on, u = 1, or off, u = 0) or 'on_first' (trailing-edge PWM only, the ePWM's
    set-at-zero, clear-at-CMPA: M candidates, about half the step's cycles)."""
    value = ctl.get("patterns", "both")
    if not isinstance(value, str) or value not in PATTERNS:
        raise SpecError("controller.patterns", f"unknown value {value!r}", f"use one of: {', '.join(PATTERNS)}")
    return PATTERNS[value]


def _solver(ctl: dict, duty_set: tuple[float, ...], pwm_periods: int = 1) -> dict:
    """``controller.solver``: 'structured' locates each u's minimiser on D by a bisection on
    the slope of a first-order model of the cost and evaluates ``solver_window`` duties
    around it (DESIGN §3, issue 9; an even window is placed by one more test of the slope, at
    the located duty: K = 2 is that duty and the neighbour the cost still falls to);
    'enumerate' evaluates all 2M candidates. Structured needs
    the pwm model, the delay compensation, and an ascending D, uniform to 1 % of its step (the
    bisection computes d_j = d_0 + j Delta; the candidates read D itself), with more duties
    than the window.
    Left out, the solver is 'structured' where the spec allows it, else 'enumerate'."""
    ctl_ = "controller."
    K = _quantity(ctl, "solver_window", "", ctl_, default=3)
    if K != int(K) or not 1 <= K <= 64:
        raise SpecError(ctl_ + "solver_window", f"{K:g} is not a whole number of duties in 1..64",
                        "give the window as a count, e.g. solver_window: 3")
    K = int(K)
    M = len(duty_set)
    step = (duty_set[-1] - duty_set[0]) / (M - 1) if M > 1 else 0.0
    problems = []
    if pwm_periods > 1 and ctl.get("patterns", "both") != "on_first":
        # the off-first locator's slopes are those of one switching period's first-order model
        problems.append(("controller.patterns", f"'structured' with sampling.pwm_periods = {pwm_periods} locates "
                         "on-first periods only", "use patterns: on_first, or solver: enumerate"))
    elif ctl.get("model", "pwm") != "pwm":
        problems.append(("controller.solver", "'structured' needs the pwm model (in 'switched' d enters only lambda_d)",
                         "use solver: enumerate, or model: pwm"))
    elif not _flag(ctl, "delay_compensation", ctl_, default=True):
        # measured: from the raw sample the locator missed 40 of 13,217 decisions by more than 0.1 %
        problems.append(("controller.solver", "'structured' needs the delay compensation (its locator is verified "
                         "from the predicted start of the period it decides)",
                         "use solver: enumerate, or delay_compensation: true"))
    elif M < 2 or step <= 0 or any(abs(dv - (duty_set[0] + j * step)) > 0.01 * step for j, dv in enumerate(duty_set)):
        problems.append((ctl_ + "duty_set", "'structured' needs a uniform, ascending duty set",
                         "list equally spaced duties in ascending order, derive them with controller.M, "
                         "or use solver: enumerate"))
    elif K >= M:
        problems.append((ctl_ + "solver_window", f"a window of {K} duties covers all {M} duties",
                         "use solver: enumerate for this M, or a smaller solver_window"))
    if "solver" not in ctl:
        return {"solver": "enumerate" if problems else "structured", "solver_window": K}
    solver = ctl["solver"]
    if solver not in SOLVERS:
        raise SpecError(ctl_ + "solver", f"unknown solver {solver!r}", f"use one of: {', '.join(SOLVERS)}")
    if solver == "structured" and problems:
        raise SpecError(*problems[0])
    return {"solver": solver, "solver_window": K}


def _loop_gains(vl: dict, vl_: str, conv: Converter, T_s: float) -> tuple[float, float]:
    """The outer voltage loop's k_p, k_i: given, or derived from crossover and phase margin
    (default f_s / 150 and 60 deg) for the design's C and nominal duty (codegen.spec.formulas)."""
    given = [k for k in ("k_p", "k_i") if k in vl]
    shaped = [k for k in ("crossover", "phase_margin") if k in vl]
    if given and shaped:
        raise SpecError(vl_ + given[0], f"given with {shaped[0]}",
                        "give crossover and phase_margin (gains derived), or k_p and k_i (absolute), not both")
    if given:
        return _quantity(vl, "k_p", "A/V", vl_, default=0.0), _quantity(vl, "k_i", "A/(V*s)", vl_, default=0.0)
    f_c = _positive(_quantity(vl, "crossover", "Hz", vl_, default=1.0 / (150 * T_s)), vl_ + "crossover", "Hz")
    pm = _quantity(vl, "phase_margin", "deg", vl_, default=60.0)
    if not 0 < pm < 90:
        raise SpecError(vl_ + "phase_margin", f"{pm:g} deg is outside (0, 90)", "give e.g. 60 deg")
    if f_c >= 0.5 / T_s / 10:
        raise SpecError(vl_ + "crossover", f"{f_c:g} Hz is not well below the sampling rate", "keep it below f_s / 20")
    return design.outer_loop_gains(f_c, pm, conv.C, 1 - conv.V_in / conv.V_o_ref)


def _fine_band(vl: dict, vl_: str, conv: Converter, gains: tuple[float, float]) -> dict:
    """``voltage_loop.fine_band`` and ``fine_crossover``: inside +-fine_band of V_o,ref the outer
    loop is the PI of the fine crossover (same phase margin), outside it the main PI's slope,
    continuous at the band's edge (docs/simulation.md): a v_C sample's LSB steps then move
    i_L,ref by the slow loop's gain, a transient by the fast one's."""
    given = [k for k in ("fine_band", "fine_crossover") if k in vl]
    if not given:
        return {}
    if len(given) == 1:
        missing = "fine_crossover" if given[0] == "fine_band" else "fine_band"
        raise SpecError(vl_ + given[0], f"given without {missing}", "give both fine_band (V) and fine_crossover (Hz)")
    if "crossover" not in vl:
        raise SpecError(vl_ + "fine_band", "needs the loop given by crossover and phase_margin",
                        "give crossover and phase_margin, not absolute k_p/k_i, with a fine band")
    band = _positive(_quantity(vl, "fine_band", "V", vl_), vl_ + "fine_band", "V")
    f_fine = _positive(_quantity(vl, "fine_crossover", "Hz", vl_), vl_ + "fine_crossover", "Hz")
    f_c = _quantity(vl, "crossover", "Hz", vl_)
    if f_fine >= f_c:
        raise SpecError(vl_ + "fine_crossover", f"{f_fine:g} Hz is not below the crossover, {f_c:g} Hz",
                        "give a fine crossover below voltage_loop.crossover (e.g. a quarter of it)")
    if band >= 0.5 * conv.V_o_ref:
        raise SpecError(vl_ + "fine_band", f"{band:g} V is not small against V_o,ref = {conv.V_o_ref:g} V",
                        "give a band of a few ADC LSBs, e.g. 30 mV")
    pm = _quantity(vl, "phase_margin", "deg", vl_, default=60.0)
    k_p_f, k_i_f = design.outer_loop_gains(f_fine, pm, conv.C, 1 - conv.V_in / conv.V_o_ref)
    return {"fine_band": band, "k_p_fine": k_p_f, "k_i_fine": k_i_f}


def _controller(ctl: dict, duty_set: tuple[float, ...], env: Envelope, conv: Converter, T_s: float,
                pwm_periods: int = 1) -> Controller:
    ctl_ = "controller."
    wt = _section(ctl, "weights", ctl_)
    wt_ = ctl_ + "weights."
    weights = {k: _quantity(wt, k, u, wt_, default=0.0 if k in ("lambda_dd", "lambda_di") else None)
               for k, u in SCHEMA["controller"]["weights"].items()}
    for k, v in weights.items():
        if v < 0:
            raise SpecError(wt_ + k, "a cost weight must not be negative", "give a weight >= 0")
    est = _section(ctl, "load_estimator", ctl_, required=False)
    est_ = ctl_ + "load_estimator."
    beta = _quantity(est, "beta", "", est_, default=0.05)
    if not 0.0 < beta <= 1.0:
        raise SpecError(est_ + "beta", f"beta = {beta:g} is outside (0, 1]", "choose 0 < beta <= 1 (1: no filtering)")
    dv_max = _positive(_quantity(est, "dv_max", "V", est_, default=0.5), est_ + "dv_max", "V")
    current = est.get("current", "diode_average")
    if current not in ESTIMATOR_CURRENTS:
        raise SpecError(est_ + "current", f"unknown value {current!r}", f"use one of: {', '.join(ESTIMATOR_CURRENTS)}")
    vl = _section(ctl, "voltage_loop", ctl_, required=False)
    vl_ = ctl_ + "voltage_loop."
    d_min = _quantity(ctl, "d_min", "", ctl_, default=min(duty_set))
    d_max = _quantity(ctl, "d_max", "", ctl_, default=max(duty_set))
    if not 0.0 <= d_min <= d_max <= 1.0:
        raise SpecError(ctl_ + "d_min", f"need 0 <= d_min <= d_max <= 1, got {d_min:g}, {d_max:g}", "fix d_min/d_max")
    gains = _loop_gains(vl, vl_, conv, T_s)
    fine = _fine_band(vl, vl_, conv, gains)
    current_term = ctl.get("current_term", "average")
    if current_term not in ("average", "sample"):
        raise SpecError(ctl_ + "current_term", f"unknown value {current_term!r}", "use 'average' or 'sample'")
    controller = Controller(
        model=ctl.get("model", "pwm"), current_term=current_term, duty_set=duty_set,
        delay_compensation=_flag(ctl, "delay_compensation", ctl_, default=True), **weights, beta=beta,
        estimator_current=current, dv_max=dv_max,
        k_p=gains[0], k_i=gains[1],
        integrator_limit=_quantity(vl, "integrator_limit", "A", vl_, default=0.25 * env.i_L[1]),
        i_ref_max=_quantity(vl, "i_ref_max", "A", vl_, default=0.8 * env.i_L[1]),
        d_min=d_min, d_max=d_max, **_solver(ctl, duty_set, pwm_periods), patterns=_patterns(ctl),
        esr_compensation=_flag(ctl, "esr_compensation", ctl_, default=False),
        model_diode=_flag(ctl, "model_diode", ctl_, default=False),
        observer_gain=_observer_gain(ctl, ctl_), **fine,
    )
    if controller.esr_compensation and not 0 < min(duty_set) <= max(duty_set) < 1:
        raise SpecError(ctl_ + "esr_compensation", "needs every duty of D strictly between 0 and 1 (a period's "
                        "last interval is then the pattern's: off for on-first, on for off-first)",
                        "drop 0 and 1 from controller.duty_set, or set esr_compensation: false")
    if controller.observer_gain < 1.0 and not controller.delay_compensation:
        raise SpecError(ctl_ + "observer_gain", "the observer's prior is the delay compensation's prediction",
                        "set delay_compensation: true, or observer_gain: 1")
    if controller.i_ref_max > env.i_L[1]:
        raise SpecError(vl_ + "i_ref_max", f"{controller.i_ref_max:g} A exceeds the envelope's i_L high {env.i_L[1]:g} A",
                        "lower i_ref_max or widen envelope.i_L")
    return controller


def _observer_gain(ctl: dict, ctl_: str) -> float:
    """controller.observer_gain K: the v_C the outer loop and the prediction start from is
    the last step's prediction of this sample plus K times the sample's difference from it."""
    k = _quantity(ctl, "observer_gain", "", ctl_, default=1.0)
    if not 0.0 < k <= 1.0:
        raise SpecError(ctl_ + "observer_gain", f"{k:g} is outside (0, 1]",
                        "give e.g. 0.25 (1: the sample as it is, no observer)")
    return k


def _envelope(data: dict, conv: Converter, T_pwm: float) -> Envelope:
    if "envelope" not in data:
        return derived_envelope(conv, T_pwm)
    e = _section(data, "envelope", "")
    missing = [k for k in SCHEMA["envelope"] if k not in e]
    if missing:
        raise SpecError("envelope." + missing[0], "missing field",
                        "give all of V_in, i_L, v_C, R_load, or leave 'envelope' out to derive it")
    env = Envelope(**{k: _interval(e, k, u, "envelope.") for k, u in SCHEMA["envelope"].items()}, derived=False)
    nominal = {"V_in": conv.V_in, "v_C": conv.V_o_ref, "R_load": conv.R_load}
    for k, v in nominal.items():
        lo, hi = getattr(env, k)
        if not lo <= v <= hi:
            raise SpecError(f"envelope.{k}", f"[{lo:g}, {hi:g}] excludes the nominal value {v:g}",
                            "widen the interval to include the nominal operating point")
    if env.R_load[0] <= 0:
        raise SpecError("envelope.R_load", "the load interval must be positive", "give R_load: [low, high] with low > 0")
    if env.V_in[0] <= 0:
        raise SpecError("envelope.V_in", "the input-voltage interval must be positive", "give V_in: [low, high] with low > 0")
    return env


def _target(data: dict) -> Target:
    """``target:`` the chip the firmware runs on, a build setting: its clocks default to the
    registry's (codegen.targets)."""
    t = _section(data, "target", "")
    tname = t.get("name", targets.DEFAULT)
    if not isinstance(tname, str) or tname not in targets.deployable():
        raise SpecError("target.name", f"unknown target {tname!r}", f"use one of: {', '.join(targets.deployable())}")
    device = targets.get(tname)
    return Target(
        name=tname, chip=str(t.get("chip", device.chip)),
        clock_hz=_positive(_quantity(t, "clock", "Hz", "target.", default=device.clock_hz), "target.clock", "Hz"),
        pwm_clock_hz=_positive(_quantity(t, "pwm_clock", "Hz", "target.", default=device.pwm_clock_hz),
                               "target.pwm_clock", "Hz"),
        unroll=_flag(t, "unroll", "target.", default=False),
    )


def _factor_range(section: dict, key: str, where: str, default: Interval) -> Interval:
    if key not in section:
        return default
    lo, hi = _interval(section, key, "", where)
    if lo <= 0:
        raise SpecError(where + key, "drift factors must be positive", "give [low, high] with 0 < low < high")
    return (lo, hi)


def _pinn(data: dict, name: str, spec_dir: str) -> PinnSpec:
    p = _section(data, "pinn", "", required=False)
    w = "pinn."
    hidden = _widths(p, w, [32, 32])

    def integer(key, default, lo=1):
        return _whole(p, key, w, default, lo)
    out = PinnSpec(
        enabled=_flag(p, "enabled", w, default=False), model=str(p.get("model", f"{name}.pinn.onnx")),
        hidden=hidden, samples=integer("samples", 3000, 10), seed=_whole(p, "seed", w, 0, 0, 2 ** 32 - 1),
        max_epochs=integer("max_epochs", 5000), batch_size=integer("batch_size", 64), patience=integer("patience", 200),
        learning_rate=_positive(_quantity(p, "learning_rate", "", w, default=2e-3), w + "learning_rate", ""),
        w_d=_quantity(p, "w_d", "", w, default=1.0), w_f=_quantity(p, "w_f", "", w, default=0.1),
        w_u=_quantity(p, "w_u", "", w, default=0.1),
        synthetic_backward=_flag(p, "synthetic_backward", w, default=True),
        update_every=integer("update_every", 100),
        L_range=_factor_range(p, "L_range", w, (0.8, 1.2)), C_range=_factor_range(p, "C_range", w, (0.7, 1.1)),
        R_L_range=_factor_range(p, "R_L_range", w, (0.5, 2.0)), R_C_range=_factor_range(p, "R_C_range", w, (0.5, 2.0)),
        V_in_range=_interval(p, "V_in_range", "V", w) if "V_in_range" in p else (10.0, 14.0),
        R_range=_interval(p, "R_range", "ohm", w) if "R_range" in p else (12.0, 500.0),
        I_cc_range=_interval(p, "I_cc_range", "A", w) if "I_cc_range" in p else (0.05, 2.0),
        cc_fraction=_quantity(p, "cc_fraction", "", w, default=0.3), spec_dir=spec_dir,
        identifier=_identifier(p, name) if "identifier" in p else None,
    )
    for k in ("w_d", "w_f", "w_u"):
        if getattr(out, k) < 0:
            raise SpecError(w + k, "a loss weight must not be negative", "give a weight >= 0")
    if not 0 <= out.cc_fraction <= 1:
        raise SpecError(w + "cc_fraction", "must lie in [0, 1]", "give the share of constant-current loads")
    return out


def _identifier(p: dict, name: str) -> IdentifierSpec:
    d = _section(p, "identifier", "pinn.")
    w = "pinn.identifier."

    def integer(key, default, lo=1):
        return _whole(d, key, w, default, lo)
    spp = integer("samples_per_period", 4)
    if spp != 4:
        raise SpecError(w + "samples_per_period", f"{spp} samples per period is not supported",
                        "give 4 (start, mid-on, turn-off, mid-off): one per period carries nothing about any "
                        "parameter (pecgen identifiability)")
    physics = d.get("physics", "plant")
    if physics not in ("plant", "model"):
        raise SpecError(w + "physics", f"unknown physics {physics!r}",
                        "use 'plant' (sim/'s losses and tick grid) or 'model' (the controller's circuit)")
    hidden = _widths(d, w, [64, 64])
    return IdentifierSpec(enabled=_flag(d, "enabled", w, default=True),
                          model=str(d.get("model", f"{name}.identifier.onnx")), samples_per_period=spp,
                          window_periods=integer("window_periods", 256, 16), physics=physics, hidden=hidden,
                          epochs=integer("epochs", 500), windows=integer("windows", 40000, 400),
                          seed=_whole(d, "seed", w, 0, 0, 2 ** 32 - 1), every=integer("every", 1))


def _drift_factor(raw, field: str) -> float:
    """A plant drift factor against the nominal value: a positive number (0.8: 80 %)."""
    f = parse_quantity(raw, "", field)       # finite, or a SpecError
    if not f > 0:
        raise SpecError(field, f"{raw!r} is not a drift factor", "give a positive factor against the nominal value, e.g. 0.8")
    return f


def _plant_ramp(raw, field: str, scale: dict) -> tuple[tuple[str, tuple[tuple[float, float], ...]], ...]:
    """``plant_ramp: {C: [[2 ms, 1.0], [22 ms, 0.6]], ...}``: drift factors against time."""
    fix = "write e.g. {C: [[2 ms, 1.0], [22 ms, 0.6]], R_C: [[2 ms, 1.0], [22 ms, 3.0]]}: factors against time"
    if raw is None:
        return ()
    if not isinstance(raw, dict) or not raw or any(k not in ("L", "C", "R_L", "R_C") for k in raw):
        raise SpecError(field, f"bad plant_ramp {raw!r}", fix + ", for L, C, R_L or R_C")
    out = []
    for name, points in raw.items():
        w = f"{field}.{name}"
        if name in scale:
            raise SpecError(w, "given both in plant_scale and in plant_ramp", f"remove {name} from plant_scale")
        if not isinstance(points, list) or not points or not all(isinstance(x, (list, tuple)) and len(x) == 2
                                                                 for x in points):
            raise SpecError(w, f"expected a list of [time, factor] pairs, got {points!r}", fix)
        pts = tuple((parse_quantity(t, "s", w), _drift_factor(f, w)) for t, f in points)
        if any(b[0] <= a[0] for a, b in zip(pts, pts[1:])):
            raise SpecError(w, "the times must increase", fix)
        out.append((str(name), pts))
    return tuple(sorted(out))


def _saturation_table(raw, field: str, conv: Converter) -> tuple[tuple[float, float], ...]:
    """A saturating inductor: [[i_L, L], ...], the incremental inductance against the current (a
    powder core's "L against DC bias" curve), linear between the points and held beyond them."""
    fix = "write e.g. [[0 A, 10 uH], [8 A, 8.5 uH], [16 A, 6 uH]]: L falling with the current"
    if not isinstance(raw, list) or len(raw) < 2 or not all(isinstance(x, (list, tuple)) and len(x) == 2 for x in raw):
        raise SpecError(field, f"expected a list of at least two [current, inductance] pairs, got {raw!r}", fix)
    table = tuple((parse_quantity(i, "A", field), parse_quantity(L, "H", field)) for i, L in raw)
    if table[0][0] < 0 or any(b[0] <= a[0] for a, b in zip(table, table[1:])):
        raise SpecError(field, "the currents must start at 0 A or above and increase", fix)
    for _, L in table:
        if not 0 < L <= 10 * conv.L:
            raise SpecError(field, f"L = {L:g} H is not of the order of converter.L = {conv.L:g} H",
                            "give each inductance with its unit, e.g. 8.5 uH")
    if any(b[1] > a[1] for a, b in zip(table, table[1:])):
        raise SpecError(field, "L rises with the current: a core's incremental inductance falls as it saturates", fix)
    return table


def _plant(data: dict, env: Envelope, conv: Converter, target: Target) -> PlantSpec:
    p = _section(data, "plant", "", required=False)
    w = "plant."
    rect = p.get("rectifier", "diode")
    if rect not in ("diode", "synchronous"):
        raise SpecError(w + "rectifier", f"unknown rectifier {rect!r}", "use 'diode' or 'synchronous'")
    a = _section(p, "adc", w, required=False) if "adc" in p else {}
    aw = w + "adc."
    bits = int(_quantity(a, "bits", "", aw, default=12))
    if not 4 <= bits <= 24:
        raise SpecError(aw + "bits", f"{bits} bits is not a plausible ADC", "give 4 to 24 bits (F28379D: 12 or 16)")
    sensors = _sensors(data, bits, target.device.adc) if "sensors" in data else None
    if sensors is not None:
        for key in ("i_L_range", "v_C_range", "v_in_range"):
            if key in a:
                raise SpecError(aw + key, "the sensors section sets the ADC's full scales",
                                f"remove {aw}{key} (sensors.{key[:-6]}: gain and offset give the range)")
        ranges = {ch: sensors.full_scale(ch) for ch in SENSOR_CHANNELS}
    else:
        # default full scales: the envelope with 25 % headroom (a sensor front end sized for the design)
        ranges = {"i_L": _interval(a, "i_L_range", "A", aw) if "i_L_range" in a else (min(0.0, 1.25 * env.i_L[0]),
                                                                                     1.25 * env.i_L[1]),
                  "v_C": _interval(a, "v_C_range", "V", aw) if "v_C_range" in a else (0.0, 1.25 * env.v_C[1]),
                  "v_in": _interval(a, "v_in_range", "V", aw) if "v_in_range" in a else (0.0, 1.25 * env.V_in[1])}
        sensors = _derived_sensors(ranges, bits)
    adc = ADCSpec(
        enabled=_flag(a, "enabled", aw, default=True), bits=bits,
        i_L_range=ranges["i_L"], v_C_range=ranges["v_C"], v_in_range=ranges["v_in"],
        noise_lsb=_quantity(a, "noise_lsb", "", aw, default=0.5),
        seed=int(_quantity(a, "seed", "", aw, default=1)),
    )
    if adc.noise_lsb < 0:
        raise SpecError(aw + "noise_lsb", "noise must not be negative", "give an rms noise in LSB >= 0")
    values = {k: _quantity(p, key, u, w, default=dflt) for k, key, u, dflt in
              (("R_on", "R_on", "ohm", 0.015), ("V_F", "diode_V_F", "V", DEFAULT_DIODE_V_F), ("R_D", "diode_R_D", "ohm", 0.02),
               ("dead_time", "dead_time", "s", 0.0))}
    for k, v in values.items():
        if v < 0:
            raise SpecError(w + k, "must not be negative", "give a value >= 0 (0 switches the effect off)")
    saturation = _saturation_table(p["L_saturation"], w + "L_saturation", conv) if "L_saturation" in p else ()
    return PlantSpec(rectifier=rect, computation_delay=_flag(p, "computation_delay", w, default=True), adc=adc,
                     sensors=sensors, L_saturation=saturation, **values)


DEFAULT_DIODE_V_F = 0.45       # V: plant.diode_V_F where the spec does not give it (a Schottky at a few A)

SENSOR_CHANNELS = ("i_L", "v_C", "v_in")
SENSOR_UNITS = {"i_L": "V/A", "v_C": "", "v_in": ""}
ADC_REFERENCE = 3.0             # V: VREFHI of the LaunchPad's ADCs (an external 3.0 V reference)
COMPARATOR_REFERENCE = 3.3      # V: VDDA, the CMPSS DACs' reference
DERIVED_PINS = {"i_L": "A2", "v_C": "B2", "v_in": "C2"}    # CMPSS1, CMPSS3 and CMPSS6 positive inputs
DEFAULT_SOURCE_IMPEDANCE = 100.0


def _sensors(data: dict, bits: int, adc: targets.Adc | None) -> Sensors:
    """``sensors:`` the ADC front ends: per channel the pin, V_pin = gain x + offset, and the
    source impedance; the full scale is [-offset/gain, (reference - offset)/gain)."""
    sec = _section(data, "sensors", "")
    if adc is None:
        raise SpecError("sensors", "the target has no ADC model for the sensors' front ends", "remove sensors: (plant.adc's ranges model the ADC)")
    w = "sensors."
    ref = _positive(_quantity(sec, "reference", "V", w, default=ADC_REFERENCE), w + "reference", "V")
    cref = _positive(_quantity(sec, "comparator_reference", "V", w, default=COMPARATOR_REFERENCE),
                     w + "comparator_reference", "V")
    out = []
    for ch in SENSOR_CHANNELS:
        if ch not in sec:
            raise SpecError(w + ch, "missing channel", "give pin, gain and offset for i_L, v_C and v_in")
        c = _section(sec, ch, w)
        cw = f"{w}{ch}."
        given = c.get("pin", "")
        if isinstance(given, list) and not 1 <= len(given) <= len(adc.modules):
            raise SpecError(cw + "pin", f"{len(given)} pins: give one, or a list of up to "
                            f"{len(adc.modules)} (one per ADC module)",
                            "write the pin, e.g. 'B2', or the pins the front end is wired to, e.g. [B2, D2]")
        pins = []
        for raw in (given if isinstance(given, list) else [given]):
            pin = str(raw)
            if pin.upper().startswith("ADCIN"):
                pin = pin[5:]
            if not adc.is_pin(pin):
                raise SpecError(cw + "pin", f"{raw!r} is not an ADC input of the {adc.chip}",
                                f"write the module and input, e.g. 'A2' for ADCINA2 ({adc.pin_help}); "
                                "a list, e.g. [B2, D2], converts the channel on each module at once")
            pins.append(pin)
        gain = _positive(_quantity(c, "gain", SENSOR_UNITS[ch], cw), cw + "gain", SENSOR_UNITS[ch] or "V/V")
        offset = _quantity(c, "offset", "V", cw, default=0.0)
        if not 0 <= offset < ref:
            raise SpecError(cw + "offset", f"{offset:g} V lies outside the ADC's 0 to {ref:g} V",
                            f"give the pin voltage at zero, 0 <= offset < {ref:g} V")
        zs = _quantity(c, "source_impedance", "ohm", cw, default=DEFAULT_SOURCE_IMPEDANCE)
        if zs < 0:
            raise SpecError(cw + "source_impedance", "must not be negative", "give the front end's output impedance")
        out.append(Sensor(channel=ch, pin=pins[0], gain=gain, offset=offset, source_impedance=zs,
                          extra_pins=tuple(pins[1:])))
    taken: dict[str, str] = {}              # ADC module -> the channel whose pin it converts
    for sen, pin in [(x, x.pin) for x in out] + [(x, p) for x in out for p in x.extra_pins]:   # extra pins last
        if pin[0] in taken:
            other = taken[pin[0]]
            raise SpecError(f"{w}{sen.channel}.pin",
                            f"{pin} shares ADC {pin[0]} with "
                            f"{'another of its pins' if other == sen.channel else other}: the two samples would "
                            "be taken one conversion (~300 ns) apart",
                            "put each pin on its own ADC module (A, B, C or D), sampled at the same instant")
        taken[pin[0]] = sen.channel
    return Sensors(reference=ref, comparator_reference=cref, bits=bits, channels=tuple(out))


def _derived_sensors(ranges: dict, bits: int) -> Sensors:
    """Front ends whose full scales are plant.adc's ranges: lsb = (hi - lo) / (2^bits - 1)."""
    out = []
    for ch in SENSOR_CHANNELS:
        lo, hi = ranges[ch]
        gain = ADC_REFERENCE * (2 ** bits - 1) / (2 ** bits * (hi - lo))
        out.append(Sensor(channel=ch, pin=DERIVED_PINS[ch], gain=gain, offset=-lo * gain,
                          source_impedance=DEFAULT_SOURCE_IMPEDANCE))
    return Sensors(reference=ADC_REFERENCE, comparator_reference=COMPARATOR_REFERENCE, bits=bits,
                   channels=tuple(out), derived=True)


def _baseline_pi(data: dict) -> BaselinePI:
    b = _section(data, "baseline_pi", "", required=False)
    fc = b.get("crossover")
    if fc != "auto":
        if isinstance(fc, str) and not any(ch.isdigit() for ch in fc):
            raise SpecError("baseline_pi.crossover", f"unknown value {fc!r}",
                            "write 'auto' (the best PI over the envelope) or a frequency, e.g. '250 Hz'")
        fc = _positive(_quantity(b, "crossover", "Hz", "baseline_pi.", default=2000.0), "baseline_pi.crossover", "Hz")
    else:
        fc = None
    pm = _quantity(b, "phase_margin", "deg", "baseline_pi.", default=60.0)
    if not 10 <= pm < 90:
        raise SpecError("baseline_pi.phase_margin", f"{pm:g} deg is outside [10, 90)", "choose e.g. 60 deg")
    return BaselinePI(fc, pm)


def _health(data: dict, conv: Converter) -> Health:
    """``health:`` (optional): the capacitor's end-of-life thresholds and the estimate's window."""
    h = _section(data, "health", "", required=False)
    w = "health."
    if "health" in data and conv.R_C == 0:
        raise SpecError("converter.R_C", "is 0 ohm (or left out), but the health: section flags the ESR against it "
                                         "(ESR/ESR_0 above health.ESR_max)",
                        "give the output capacitor's ESR from its datasheet, e.g. 'R_C: 5 mohm', or remove health:")
    c_min = _quantity(h, "C_min", "", w, default=Health.C_min)
    if not 0 < c_min < 1:
        raise SpecError(w + "C_min", f"{c_min:g} is not a fraction of the nominal C",
                        "give e.g. 0.8 (flag below 80 % of converter.C, the usual end of life)")
    esr_max = _quantity(h, "ESR_max", "", w, default=Health.ESR_max)
    if not esr_max > 1:
        raise SpecError(w + "ESR_max", f"{esr_max:g} is not above the nominal ESR",
                        "give e.g. 2 (flag above twice converter.R_C, the usual end of life)")
    n = _quantity(h, "window_periods", "", w, default=Health.window_periods)
    if n != int(n) or not 16 <= n <= 1_000_000:
        raise SpecError(w + "window_periods", f"{n:g} is not a window", "give a whole number of periods, 16 to 1000000")
    every = _quantity(h, "every", "", w, default=Health.every)
    if every != int(every) or not 1 <= every <= 1000:
        raise SpecError(w + "every", f"{every:g} is not a decimation", "give a whole number of periods, 1 to 1000")
    return Health(C_min=c_min, ESR_max=esr_max, window_periods=int(n), every=int(every))


def _metrics(data: dict) -> Metrics:
    m = _section(data, "metrics", "", required=False)
    band = _quantity(m, "settling_band_pct", "", "metrics.", default=1.0)
    if not 0 < band < 50:
        raise SpecError("metrics.settling_band_pct", f"{band:g} % is not a usable band", "give e.g. 1 (percent of V_o,ref)")
    return Metrics(band, _positive(_quantity(m, "steady_window", "s", "metrics.", default=0.5e-3),
                                   "metrics.steady_window", "s"))


def _load_value(raw, unit: str, field: str, conv: Converter | None) -> float:
    """A scenario load in ohm or A, or per unit of the rated load (``0.1 pu``: a tenth of the
    rated power, R = R_load / 0.1 or I = 0.1 V_o / R_load), so a new design gets meaningful steps."""
    if conv is not None and isinstance(raw, str) and raw.strip().endswith("pu"):
        pu = parse_quantity(raw.strip()[:-2].strip(), "", field)
        if pu <= 0:
            raise SpecError(field, f"{pu:g} pu is not a load", "give a positive per-unit load, e.g. 0.5 pu")
        return conv.R_load / pu if unit == "ohm" else pu * conv.V_o_ref / conv.R_load
    return parse_quantity(raw, unit, field)


def _steps(raw, unit: str, field: str, conv: Converter | None = None) -> tuple[tuple[float, float], ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list) or not all(isinstance(x, (list, tuple)) and len(x) == 2 for x in raw):
        raise SpecError(field, f"expected a list of [time, value] pairs, got {raw!r}", "write e.g. [[1 ms, 0.2 A]]")
    out = tuple((parse_quantity(t, "s", field), _load_value(v, unit, field, conv)) for t, v in raw)
    if any(b[0] <= a[0] for a, b in zip(out, out[1:])):
        raise SpecError(field, "step times must increase", "list the steps in time order")
    return out


def _ratings(data: dict, conv: Converter, env: Envelope, T_s: float) -> Ratings | None:
    """``ratings:`` (optional): without it the step has no software protection."""
    if "ratings" not in data:
        return None
    r = _section(data, "ratings", "")
    w = "ratings."
    for key in ("i_L_peak", "v_o_max", "uvlo"):
        if key not in r:
            raise SpecError(w + key, "missing field", "give i_L_peak, v_o_max and uvlo (and optionally v_C_max, retry_after)")
    i_pk = _positive(_quantity(r, "i_L_peak", "A", w), w + "i_L_peak", "A")
    v_ov = _positive(_quantity(r, "v_o_max", "V", w), w + "v_o_max", "V")
    v_cmax = _quantity(r, "v_C_max", "V", w, default=v_ov)
    uvlo = _interval(r, "uvlo", "V", w)
    if v_ov <= conv.V_o_ref:
        raise SpecError(w + "v_o_max", f"{v_ov:g} V is not above V_o_ref = {conv.V_o_ref:g} V",
                        "set the over-voltage trip above the output reference")
    if v_cmax < v_ov:
        raise SpecError(w + "v_C_max", f"the capacitor rating {v_cmax:g} V is below the trip v_o_max = {v_ov:g} V",
                        "trip below the rating: lower v_o_max or give the capacitor's real rating")
    if i_pk <= 0 or i_pk > env.i_L[1]:
        raise SpecError(w + "i_L_peak", f"{i_pk:g} A lies outside the envelope's i_L up to {env.i_L[1]:g} A",
                        "trip within the envelope (or widen envelope.i_L)")
    if not 0 < uvlo[0] < uvlo[1] < conv.V_in:
        raise SpecError(w + "uvlo", f"[{uvlo[0]:g}, {uvlo[1]:g}] V must satisfy 0 < off < on < V_in = {conv.V_in:g} V",
                        f"give [off, on] below the nominal input, e.g. [{0.7 * conv.V_in:.3g} V, {0.75 * conv.V_in:.3g} V] "
                        "(70 % / 75 % of V_in, as pecgen new writes)")
    retry = r.get("retry_after", "never")
    if retry == "never":
        retry_s = None
    else:
        retry_s = _quantity(r, "retry_after", "s", w)
        if retry_s < T_s:
            raise SpecError(w + "retry_after", f"{retry_s:g} s is shorter than one period ({T_s:g} s)",
                            "give at least one period, or 'never' to latch until init()")
    frozen = None
    if "frozen_after" in r:
        f = _quantity(r, "frozen_after", "", w)
        if f != int(f) or not FROZEN_MIN <= f <= FROZEN_MAX:
            raise SpecError(w + "frozen_after", f"{f:g} is not a whole number of periods in [{FROZEN_MIN}, {FROZEN_MAX}]",
                            f"give e.g. 64: with 0.5 LSB of ADC noise, {FROZEN_MIN} equal samples in a row are already "
                            "unlikely in operation")
        frozen = int(f)
    return Ratings(i_L_peak=i_pk, v_o_max=v_ov, v_C_max=v_cmax, uvlo=uvlo, retry_after=retry_s, frozen_after=frozen)


FROZEN_MIN, FROZEN_MAX = 16, 100_000


def _scenarios(data: dict, conv: Converter) -> tuple[Scenario, ...]:
    raw = data.get("scenarios", {}) or {}
    if not isinstance(raw, dict):
        raise SpecError("scenarios", "expected a mapping of scenario names", "write 'scenarios:' then 'name: {...}'")
    out = []
    for name, sc in raw.items():
        w = f"scenarios.{name}."
        if not isinstance(sc, dict):
            raise SpecError(f"scenarios.{name}", "expected a mapping", "give load, value and duration")
        _check_keys(sc, SCENARIO_KEYS, w)
        kind = sc.get("load", "cr")
        if kind not in ("cr", "cc"):
            raise SpecError(w + "load", f"unknown load {kind!r}", "use 'cr' (constant resistance) or 'cc' (constant current)")
        unit = "ohm" if kind == "cr" else "A"
        if "value" not in sc:
            raise SpecError(w + "value", "missing field", f"give the initial load in {unit}")
        value = _load_value(sc["value"], unit, w + "value", conv)
        steps = _steps(sc.get("steps"), unit, w + "steps", conv)
        if kind == "cr" and (value <= 0 or any(v <= 0 for _, v in steps)):
            raise SpecError(w + "value", "a resistive load must be positive", "give ohms > 0")
        if kind == "cc" and (value < 0 or any(v < 0 for _, v in steps)):
            raise SpecError(w + "value", "a current load must not be negative", "give amperes >= 0")
        start = sc.get("start", "steady")
        if start not in ("steady", "precharged", "zero"):
            raise SpecError(w + "start", f"unknown start {start!r}", "use 'steady', 'precharged' or 'zero'")
        scale = sc.get("plant_scale", {}) or {}
        if not isinstance(scale, dict) or any(k not in ("L", "C", "R_L", "R_C") for k in scale):
            raise SpecError(w + "plant_scale", f"bad plant_scale {scale!r}", "give factors for L, C, R_L or R_C")
        scale = {k: _drift_factor(v, f"{w}plant_scale.{k}") for k, v in scale.items()}
        duration = _positive(_quantity(sc, "duration", "s", w), w + "duration", "s")
        if duration > MAX_SCENARIO_S:
            raise SpecError(w + "duration", f"{duration:g} s is longer than the {MAX_SCENARIO_S:g} s a scenario may run "
                                            "(the simulator takes about 20,000 periods a second)",
                            "give a transient's duration, e.g. '7 ms'")
        accept = sc.get("accept", "regulate")
        if accept not in ACCEPTANCE:
            raise SpecError(w + "accept", f"unknown acceptance {accept!r}",
                            "use 'regulate' (settles in band, no limit cycle, within ratings) or 'protect' (within ratings)")
        stuck_value = _quantity(sc, "v_C_stuck_value", "V", w) if "v_C_stuck_value" in sc else None
        if stuck_value is not None and "v_C_stuck" not in sc:
            raise SpecError(w + "v_C_stuck_value", "a stuck value needs the time it sticks", "add v_C_stuck: <time>")
        if any(t >= duration for t, _ in steps):
            raise SpecError(w + "steps", "a step lies beyond the scenario's duration", "lengthen duration or move the step")
        ramp = _plant_ramp(sc.get("plant_ramp"), w + "plant_ramp", scale)
        saturation = sc.get("L_saturation")
        if saturation is not None:
            saturation = () if saturation in ("none", False) else _saturation_table(saturation, w + "L_saturation", conv)
        out.append(Scenario(name=str(name), load=kind, value=value, steps=steps,
                            vin_steps=_steps(sc.get("vin_steps"), "V", w + "vin_steps"), duration=duration,
                            start=start, plant_scale=tuple(sorted(scale.items())),
                            description=str(sc.get("description", "")),
                            v_C_stuck=_quantity(sc, "v_C_stuck", "s", w) if "v_C_stuck" in sc else None,
                            accept=accept, v_C_stuck_value=stuck_value, L_saturation=saturation,
                            plant_ramp=ramp))
    return tuple(out)
