"""Closed-loop runs: plant + ADC + (delayed) controller, per control period, for a spec scenario.

A control period is sampling.pwm_periods PWM periods under one decision (1: the paper's).
Sampling: at the start of every control period the ADC samples i_L, v_o and V_in (12-bit,
seeded Gaussian noise); the controller's decision from sample k is applied in period k+1
when the spec's ``plant.computation_delay`` is on (the ISR runs while period k is under way).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from codegen.spec.schema import ADCSpec, Scenario, Spec

from .controllers import Decision
from .plant import Load, Plant
from .tuning import duty_for_voltage, plant_params

WARMUP_S = 10e-3     # closed-loop settling before a "steady" scenario starts (not recorded)
RAMP_EVERY = 16      # a scenario's plant_ramp is applied in steps of this many periods


EXTRA_SEED = 3   # the extra conversions' noise (sensors.<ch>.pin as a list) is drawn from the seed + this


class ADC:
    """Uniform quantiser with seeded Gaussian noise (in LSB, rms), full scale per channel.
    ``conversions`` (per channel, i_L, v_C, v_in): how many ADC modules convert it at the
    sampling instant (sensors.<ch>.pin as a list), each with its own noise; the reading is
    their mean, and ``codes`` lists the first pin's code of each channel, then the extra pins'."""

    def __init__(self, spec: ADCSpec, n_samples: int, conversions: tuple[int, int, int] = (1, 1, 1)):
        self.spec = spec
        self.levels = 2 ** spec.bits - 1
        self.ranges = {"i_L": spec.i_L_range, "v_C": spec.v_C_range, "v_in": spec.v_in_range}
        self._lsb = {ch: (lo, (hi - lo) / self.levels) for ch, (lo, hi) in self.ranges.items()}   # (offset, LSB)
        # a board's sense chain as built (spec.plant.adc.gains/offsets: a tolerance sample)
        self._chain = dict(zip(self.ranges, zip(spec.gains, spec.offsets)))
        self._exact = all(g == 1.0 and o == 0.0 for g, o in self._chain.values())
        rng = np.random.default_rng(spec.seed)
        self.noise = (rng.standard_normal((n_samples + 1, 3)) * spec.noise_lsb).tolist()
        self.conversions = tuple(conversions)
        n_extra = sum(self.conversions) - 3
        self.extra_noise = (np.random.default_rng(spec.seed + EXTRA_SEED).standard_normal((n_samples + 1, n_extra))
                            * spec.noise_lsb).tolist() if n_extra else None
        self.k = 0

    def extra_slots(self, channel: str) -> list[int]:
        """Where ``codes`` holds the channel's extra pins' codes."""
        k, out = 3, []
        for ch, n in zip(self.ranges, self.conversions):
            out += list(range(k, k + n - 1)) if ch == channel else []
            k += n - 1
        return out

    def reading(self, channel: str, x: float, noise: float = 0.0) -> tuple[float, int]:
        """(value, code) the channel reads for x, with ``noise`` LSB added before rounding."""
        lo, lsb = self._lsb[channel]
        if not self._exact:
            g, o = self._chain[channel]
            x = g * x + o
        code = min(max(round((x - lo) / lsb + noise), 0), self.levels)
        return lo + code * lsb, code

    def instants(self, samples, noise, codes: bool = False) -> list[tuple[float, float]]:
        """The SI values (``codes``: the ADC codes) the i_L and v_C channels read for true
        (i_L, v_o) pairs, with ``noise`` (one row of two LSB values per pair): the extra SOCs
        of an identifier or of the health monitor (:meth:`reading`, written out: every period
        of such a run converts eight of them)."""
        (lo_i, lsb_i), (lo_v, lsb_v), top = self._lsb["i_L"], self._lsb["v_C"], self.levels
        (g_i, o_i), (g_v, o_v) = self._chain["i_L"], self._chain["v_C"]
        out = []
        for (i, v), (n_i, n_v) in zip(samples, noise.tolist() if hasattr(noise, "tolist") else noise):
            if not self._exact:
                i, v = g_i * i + o_i, g_v * v + o_v
            c_i = min(max(round((i - lo_i) / lsb_i + n_i), 0), top)
            c_v = min(max(round((v - lo_v) / lsb_v + n_v), 0), top)
            out.append((c_i, c_v) if codes else (lo_i + c_i * lsb_i, lo_v + c_v * lsb_v))
        return out

    def sample(self, i_L: float, v_o: float, v_in: float) -> tuple[float, float, float]:
        """The three samples in SI units; ``self.codes`` holds the ADC codes they came from
        (without noise and exact values when the ADC model is off)."""
        enabled = self.spec.enabled
        row = min(self.k, len(self.noise) - 1)
        nz = self.noise[row] if enabled else (0.0, 0.0, 0.0)
        self.k += 1
        x = (i_L, v_o, v_in)
        out, self.codes = zip(*(self.reading(ch, x_, n) for ch, x_, n in zip(self.ranges, x, nz)))
        if self.extra_noise is None:
            return (out[0], out[1], out[2]) if enabled else self._sensed(x)
        extra = self.extra_noise[row] if enabled else [0.0] * len(self.extra_noise[0])
        out, codes, j = list(out), list(self.codes), 0
        for c, (ch, n) in enumerate(zip(self.ranges, self.conversions)):
            more = [self.reading(ch, x[c], extra[j + m])[1] for m in range(n - 1)]
            j += n - 1
            if more:                    # the mean of the channel's conversions
                lo, lsb = self._lsb[ch]
                out[c] = lo + (codes[c] + sum(more)) * lsb / n
            codes += more
        self.codes = tuple(codes)
        return (out[0], out[1], out[2]) if enabled else self._sensed(x)

    def _sensed(self, x: tuple[float, float, float]) -> tuple[float, float, float]:
        """Without the quantiser: the values the sense chains give, their errors alone."""
        if self._exact:
            return x
        (g_i, o_i), (g_v, o_v), (g_n, o_n) = self._chain.values()
        return g_i * x[0] + o_i, g_v * x[1] + o_v, g_n * x[2] + o_n


@dataclass
class RunResult:
    scenario: str
    controller: str
    T: float                              # control period, s (sampling.pwm_periods PWM periods)
    t: np.ndarray                         # period start times (0 = scenario start)
    i_L: np.ndarray                       # true inductor current at period start
    v_C: np.ndarray
    v_o_avg: np.ndarray                   # period average of v_o
    v_o_min: np.ndarray                   # extremes of v_o over the period (both sides of each switching instant)
    v_o_max: np.ndarray
    duty: np.ndarray                      # duty applied in the period
    u: np.ndarray
    load: np.ndarray
    v_in: np.ndarray
    protect: np.ndarray                   # the step's protect code for the period's decision (0: none)
    i_L_peak: np.ndarray                  # largest true i_L within the period
    decision: np.ndarray = field(default_factory=lambda: np.zeros(0))   # u M + j decided at the sample; -1 held, -2 none
    hw_trip: np.ndarray = field(default_factory=lambda: np.zeros(0))    # 1: a hardware trip held the gate off (firmware)
    diag: dict[str, np.ndarray] = field(default_factory=dict)
    trace: list = field(default_factory=list)   # topology intervals around the first step
    events: tuple[float, ...] = ()
    periods_per_s: float = 0.0
    min_i_L: float = 0.0
    n_warm: int = 0                       # periods run before the record (a 'steady' scenario's warm-up)


def _at(schedule, t: float, initial: float) -> float:
    value = initial
    for ts, v in schedule:
        if t >= ts:
            value = v
    return value


def with_adc_seed(spec: Spec, k: int) -> Spec:
    """The spec with its ADC noise seed moved by k: another noise realisation of the same run (one
    FCS-MPC run is one dither pattern, so figures are means over several)."""
    return replace(spec, plant=replace(spec.plant, adc=replace(spec.plant.adc, seed=spec.plant.adc.seed + k)))


def initial_state(spec: Spec, sc: Scenario) -> tuple[float, float, float | None]:
    """i_L and v_C at the start, and for a 'steady' start the duty of that periodic orbit."""
    if sc.start == "zero":
        return 0.0, 0.0, None
    if sc.start == "precharged":
        return 0.0, max(0.0, spec.converter.V_in - spec.plant.V_F), None
    p = plant_params(spec, sc.scale_at(0.0), saturation=sc.L_saturation)
    n_on, x = duty_for_voltage(p, Load(sc.load, sc.value), spec.converter.V_o_ref)
    return float(x[0]), float(x[1]), n_on / p.period_ticks


def control_period(plant: Plant, u: int, n_on: int, k: int) -> tuple[float, float, float, float, float]:
    """Advance ``k`` switching periods (sampling.pwm_periods) under one decision. Returns
    (i_L, v_C, min v_o, max v_o, mean v_o) over them; ``plant.i_peak`` is their largest i_L."""
    v_lo, v_hi, peak, v_sum = float("inf"), float("-inf"), float("-inf"), 0.0
    T = plant.p.period_ticks * plant.p.tick
    for _ in range(k):
        i0, v0 = plant.x
        i1, v1, vmin, vmax = plant.period(u, n_on)
        v_lo, v_hi, peak = min(v_lo, vmin), max(v_hi, vmax), max(peak, plant.i_peak)
        # the period average of v_o = v_C + R_C i_C, with mean i_C = C dv_C / T
        v_sum += 0.5 * (v0 + v1) + plant.p.R_C * plant.p.C * (v1 - v0) / T
    plant.i_peak = peak
    return i1, v1, v_lo, v_hi, v_sum / k


def run(spec: Spec, sc: Scenario, controller, trace_window: float = 20e-6) -> RunResult:
    scale = sc.scale_at(-WARMUP_S)
    p = plant_params(spec, scale, saturation=sc.L_saturation)
    k_pwm = spec.pwm_periods            # switching periods per control period
    T = k_pwm * p.period_ticks * p.tick
    N = p.period_ticks
    n_rec = int(round(sc.duration / T))
    n_warm = int(round(WARMUP_S / T)) if sc.start == "steady" else 0
    i0, v0, d0 = initial_state(spec, sc)
    plant = Plant(p, Load(sc.load, sc.value), i0, v0)
    sensors = spec.plant.sensors
    adc = ADC(spec.plant.adc, n_warm + n_rec, tuple(x.conversions for x in sensors.channels) if sensors else (1, 1, 1))
    delay = spec.plant.computation_delay
    controller.reset(v0)
    if d0 is not None and hasattr(controller, "preset"):
        controller.preset(d0)      # a steady start: a controller with an integrator starts on its orbit

    cols = {k: np.zeros(n_rec) for k in ("t", "i_L", "v_C", "v_o_avg", "v_o_min", "v_o_max", "duty", "u", "load", "v_in",
                                         "protect", "i_L_peak", "decision", "hw_trip")}
    M = len(spec.controller.duty_set)
    diag: dict[str, list] = {}
    first_step = min([t for t, _ in sc.steps + sc.vin_steps], default=None)
    trace_from, trace_to = ((first_step - trace_window, first_step + trace_window) if first_step is not None
                            else (float("inf"), float("inf")))
    saved_trace: list = []
    pending = Decision(0, 0.0, None)       # with the delay, period 0 runs before any decision: off
    stuck = None
    firmware = getattr(controller, "drives_gate", False)     # the ePWM's registers give the gate
    # an identifier (pinn/online.py) reads four ADC samples per on-first period (issue 12); the
    # health monitor (pinn/health.py) those of off-first periods too
    observer = getattr(controller, "observes_instants", False)
    plant.sampling = observer
    plant.sampling_off_first = observer and getattr(controller, "observes_off_first", False)
    instant_noise = np.random.default_rng(spec.plant.adc.seed + 1)
    by_codes = hasattr(controller, "step_codes") and spec.plant.adc.enabled
    v_o_now = v0
    load_now, vin_now = sc.value, spec.converter.V_in
    t_start = time.perf_counter()
    for k in range(-n_warm, n_rec):
        t = k * T
        load_k = _at(sc.steps, t, sc.value) if k >= 0 else sc.value
        vin_k = _at(sc.vin_steps, t, spec.converter.V_in) if k >= 0 else spec.converter.V_in
        scale_k = sc.scale_at(t) if sc.plant_ramp and k % RAMP_EVERY == 0 else scale
        if load_k != load_now or vin_k != vin_now or scale_k != scale:
            if vin_k != vin_now or scale_k != scale:
                scale = scale_k
                plant.p = plant_params(spec, scale, v_in=vin_k, saturation=sc.L_saturation)
            plant.set_load(Load(sc.load, load_k))
            load_now, vin_now = load_k, vin_k
        i_s, v_s = plant.x
        meas = adc.sample(i_s, v_o_now, vin_k)
        codes = list(adc.codes)
        if sc.v_C_stuck is not None and k >= 0 and t >= sc.v_C_stuck:     # a frozen v_C sensor
            slots = [1] + adc.extra_slots("v_C")      # every module converting v_C repeats its code
            if stuck is None:
                stuck = ((meas[1], [codes[k_] for k_ in slots]) if sc.v_C_stuck_value is None else
                         (lambda r: (r[0], [r[1]] * len(slots)))(adc.reading("v_C", sc.v_C_stuck_value)))
            meas = (meas[0], stuck[0], meas[2])
            for k_, c_ in zip(slots, stuck[1]):
                codes[k_] = c_
        dec = controller.step_codes(codes) if by_codes or firmware else controller.step(*meas)
        if firmware:
            u_on, n_on = controller.gate()
        else:
            applied = pending if delay else dec
            pending = dec
            u_on, n_on = applied.u, int(round(applied.d * N))
        if trace_from <= t <= trace_to and plant.trace is None:
            plant.trace = saved_trace                    # record the intervals around the first step
        elif t > trace_to:
            plant.trace = None
        i1, v1, vmin, vmax, v_o_mean = control_period(plant, u_on, n_on, k_pwm)
        if observer:                     # None: a period not sampled at those instants
            samples = None
            if plant.samples is not None:
                noise = instant_noise.standard_normal((len(plant.samples), 2)) * spec.plant.adc.noise_lsb
                as_codes = (by_codes or firmware) and getattr(controller, "observes_codes", False)
                samples = adc.instants(plant.samples, noise, codes=as_codes)
            controller.observe(samples, n_on / N, meas[2], u_on)
        if firmware:
            controller.after_period(plant.i_peak, vmax)
        v_o_now = plant.v_o_now()
        if k < 0:
            continue
        cols["t"][k] = t
        cols["i_L"][k] = i_s
        cols["v_C"][k] = v_s
        cols["v_o_avg"][k] = v_o_mean
        cols["v_o_min"][k], cols["v_o_max"][k] = vmin, vmax
        cols["duty"][k] = n_on / N
        cols["u"][k] = u_on
        cols["load"][k] = load_k
        cols["v_in"][k] = vin_k
        cols["protect"][k] = getattr(controller, "protect", 0)
        cols["i_L_peak"][k] = plant.i_peak
        cols["hw_trip"][k] = float(getattr(controller, "tripped", False))
        cols["decision"][k] = -2 if dec is None else (-1 if dec.j is None else dec.u * M + dec.j)
        for name, val in controller.diagnostics().items():
            diag.setdefault(name, []).append(val)
    elapsed = time.perf_counter() - t_start
    t_offset = n_warm * T          # plant time runs from the warm-up's start; scenario time from 0
    saved_trace = [(t0 - t_offset, t1 - t_offset, *rest) for t0, t1, *rest in saved_trace]
    return RunResult(scenario=sc.name, controller=controller.name, T=T, diag={k: np.array(v) for k, v in diag.items()},
                     trace=saved_trace, events=tuple(t - t_offset for t in plant.dcm_events[-200:]),
                     periods_per_s=(n_warm + n_rec) / elapsed if elapsed > 0 else float("inf"),
                     min_i_L=float(np.min(cols["i_L"])) if n_rec else 0.0, n_warm=n_warm, **cols)
