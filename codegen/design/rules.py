"""Design rules: can this design work at all? (issue 10, item 1)

A spec can be valid field by field and still describe a converter that the controller
cannot regulate: a duty set that does not reach d_ss, an envelope that the input current
leaves, an ADC that clips inside the envelope. Each rule gives one :class:`Finding` naming
the field, the reason and the fix. ``error``: the design cannot work as written (commands
stop); ``warning``: it may work, but look (``pecgen check`` lists them, and the build report
too).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from codegen.core import contract
from codegen.errors import SpecError
from codegen.estimators import health as health_codegen
from codegen.spec import formulas as design
from codegen.spec.schema import Spec
from codegen.targets import backends
from codegen.timing.audit import f_s_max

TBPRD_MAX = 0xFFFF            # the ePWM's 16-bit period register
M_UNROLL_WARN = 64            # unrolled candidates beyond this: the step's code outgrows the RAM block
M_MAX = 1024                  # refused: 2M candidates of straight-line code per period
# plausible ranges of a boost converter's values in SI units; outside: a forgotten prefix?
PLAUSIBLE = {"converter.L": (1e-7, 0.1, "uH", 1e-6), "converter.C": (1e-7, 1.0, "uF", 1e-6),
             "converter.R_L": (0.0, 10.0, "mohm", 1e-3), "converter.R_C": (0.0, 10.0, "mohm", 1e-3)}


@dataclass(frozen=True)
class Finding:
    level: str        # "error" or "warning"
    field: str
    reason: str
    fix: str

    def line(self) -> str:
        return f"{self.level}: {self.field}: {self.reason}; fix: {self.fix}"

    def as_dict(self) -> dict:
        return {"level": self.level, "field": self.field, "reason": self.reason, "fix": self.fix}


def required_duty_range(spec: Spec) -> tuple[float, float]:
    """The duties the spec's envelope needs (:func:`codegen.spec.formulas.required_duty_range`)."""
    c, env = spec.converter, spec.envelope
    return design.required_duty_range(env.V_in, c.V_o_ref, env.R_load, c.L, spec.T_pwm, c.R_L, c.R_C)


def _duty_set(spec: Spec) -> list[Finding]:
    d_lo, d_hi = required_duty_range(spec)
    D = spec.controller.duty_set
    out = []
    if max(D) < d_hi:
        out.append(Finding("error", "controller.duty_set",
                           f"the largest duty {max(D):g} is below d_ss = {d_hi:.3g} at V_in = "
                           f"{spec.envelope.V_in[0]:g} V and R = {spec.envelope.R_load[0]:g} ohm",
                           f"add duties up to at least {math.ceil(d_hi * 100) / 100:g}"))
    if min(D) > d_lo:
        out.append(Finding("warning", "controller.duty_set",
                           f"the smallest duty {min(D):g} is above the {d_lo:.3g} that V_in = "
                           f"{spec.envelope.V_in[1]:g} V at R = {spec.envelope.R_load[1]:g} ohm needs: "
                           "light loads are held only by skipping pulses", f"add a duty at or below {d_lo:.3g}"))
    return out


def _envelope(spec: Spec) -> list[Finding]:
    c, env, T = spec.converter, spec.envelope, spec.T_pwm
    d = design.steady_state_duty(env.V_in[0], c.V_o_ref, env.R_load[0], c.R_L, c.R_C)
    i_in = c.V_o_ref ** 2 / (env.R_load[0] * env.V_in[0])
    i_pk = i_in + env.V_in[0] * d * T / c.L / 2
    out = []
    if i_pk > env.i_L[1]:
        out.append(Finding("error", "envelope.i_L",
                           f"the input current reaches {i_pk:.3g} A (V_o^2/(R V_in) plus half the ripple, at "
                           f"{env.V_in[0]:g} V and {env.R_load[0]:g} ohm), above its {env.i_L[1]:g} A",
                           f"widen envelope.i_L to at least {math.ceil(i_pk * 1.1):g} A, or raise envelope.R_load's low end"))
    if env.v_C[1] < c.V_o_ref:
        out.append(Finding("error", "envelope.v_C", f"ends at {env.v_C[1]:g} V, below V_o_ref = {c.V_o_ref:g} V",
                           f"widen it to at least {c.V_o_ref * 1.25:g} V"))
    return out


def _sensors(spec: Spec) -> list[Finding]:
    if spec.plant is None:
        return []
    adc, env = spec.plant.adc, spec.envelope
    out = []
    sensors = spec.plant.sensors
    for ch, rng, need in (("i_L", adc.i_L_range, env.i_L), ("v_C", adc.v_C_range, env.v_C),
                          ("v_in", adc.v_in_range, env.V_in)):
        if rng[0] <= need[0] and rng[1] >= need[1]:
            continue
        lo, hi = min(rng[0], need[0]), max(rng[1], need[1])
        if sensors is not None and not sensors.derived:
            # the full scale is the front end's: V_pin = gain x + offset must stay within 0..reference
            s = sensors[ch]
            unit = "V/A" if ch == "i_L" else "V/V"
            gain = sensors.reference * (2 ** sensors.bits - 1) / 2 ** sensors.bits / (hi - lo)
            out.append(Finding("error", f"sensors.{ch}.gain",
                               f"the front end's full scale [{rng[0]:g}, {rng[1]:g}] (gain {s.gain:g} {unit}, offset "
                               f"{s.offset:g} V) does not cover the envelope's [{need[0]:g}, {need[1]:g}]: the ADC "
                               "clips inside the operating range",
                               f"use gain <= {gain:.4g} {unit} with offset {-lo * gain:.4g} V (covers "
                               f"[{lo:g}, {hi:g}])"))
        else:
            out.append(Finding("error", f"plant.adc.{ch}_range",
                               f"the ADC's [{rng[0]:g}, {rng[1]:g}] does not cover the envelope's "
                               f"[{need[0]:g}, {need[1]:g}]: it clips inside the operating range",
                               f"widen it to at least [{lo:g}, {hi:g}]"))
    return out


def _target(spec: Spec) -> list[Finding]:
    out = []
    tbprd = contract.tbprd(spec)
    if tbprd > TBPRD_MAX:
        out.append(Finding("error", "sampling.f_s" if spec.pwm_periods == 1 else "sampling.f_sw",
                           f"TBPRD = {tbprd} does not fit the ePWM's 16 bits at {spec.target.pwm_clock_hz / 1e6:g} MHz",
                           "raise f_s, or lower target.pwm_clock (the ePWM clock divider)"))
    if math.floor(spec.target.clock_hz * spec.T_s) <= 0:
        out.append(Finding("error", "sampling.f_s", "the period holds no CPU cycle", "lower f_s"))
    M = len(spec.controller.duty_set)
    if M > M_MAX:
        out.append(Finding("error", "controller.duty_set", f"M = {M} duties: {2 * M} candidates per period",
                           f"use at most {M_MAX} duties"))
    elif spec.target.unroll and M > M_UNROLL_WARN:
        out.append(Finding("warning", "target.unroll",
                           f"M = {M} unrolled is {2 * M} copies of the candidate code, more than the RAM block holds",
                           "set target.unroll: false"))
    return out


def _plausible(spec: Spec) -> list[Finding]:
    out = []
    c = spec.converter
    for field, (lo, hi, prefix, scale) in PLAUSIBLE.items():
        v = getattr(c, field.split(".")[1])
        if not lo <= v <= hi:
            unit = prefix[1:]
            fix = (f"if it was written without a unit, did you mean {v:g} {prefix}? write the unit, e.g. "
                   f"'{v:g} {prefix}'; if not, check the design" if v > hi else "check the design")
            out.append(Finding("warning", field, f"{v:g} {unit} is implausible for a boost converter (it takes "
                               f"{lo:g} to {hi:g} {unit})", fix + " (pecgen new sizes L and C from V_in, V_o, P, f_s)"))
    return out


def _pinn(spec: Spec) -> list[Finding]:
    p = spec.pinn
    if p is None or not p.enabled:
        return []
    c = spec.converter
    out = []
    for field, rng, nominal, what in (("pinn.V_in_range", p.V_in_range, c.V_in, "V_in"),
                                      ("pinn.R_range", p.R_range, c.R_load, "R_load")):
        if not rng[0] <= nominal <= rng[1]:
            out.append(Finding("error", field, f"[{rng[0]:g}, {rng[1]:g}] excludes the nominal {what} = {nominal:g}",
                               "widen it to include the nominal design"))
    for field in ("L_range", "C_range", "R_L_range", "R_C_range"):
        rng = getattr(p, field)
        if not rng[0] <= 1.0 <= rng[1]:
            out.append(Finding("error", f"pinn.{field}", f"the drift factors [{rng[0]:g}, {rng[1]:g}] exclude 1 "
                               "(the nominal value)", "widen them to include 1"))
    return out


def _firmware(spec: Spec) -> list[Finding]:
    """What the target's firmware needs: the ADC's sample and conversion inside the period
    (where the target models its ADC), and whatever the firmware generator's check refuses
    (as a warning: the step is still generated, the firmware tree is not)."""
    fw = backends.firmware_of(spec)
    if spec.plant is None or spec.plant.sensors is None or fw is None:
        return []
    out = []
    adc = spec.target.device.adc
    if adc is not None:
        slow, latency = adc.slowest(spec.plant.sensors, spec.target.clock_hz)
        if latency >= spec.T_s:
            out.append(Finding("error", f"sensors.{slow.channel}.source_impedance",
                               f"its sample window and conversion take {latency * 1e9:.0f} ns, the whole "
                               f"{spec.T_s * 1e9:.0f} ns period", "buffer the front end (a lower source impedance) or lower f_s"))
    try:
        fw.check(spec)
    except SpecError as e:
        out.append(Finding("warning", e.field, f"{e.problem} (the firmware/ tree is not generated)", e.fix))
    return out


def short_circuit_current(spec: Spec, R: float, V_in: float) -> float:
    """i_L at DC with the switch held off and the output loaded by R: (V_in - V_F) / (R_L + R_D
    + R), the rectifier's forward drop and resistance from the plant (synchronous: its R_on and
    body diode). Where R is so low that this current's R drop stays below V_in, the diode
    conducts from the input: the current is the circuit's, whatever the gate does."""
    p, c = spec.plant, spec.converter
    V_F, R_D = (p.V_F, p.R_on if p.rectifier == "synchronous" else p.R_D) if p is not None else (0.0, 0.0)
    return max(0.0, V_in - V_F) / (c.R_L + R_D + R)


def scenario_short_circuit(spec: Spec, sc) -> tuple[float, float] | None:
    """(R, i_L at DC) where scenario ``sc`` loads the output with an R so low that the diode's
    current from the input alone exceeds ratings.i_L_peak; None where it does not."""
    if spec.ratings is None or sc.load != "cr":
        return None
    R = min([sc.value] + [v for _, v in sc.steps])
    V_in = max([spec.converter.V_in] + [v for _, v in sc.vin_steps])
    i_dc = short_circuit_current(spec, R, V_in)
    return (R, i_dc) if i_dc > spec.ratings.i_L_peak and i_dc * R < V_in else None


def _ratings(spec: Spec) -> list[Finding]:
    """A resistive scenario load so low that the boost cannot limit its current: with the
    switch off the input still drives the inductor, through the diode, into the load. No
    controller can hold that within ratings.i_L_peak; the board needs protection on its input."""
    out = []
    for sc in spec.scenarios:
        short = scenario_short_circuit(spec, sc)
        if short is not None:
            R, i_dc = short
            out.append(Finding("warning", f"scenarios.{sc.name}",
                               f"at {R:g} ohm the output sits below V_in, and the diode carries (V_in - V_F)/(R_L + R_D "
                               f"+ R) = {i_dc:.0f} A whatever the gate does, above ratings.i_L_peak = "
                               f"{spec.ratings.i_L_peak:g} A: no controller can hold it (a boost has no switch in "
                               "that path), so its acceptance fails on the ratings",
                               "put an input fuse or a hot-swap disconnect on V_in, or rate the inductor and the diode "
                               f"for {i_dc:.0f} A"))
    return out


def _health(spec: Spec) -> list[Finding]:
    """The capacitor health monitor reads a period only where the ADC can convert its four
    samples in turn (codegen.estimators.health.observable): a design none of whose duties allows
    that never closes a window."""
    if health_codegen.left_out_for_esr(spec):
        return [Finding("warning", "converter.R_C",
                        "is 0 ohm (or left out): the capacitor health monitor, which flags the ESR as a multiple of "
                        "it, is left out of the generated C and the firmware",
                        "give the output capacitor's ESR from its datasheet, e.g. 'R_C: 5 mohm'")]
    if not health_codegen.applies(spec):
        return []
    soc = health_codegen.soc_ticks(spec)
    N = contract.pwm_period_ticks(spec)
    if soc == 0 or any(health_codegen.convertible(N, soc, u, n_on) for u in (0, 1)
                       for n_on in contract.cmpa_table(spec, spec.controller.duty_set)):
        return []
    tick = 1.0 / spec.target.pwm_clock_hz
    return [Finding("warning", "health",
                    f"no duty of controller.duty_set leaves both halves of the period {soc * tick * 1e9:.0f} ns for one "
                    f"ADC conversion (the period is {N * tick * 1e9:.0f} ns): the monitor's four samples never fit, "
                    "and it never closes a window",
                    "buffer the i_L and v_C front ends (a shorter sample window), or lower f_s")]


def _scenarios(spec: Spec) -> list[Finding]:
    """pecgen build's closed-loop check needs something to run."""
    if spec.scenarios:
        return []
    return [Finding("warning", "scenarios", "none are given, so pecgen build cannot show that the C regulates the "
                    "converter, and its verdict is FAIL", "add scenarios: start-up, load steps and steady states "
                    "(pecgen new writes a set; loads may be per unit of the rated load, e.g. 'value: 0.2 pu')")]


def _multirate(spec: Spec) -> list[Finding]:
    """sampling.pwm_periods > 1: the PWM runs k periods per control period. What reads the
    switching period itself is built for one period per sample: the PINN (and the identifier
    on it) is refused, the health monitor (its instants inside the period) left out. The
    control time base, ePWM1, counts k switching periods in its 16-bit TBPRD."""
    if spec.pwm_periods == 1:
        return []
    out = []
    fix = "to monitor the capacitor, sampling.pwm_periods: 1 (one control period per switching period)"
    if spec.pinn is not None and spec.pinn.enabled:
        out.append(Finding("error", "pinn.enabled", f"the PINN reads one switching period per sample, and "
                           f"sampling.pwm_periods = {spec.pwm_periods} puts {spec.pwm_periods} in one",
                           "set pinn.enabled: false (the step then uses the spec's L and C), or "
                           "sampling.pwm_periods: 1 (one control period per switching period)"))
    if health_codegen.left_out_for_pwm_periods(spec):
        out.append(Finding("warning", "sampling.pwm_periods",
                           f"= {spec.pwm_periods}: the capacitor health monitor samples inside one switching period, "
                           "so it is left out of the generated C and the firmware", fix))
    if contract.control_tbprd(spec) > TBPRD_MAX:
        out.append(Finding("error", "sampling.pwm_periods",
                           f"the control time base of {spec.pwm_periods} PWM periods needs "
                           f"{contract.control_tbprd(spec) + 1} ePWM ticks, beyond its 16-bit TBPRD",
                           "give fewer PWM periods per control period, or a higher f_sw"))
    return out


SIZING_FACTOR = 30.0     # a passive this many times from pecgen new's sizing (either way) is worth a word


def _sizing(spec: Spec) -> list[Finding]:
    """L and C against the sizing rules `pecgen new` designs with (codegen.spec.formulas), at
    the spec's V_in, V_o_ref, rated power V_o^2 / R_load and switching frequency: a value more
    than SIZING_FACTOR times off either way (a unit slip, most often) is a warning that says
    by how much. The shipped paper design's C is 26x its rule, its L 0.14x."""
    c = spec.converter
    P = c.V_o_ref ** 2 / c.R_load
    L_rule = design.inductor_for_ripple(c.V_in, c.V_o_ref, P, spec.f_sw)
    C_rule = max(design.capacitor_for(c.V_in, c.V_o_ref, P, spec.f_sw, 1 / (150 * spec.T_s)))
    out = []
    for field, v, rule, unit, why in (
            ("converter.L", c.L, L_rule, "H", f"{design.RIPPLE_I * 100:g} % ripple of the {P / c.V_in:.3g} A input "
                                              f"current at f_sw = {spec.f_sw / 1e3:g} kHz"),
            ("converter.C", c.C, C_rule, "F", f"{design.RIPPLE_V * 100:g} % output ripple, or a "
                                              f"{design.STEP_DEV * 100:g} % deviation on a full-load step")):
        ratio = v / rule
        lo, hi = PLAUSIBLE[field][:2]
        if 1 / SIZING_FACTOR <= ratio <= SIZING_FACTOR or not lo <= v <= hi:     # (_plausible says the latter)
            continue
        slip = (f"; did you mean {_eng(v / 1e3, unit)}?" if 300 <= ratio <= 3000 else
                f"; did you mean {_eng(v * 1e3, unit)}?" if 1 / 3000 <= ratio <= 1 / 300 else "")
        out.append(Finding("warning", field, f"{_eng(v, unit)} is {ratio:.3g}x the {_eng(rule, unit)} that the design "
                           f"rule gives ({why})",
                           f"check the value and its unit{slip} (pecgen new sizes L and C from V_in, V_o, P and f_sw)"))
    return out


def _eng(v: float, unit: str) -> str:
    """A value with an SI prefix, three significant digits: 6.94e-05 H -> '69.4 uH'."""
    for scale, prefix in ((1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"), (1e-12, "p")):
        if abs(v) >= scale:
            return f"{v / scale:.3g} {prefix}{unit}"
    return f"{v:.3g} {unit}"


def _pwm_resolution(spec: Spec) -> list[Finding]:
    """Duties the PWM cannot tell apart: each duty's compare value is round(d (TBPRD + 1)), so
    a duty set finer than one EPWMCLK tick puts several duties on one CMPA, and the model
    then predicts different outcomes for the same gate."""
    D = spec.controller.duty_set
    cmpa = contract.cmpa_table(spec, D)
    distinct = len(set(cmpa))
    if distinct == len(D):
        return []
    ticks = contract.pwm_period_ticks(spec)
    return [Finding("warning", "controller.duty_set",
                    f"its {len(D):,} duties fall on {distinct:,} distinct CMPA values of the {ticks}-tick period "
                    f"({ticks + 1} at most): {len(D) - distinct:,} duplicate another's gate",
                    f"give at most {distinct} duties (controller.M), at least one tick apart")]


RULES = (_duty_set, _envelope, _sensors, _target, _plausible, _sizing, _pwm_resolution, _pinn, _firmware, _ratings,
         _health, _multirate, _scenarios)


def check(spec: Spec) -> list[Finding]:
    """Every design rule's findings, errors first."""
    out = [f for rule in RULES for f in rule(spec)]
    return sorted(out, key=lambda f: f.level != "error")


# CPU2's tasks: the rate field that spaces each out, by its function's name (codegen.timing.audit)
_TASK_RATES = (("_ident_observe", "pinn.identifier.every"), ("_ident_features", "pinn.identifier.every"),
               ("_identifier", "pinn.identifier.every"), ("_ident_take", "pinn.identifier.every"),
               ("_health_observe", "health.every"),
               ("_health_estimate", "health.every"), ("_params_from_pinn", "pinn.update_every"),
               ("_pinn", "pinn.update_every"), ("_update", "rates.update_every"))


def _rate_field(name: str) -> str | None:
    return next((field for suffix, field in _TASK_RATES if name.endswith(suffix)), None)


def audit_findings(audit: dict) -> list[Finding]:
    """The timing and memory audit (``codegen.timing.audit.audit``) as design-rule warnings: a
    function over its budget, a core over 100 %, a RAM block over its size. (Warnings, so
    that a design under development still generates; the build verdict fails on them.)"""
    out = []
    for name, f in audit["functions"].items():
        if not f["fits"] and not name.endswith("_step"):     # the ISR line covers the step
            where, fix = "sampling.f_s", "lower f_s or M, or see `pecgen audit SPEC` for where the cycles go"
            if name.endswith("_isr"):        # the ISR fits a period of its cycles plus the ADC's latency
                f_max = f_s_max(audit, f["cycles"])
                fix = (f"lower f_s to at most {f_max / 1e3:.1f} kHz ({f_max * 0.8 / 1e3:.1f} kHz with 20 % margin), "
                       "or M; or keep the switching frequency and decide once in several of its periods "
                       "(sampling.f_sw and sampling.pwm_periods, docs/timing.md); `pecgen audit SPEC` says where "
                       "the cycles go")
            elif _rate_field(name):          # a slow task: run it less often, by its over-budget factor at least
                where = _rate_field(name)
                runs_every = round(f["budget_cycles"] / audit["period_cycles"])
                needs = math.ceil(f["cycles"] / audit["period_cycles"])
                fix = (f"raise {where} {f['cycles'] / f['budget_cycles']:.2f}x or more: it gets {runs_every:,} "
                       f"period{'s' if runs_every != 1 else ''} and needs {needs:,} on its own; "
                       "`pecgen audit SPEC` gives the core's other tasks")
            out.append(Finding("warning", where,
                               f"the audit puts {name} at {f['cycles']:,.0f} cycles against its {f['budget_cycles']:,.0f} "
                               f"({f['cycles'] / f['budget_cycles']:.1f}x)", fix))
    for core, load in sorted(audit["cpu_load_fraction"].items()):
        if load > 1.0 and core != "CPU1":    # CPU1 is the ISR's: its line above says it
            fields = sorted({_rate_field(n) for n, f in audit["functions"].items()
                             if f["core"] == core and _rate_field(n)})
            out.append(Finding("warning", "target", f"{core} carries {100 * load:.0f} % of its cycles (its tasks "
                               "at their rates)", f"raise {', '.join(fields)}: each task's share is in "
                               "`pecgen audit SPEC`"))
    for block, m in audit["memory"].items():
        if not m["fits"]:
            fix = ("a smaller network (pinn.hidden, pinn.identifier.hidden), or fewer of CPU2's tasks"
                   if block.startswith(("pinn_", "ident_")) else "set target.unroll: false, or lower M")
            out.append(Finding("warning", "target", f"{m['words']:,.0f} words of {block} exceed the "
                               f"{m['capacity_words']:,} of {m['block']}", fix))
    return out


def errors(findings: list[Finding]) -> list[Finding]:
    return [f for f in findings if f.level == "error"]
