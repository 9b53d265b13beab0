"""The F28379D firmware around the step (issue 13): board set-up, the ADC ISR, CMPSS trip,
profiling, the CPU2 PINN task and its hand-over, the boot self-test, linker and build
files, all rendered from the spec through ``templates/firmware/``.

What is decided here (templates stay thin):
- the ISR's ADC scaling and the PINN window are codegen.sampling's (``sim/`` calls the same
  :meth:`codegen.sampling.AdcScale.iq`);
- :func:`gate_table`: CMPA and the action-qualifier word for each of the 2M candidates and
  for "held off", so the ISR writes two table entries and branches on nothing.
- :func:`trip_levels`: the CMPSS DAC codes of the hardware over-current / over-voltage trip.
"""
from __future__ import annotations

from dataclasses import dataclass

from codegen import __version__
from codegen.check.selftest import render_selftest_header
from codegen.core import contract
from codegen.emit import printer as emit
from codegen.errors import SpecError
from codegen.pipeline import Compiled, identifier_hands_over, identifier_runs
from codegen.sampling import adc_scales, window_features
from codegen.spec.schema import Spec
from codegen.targets.c28x import TARGET, f28379d

FIRMWARE_DIR = "firmware"
EPWM = 1                          # ePWM1: EPWM1A on GPIO0 drives the low-side switch
# sampling.pwm_periods > 1: ePWM1 counts the control period and EPWM2A on GPIO2 drives the
# switch (on the F2837xD's sync chain ePWM1's SYNCO reaches ePWM2; ePWM1 takes no other sync)
EPWM_MULTIRATE = 2
SELFTEST_VECTORS = 16
# The hardware trips sit above the step's software trips, which act on samples: the
# comparator sees the instantaneous value, whose ripple peak lies above the sample. They
# are the backstop for what the software cannot see (a frozen sensor, an overrun ISR).
HW_OC_MARGIN = 1.2                # CMPSS over-current trip at 1.2 x ratings.i_L_peak
HW_OV_MARGIN = 1.05               # CMPSS over-voltage trip at 1.05 x ratings.v_o_max (<= v_C_max)
# driverlib's EPWM_ActionQualifierEventAction bits (epwm.h)
AQ_LOW_ZERO, AQ_HIGH_ZERO, AQ_LOW_UP_CMPA, AQ_HIGH_UP_CMPA = 0x1, 0x2, 0x10, 0x20
AQ_NAMES = {AQ_LOW_ZERO: "EPWM_AQ_OUTPUT_LOW_ZERO", AQ_HIGH_ZERO: "EPWM_AQ_OUTPUT_HIGH_ZERO",
            AQ_LOW_UP_CMPA: "EPWM_AQ_OUTPUT_LOW_UP_CMPA", AQ_HIGH_UP_CMPA: "EPWM_AQ_OUTPUT_HIGH_UP_CMPA"}


def gate_table(spec: Spec, duties) -> list[tuple[int, int, str]]:
    """(CMPA, AQCTLA action, comment) for k = u M + j (u = 1: on first, the switch on from
    zero to CMPA; u = 0: off first, on from CMPA to the period's end) and, last, held off."""
    period = contract.pwm_period_ticks(spec)
    out = []
    for u in (0, 1):
        for d, n_on in zip(duties, contract.cmpa_table(spec, duties)):
            if n_on <= 0:
                cmpa, aq = 0, AQ_LOW_ZERO
            elif n_on >= period:
                cmpa, aq = 0, AQ_HIGH_ZERO
            elif u == 1:
                cmpa, aq = n_on, AQ_HIGH_ZERO | AQ_LOW_UP_CMPA
            else:
                cmpa, aq = period - n_on, AQ_LOW_ZERO | AQ_HIGH_UP_CMPA
            out.append((cmpa, aq, f"u = {u}, d = {d:g}: on for {n_on} of {period} ticks"))
    out.append((0, AQ_LOW_ZERO, "held off (protect != 0)"))
    return out


def aq_expr(aq: int) -> str:
    return " | ".join(f"(uint16_t){AQ_NAMES[b]}" for b in sorted(AQ_NAMES) if aq & b)


def decode_gate(spec: Spec, cmpa: int, aq: int) -> tuple[int, int]:
    """(u, on-ticks) that an ePWM running up-count with this CMPA and AQCTLA produces; the
    inverse of :func:`gate_table` (sim/ reads the fake's registers with it)."""
    period = contract.pwm_period_ticks(spec)
    if aq == AQ_HIGH_ZERO | AQ_LOW_UP_CMPA:
        return 1, min(cmpa, period)
    if aq == AQ_LOW_ZERO | AQ_HIGH_UP_CMPA:
        return 0, period - min(cmpa, period)
    if aq == AQ_HIGH_ZERO:
        return 1, period
    if aq == AQ_LOW_ZERO:
        return 0, 0
    raise ValueError(f"AQCTLA action 0x{aq:x} is not one the firmware writes")


HEALTH_RING = 8                   # periods CPU1 may hand the health monitor before CPU2 reads them


def health_gates(comp: Compiled) -> list[dict]:
    """Per gate-table entry, the capacitor health monitor's three in-period instants (docs/pinn.md):
    ``mid1``, ``switch`` and ``mid2`` (codegen.estimators.health.instants: CMPC and CMPD of ePWM2
    or ePWM4, CMPC of ePWM3 or ePWM5); ``on`` its on-time in ticks, ``u`` its pattern, and ``observable`` whether
    the ADC can convert the four in turn (codegen.estimators.health.observable). An entry that
    is not observable gets compare values above TBPRD, which never fire: no conversion of
    its spills into the next period's SOC0."""
    from codegen.estimators.health import instants, observable
    spec, f = comp.spec, comp.health
    N, never = contract.pwm_period_ticks(spec), health_never(spec)
    out = []
    for cmpa, aq, _ in gate_table(spec, comp.c_graph.duty_set):
        u, n_on = decode_gate(spec, cmpa, aq)
        obs = observable(f, u, n_on)
        mid1, switch, mid2 = instants(N, u, n_on) if obs else (never, never, never)
        out.append({"mid1": mid1, "switch": switch, "mid2": mid2, "on": n_on, "u": u, "observable": int(obs)})
    return out


def health_never(spec: Spec) -> int:
    """A compare value the up-counting time base never reaches: TBPRD + 1 (no trigger)."""
    return min(contract.tbprd(spec) + 1, 0xFFFF)


@dataclass(frozen=True)
class TripLevel:
    channel: str
    cmpss: int
    level: float        # A or V: the instantaneous value that trips
    pin_volts: float
    dac: int            # CMPSS_setDACValueHigh


def trip_levels(spec: Spec) -> list[TripLevel]:
    """The hardware trips (independent of the software): i_L above 1.2 x ratings.i_L_peak,
    v_C above 1.05 x ratings.v_o_max (at most the capacitors' v_C_max). The CMPSS compares
    the pin with its DAC, 12 bits of VDDA."""
    if spec.ratings is None:
        return []
    s = spec.plant.sensors
    out = []
    r = spec.ratings
    for ch, level, field in (("i_L", HW_OC_MARGIN * r.i_L_peak, "ratings.i_L_peak"),
                             ("v_C", min(HW_OV_MARGIN * r.v_o_max, r.v_C_max), "ratings.v_o_max")):
        sen = s[ch]
        n = f28379d.cmpss_of(sen.pin)
        if n is None:
            pins = ", ".join(sorted(f28379d.CMPSS_OF_PIN))
            raise SpecError(f"sensors.{ch}.pin", f"ADCIN{sen.pin} has no comparator (CMPSS): the hardware trip on "
                            f"{ch} ({field}) needs one", f"move {ch} to a CMPSS input: {pins}")
        volts = sen.gain * level + sen.offset
        dac = round(volts / s.comparator_reference * 2 ** f28379d.CMPSS_DAC_BITS)
        if not 0 < dac < 2 ** f28379d.CMPSS_DAC_BITS:
            raise SpecError(f"sensors.{ch}.gain", f"the trip at {level:g} puts {volts:.3g} V on the pin, outside the "
                            f"comparator's 0 to {s.comparator_reference:g} V", f"lower the gain or {field}")
        out.append(TripLevel(ch, n, level, volts, dac))
    return out


def check(spec: Spec) -> None:
    """What the generated firmware needs of a spec, as SpecErrors naming the field."""
    if spec.target.name != TARGET.name:
        raise SpecError("target.name", "the firmware generator targets the F28379D", f"use target {TARGET.name}")
    if spec.plant is None:
        raise SpecError("plant", "the firmware needs the sensors (plant.adc or sensors:)", "add a sensors section")
    if spec.plant.sensors.bits != 12:
        raise SpecError("plant.adc.bits", f"{spec.plant.sensors.bits}-bit: the F28379D's 16-bit mode is differential "
                        "only, which the generated firmware does not set up", "use 12 bits")
    if not spec.plant.computation_delay:
        raise SpecError("plant.computation_delay", "the firmware's ISR runs after the sample and its CMPA and "
                        "action qualifiers load at the next period's start: the decision is applied one period late",
                        "set computation_delay: true (the model of what the hardware does)")
    if spec.pinn is not None and spec.pinn.enabled and spec.pinn.update_every < contract.PINN_WINDOW:
        raise SpecError("pinn.update_every", f"the firmware hands CPU2 a fresh window of {contract.PINN_WINDOW} samples "
                        f"per update: {spec.pinn.update_every} periods do not fill one",
                        f"use pinn.update_every >= {contract.PINN_WINDOW}")
    trip_levels(spec)


def supported(spec: Spec) -> str | None:
    """None when :func:`render_firmware` can generate this spec's firmware, else why not."""
    try:
        check(spec)
    except SpecError as e:
        return str(e)
    return None


def context(comp: Compiled) -> dict:
    spec = comp.spec
    check(spec)
    g = comp.c_graph
    base = emit.context(spec, g)
    s = spec.plant.sensors
    clk = spec.target.clock_hz
    soc = []              # SOC0 of each module: the three channels' pins, then their extra pins
    for sen, pin in [(x, x.pin) for x in s.channels] + [(x, p) for x in s.channels for p in x.extra_pins]:
        acq = f28379d.acqps(sen.source_impedance, clk)
        soc.append({"channel": sen.channel, "module": pin[0], "input": int(pin[1:]), "pin": pin,
                    "acqps": acq, "window_ns": f"{(acq + 1) / clk * 1e9:.0f}",
                    "latency_ns": f"{f28379d.adc_latency(acq, clk) * 1e9:.0f}", "gain": f"{sen.gain:g}",
                    "offset": f"{sen.offset:g}", "zs": f"{sen.source_impedance:g}",
                    "unit": "V/A" if sen.channel == "i_L" else "V/V", "header": f28379d.launchpad_pin(pin)})
    # the ISR adds an extra pin's code to its channel's (sensors.<ch>.pin as a list)
    adc_extra = {x.channel: " + ".join(f"ADC_readResult(ADC{p[0]}RESULT_BASE, ADC_SOC_NUMBER0)" for p in x.extra_pins)
                 for x in s.channels}
    trips = []
    for t in trip_levels(spec):
        mux, cfg = f28379d.xbar_mux_of_cmpss(t.cmpss)
        trips.append({"channel": t.channel, "cmpss": t.cmpss, "level": f"{t.level:g}", "pin_v": f"{t.pin_volts:.4g}",
                      "dac": t.dac, "mux": mux, "mux_cfg": cfg, "unit": "A" if t.channel == "i_L" else "V"})
    params = emit.param_fields(g)
    pinn = comp.pinn is not None
    features = window_features(comp) if pinn else []
    last, latency = f28379d.slowest(s, clk)      # the ISR waits for the last conversion
    int_module = last.module
    health = comp.health is not None
    health_soc = [x for x in soc[:3] if x["channel"] in ("i_L", "v_C")] if health else []
    ident = identifier_runs(comp)
    return dict(base, health=health, health_gates=health_gates(comp) if health else [],
                ident=ident, ident_every=spec.pinn.identifier.every if ident else 0,
                ident_take=identifier_hands_over(comp),
                ident_n_feat=len(comp.identifier.feature_names) if ident else 0,
                ident_n_out=len(contract.IDENTIFIER_OUTPUTS) if ident else 0,
                health_every=spec.health.every if health else 0, health_ring=HEALTH_RING, health_soc=health_soc,
                health_never=health_never(spec), scales=adc_scales(comp), step_scales=adc_scales(comp, summed=True), soc=soc, adc_extra=adc_extra, trips=trips, gates=[
        {"cmpa": c, "aq": aq_expr(a), "doc": doc} for c, a, doc in gate_table(spec, g.duty_set)],
        n_gates=2 * len(g.duty_set) + 1, has_params=bool(params), pinn=pinn, features=features,
        n_in=contract.PINN_N_IN, n_out=contract.PINN_N_OUT, n_feat=len(contract.PINN_FEATURES),
        window=contract.PINN_WINDOW, update_every=spec.pinn.update_every if pinn else 0,
        split=comp.step_graph is not None, update_every_rates=spec.update_every,
        **gate_pwm(spec), tbprd=contract.tbprd(spec), pwm_periods=spec.pwm_periods,
        control_tbprd=contract.control_tbprd(spec),
        clock_mhz=f"{clk / 1e6:g}", pwm_mhz=f"{spec.target.pwm_clock_hz / 1e6:g}",
        f_pwm_khz=f"{contract.pwm_frequency_hz(spec) / 1e3:.2f}", adc_latency_ns=f"{latency * 1e9:.0f}",
        reference=f"{s.reference:g}", comparator_reference=f"{s.comparator_reference:g}",
        selftest_n=SELFTEST_VECTORS, int_module=int_module, hw_ov_margin=f"{HW_OV_MARGIN:g}",
        hw_retry=(contract.retry_periods(spec) or 0) if spec.ratings is not None else 0, hw_oc_margin=f"{HW_OC_MARGIN:g}", audit=_audit_note(comp))


def gate_pwm(spec: Spec) -> dict:
    """The ePWM module whose output A drives the switch, and its pin (board.h says why)."""
    epwm, gpio = (EPWM, "GPIO0") if spec.pwm_periods == 1 else (EPWM_MULTIRATE, "GPIO2")
    return {"epwm": epwm, "gate_gpio": gpio, "epwm_header": f28379d.launchpad_pin(gpio),
            "gate_pin_config": f"GPIO_{gpio[4:]}_EPWM{epwm}A"}


def _audit_note(comp: Compiled) -> dict:
    """The audit's figures, printed beside the ISR's measured cycles."""
    from codegen.timing.audit import audit
    a = audit(comp)
    isr = a["functions"][f"{comp.spec.c_prefix}_isr"]
    return {"isr": int(round(isr["cycles"])), "budget": int(a["isr_budget_cycles"]),
            "period": int(a["period_cycles"]), "fits": a["fits"]}


TEMPLATES = ("board.h", "board.c", "sensors.h", "shared.h", "shared.c", "control.h", "control_isr.c", "cpu1_boot.c",
             "main_cpu1.c", "cpu2_task.c", "main_cpu2.c", "cpu1_flash.cmd", "cpu2_flash.cmd", "CMakeLists.txt",
             "project.projectspec", "launchxl_f28379d.ccxml")
HOST_SOURCES = ("board.c", "shared.c", "control_isr.c", "cpu1_boot.c", "cpu2_task.c")   # what the host build links


def image_sources(comp: Compiled) -> dict[str, dict]:
    """Each image's sources, the one list the CCS project and the CMake build both print:
    ``firmware`` (this folder's), ``generated`` (the step's and the estimators', beside it),
    and its ``linker`` command file. CPU2 runs the PINN, the slow task of a rate split, the
    health monitor and the windowed identifier, each where the spec has it."""
    name = comp.spec.c_prefix
    cpu2 = [f"{name}.c"]
    cpu2 += [f"{name}_pinn.c"] if comp.pinn is not None else []
    cpu2 += [f"{name}_health.c"] if comp.health is not None else []
    cpu2 += [f"{name}_ident_features.c", f"{name}_identifier.c"] if identifier_runs(comp) else []
    return {"cpu1": {"firmware": ["board.c", "control_isr.c", "cpu1_boot.c", "main_cpu1.c", "shared.c"],
                     "generated": [f"{name}.c"], "linker": "cpu1_flash.cmd"},
            "cpu2": {"firmware": ["cpu2_task.c", "main_cpu2.c", "shared.c"], "generated": cpu2,
                     "linker": "cpu2_flash.cmd"}}


def render_firmware(comp: Compiled) -> dict[str, str]:
    """``firmware/<file>`` -> text for the F28379D firmware tree of ``comp``."""
    ctx = dict(context(comp), images=image_sources(comp))
    env = emit.template_env()
    name = comp.spec.c_prefix
    out = {}
    for t in TEMPLATES:
        fname = t.replace("project.projectspec", f"{name}.projectspec")
        out[f"{FIRMWARE_DIR}/{fname}"] = env.get_template(f"firmware/{t}.j2").render(ctx, file_name=fname,
                                                                                 version=__version__)
    out[f"{FIRMWARE_DIR}/{name}_selftest.h"] = render_selftest_header(comp, SELFTEST_VECTORS, f"{name}_selftest.h")
    return out
