"""The spec as the rest of pecgen reads it: typed, immutable dataclasses, one per section
(:mod:`codegen.spec.parse` builds them from the YAML and validates every field)."""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

from codegen import targets
from codegen.errors import SpecError
from codegen.spec.tolerances import Tolerances

Interval = tuple[float, float]


@dataclass(frozen=True)
class Converter:
    """Nominal circuit (DESIGN §2). R_L: inductor DCR, R_C: capacitor ESR, R_load: nominal load."""
    V_in: float
    V_o_ref: float
    L: float
    C: float
    R_load: float
    R_L: float
    R_C: float


@dataclass(frozen=True)
class Envelope:
    """Operating envelope for range analysis; inputs are saturated to it in the generated C."""
    V_in: Interval
    i_L: Interval
    v_C: Interval
    R_load: Interval
    derived: bool


@dataclass(frozen=True)
class Controller:
    """FCS-MPC settings (DESIGN §3, Eq. 22-28)."""
    model: str                  # 'pwm' or 'switched'
    current_term: str           # 'average' (period-average i_L in Eq. 27) or 'sample' (the paper's literal)
    delay_compensation: bool    # predict through the period under way before optimising the next
    duty_set: tuple[float, ...]
    w_v: float                  # 1/V^2
    w_i: float                  # 1/A^2
    lambda_u: float
    lambda_d: float
    lambda_dd: float            # optional (d - d_prev)^2 penalty, not in Eq. 27 (0: the paper's cost)
    lambda_di: float            # 1/A^2, optional (i_L^{k+2} - i_L^{k+1})^2 penalty, not in Eq. 27 (0: the paper's cost)
    beta: float                 # Eq. 25 IIR factor
    estimator_current: str      # 'diode_average' (default) or 'inductor' (the paper's literal Eq. 23)
    dv_max: float               # V: |v_C^k - v_C^{k-1}| is saturated to this in Eq. 23 (ADC glitches)
    k_p: float                  # A/V, outer voltage loop
    k_i: float                  # A/(V s)
    integrator_limit: float     # A
    i_ref_max: float            # A
    d_min: float
    d_max: float
    solver: str = "enumerate"   # 'structured' (a window per u, issue 9; the default where it applies) or 'enumerate'
    solver_window: int = 3      # structured: K duties around the located minimiser
    patterns: tuple[int, ...] = (0, 1)   # the switch states u a period may start in: (0, 1) both, (1,) on-first only
    esr_compensation: bool = False   # v_C^k: the v_o sample less R_C i_L where the diode conducted at the sample
    model_diode: bool = False   # the model knows plant.diode_V_F, diode_R_D and R_on (the paper's does not)
    observer_gain: float = 1.0  # v_C the MPC starts from: prior + K (sample - prior); 1: the sample itself
    fine_band: float = 0.0      # V: within +-fine_band of V_o,ref the outer loop is the fine PI (0: none)
    k_p_fine: float = 0.0       # A/V, the outer loop's proportional gain inside the fine band
    k_i_fine: float = 0.0       # A/(V s), its integral gain there


@dataclass(frozen=True)
class Target:
    name: str
    chip: str
    clock_hz: float
    pwm_clock_hz: float
    unroll: bool = False        # emit the 2M candidates straight-line instead of two loops

    @property
    def device(self) -> targets.Target:
        """What the registry knows of this target: its ADC, cost model, number formats."""
        return targets.get(self.name, "target.name")


@dataclass(frozen=True)
class ADCSpec:
    enabled: bool
    bits: int
    i_L_range: Interval
    v_C_range: Interval
    v_in_range: Interval
    noise_lsb: float
    seed: int
    # the board's sense chains as built (a tolerance sample, sim.tolerance): what each channel
    # reads is gain * x + offset (offset in the channel's unit); the firmware's scaling is nominal
    gains: tuple[float, float, float] = (1.0, 1.0, 1.0)       # i_L, v_C, v_in
    offsets: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Sensor:
    """One measurement's front end (issue 13): the ADC pin it reaches and its scaling,
    V_pin = gain * x + offset; the ADC reads code = V_pin / reference * 2^bits."""
    channel: str                # 'i_L', 'v_C' or 'v_in'
    pin: str                    # ADC module and input, e.g. 'A2' (ADCINA2)
    gain: float                 # V at the pin per A (i_L) or per V (v_C, v_in)
    offset: float               # V at the pin for x = 0
    source_impedance: float     # ohm: the front end's output impedance (sets the ADC's ACQPS)
    # further ADC inputs the same front end is wired to, each on its own module: they convert
    # at the same instant as ``pin`` and the ISR adds their codes, so each conversion's noise
    # averages out (by 1/sqrt(n) for n conversions). ``pin`` alone carries the comparator trip
    # and the health monitor's and identifier's extra samples.
    extra_pins: tuple[str, ...] = ()

    @property
    def module(self) -> str:
        return self.pin[0]

    @property
    def conversions(self) -> int:
        """How many ADC modules convert this channel at the sampling instant."""
        return 1 + len(self.extra_pins)

    @property
    def pins(self) -> tuple[str, ...]:
        return (self.pin,) + self.extra_pins

    @property
    def input(self) -> int:
        return int(self.pin[1:])


@dataclass(frozen=True)
class Sensors:
    reference: float            # V: the ADCs' VREFHI (VREFLO = 0 V)
    comparator_reference: float  # V: the CMPSS DACs' reference (VDDA)
    bits: int
    channels: tuple[Sensor, ...]     # i_L, v_C, v_in
    derived: bool = False       # True: the spec has no sensors section (made from plant.adc's full scales)

    def __getitem__(self, channel: str) -> Sensor:
        return next(s for s in self.channels if s.channel == channel)

    def lsb(self, channel: str) -> float:
        """One ADC count in the channel's own unit (A or V)."""
        return self.reference / (2 ** self.bits * self[channel].gain)

    def full_scale(self, channel: str) -> Interval:
        """The values codes 0 and 2^bits - 1 stand for."""
        s = self[channel]
        lo = -s.offset / s.gain
        return (lo, lo + (2 ** self.bits - 1) * self.lsb(channel))


@dataclass(frozen=True)
class PlantSpec:
    """Plant-only non-idealities: the controller's model does not know them (DESIGN §2)."""
    R_on: float
    rectifier: str              # 'diode' or 'synchronous'
    V_F: float
    R_D: float
    dead_time: float
    computation_delay: bool
    adc: ADCSpec
    sensors: Sensors | None = None   # the ADC front ends; adc's full scales are theirs
    L_saturation: tuple[tuple[float, float], ...] = ()   # ((|i_L| A, L H), ...): a saturating inductor; () linear


@dataclass(frozen=True)
class BaselinePI:
    crossover_hz: float | None      # None ('auto'): the best PI over the envelope's loads (sim.tuning)
    phase_margin_deg: float         # with 'auto', the least margin at every load


@dataclass(frozen=True)
class Scenario:
    name: str
    load: str                   # 'cr' (ohm) or 'cc' (A)
    value: float
    steps: tuple[tuple[float, float], ...]
    vin_steps: tuple[tuple[float, float], ...]
    duration: float
    start: str                  # 'steady': settled at the initial load; 'precharged': i_L = 0,
                                # v_C = V_in - V_F (charged through the diode); 'zero': i_L = v_C = 0
    plant_scale: tuple[tuple[str, float], ...]   # e.g. (('L', 0.8), ('C', 0.7)): plant drift
    description: str
    v_C_stuck: float | None = None   # s: from then on the v_C sensor repeats its last sample (a fault)
    accept: str = "regulate"         # 'regulate': settled, in band, no limit cycle, within ratings; 'protect': within ratings
    v_C_stuck_value: float | None = None   # V: with v_C_stuck, the sensor reads this instead (e.g. 0 V: an open divider)
    L_saturation: tuple[tuple[float, float], ...] | None = None   # the plant's inductor here (None: plant.L_saturation)
    # parameters that change during the run: ((name, ((t, factor), ...)), ...), linear in time (e.g. an ageing capacitor)
    plant_ramp: tuple[tuple[str, tuple[tuple[float, float], ...]], ...] = ()

    def scale_at(self, t: float) -> dict[str, float]:
        """The plant's drift factors at time t: plant_scale, and each ramp interpolated linearly
        between its points and held before the first and after the last."""
        scale = dict(self.plant_scale)
        for name, points in self.plant_ramp:
            value = points[0][1] if t <= points[0][0] else points[-1][1]
            for (t0, f0), (t1, f1) in zip(points, points[1:]):
                if t0 < t <= t1:
                    value = f0 + (f1 - f0) * (t - t0) / (t1 - t0)
            scale[name] = value
        return scale


@dataclass(frozen=True)
class PinnSpec:
    """The PINN (DESIGN §4): architecture, training, data envelope, and how the MPC uses it."""
    enabled: bool
    model: str                  # ONNX path, relative to the spec file
    hidden: tuple[int, ...]
    samples: int
    seed: int
    max_epochs: int
    batch_size: int
    patience: int
    learning_rate: float
    w_d: float                  # Eq. 14 weights: data, physics residual, switch-state output
    w_f: float
    w_u: float
    synthetic_backward: bool    # Eq. 17 bwd step: 2x samples by reverse integration
    update_every: int           # MPC parameter update period, in control periods
    L_range: Interval           # drift factors against the nominal values
    C_range: Interval
    R_L_range: Interval
    R_C_range: Interval
    V_in_range: Interval
    R_range: Interval
    I_cc_range: Interval
    cc_fraction: float
    spec_dir: str = "."
    identifier: IdentifierSpec | None = None

    @property
    def model_path(self) -> Path:
        return Path(self.spec_dir) / self.model

    @property
    def identifier_path(self) -> Path | None:
        return None if self.identifier is None else Path(self.spec_dir) / self.identifier.model


@dataclass(frozen=True)
class IdentifierSpec:
    """The windowed identifier (issue 12, ``pinn/identifier.py``): four ADC samples per
    period, window accumulators, an estimate and a sigma per parameter, a gate. Its network
    is compiled to C (codegen/estimators/identifier.py), and so are its features, from the window's
    sums (codegen/estimators/identifier_features.py)."""
    enabled: bool
    model: str                  # ONNX path, relative to the spec file
    samples_per_period: int     # 4: start, mid-on, turn-off, mid-off (ePWM-triggered SOCs)
    window_periods: int         # on-first periods read per estimate
    physics: str                # "plant": trained with sim/'s losses and tick grid; "model": the CRLB's circuit
    hidden: tuple[int, ...]
    epochs: int
    windows: int                # training windows (400 per operating point)
    seed: int
    every: int = 1              # it reads an on-first period only where the period counter is a multiple of this
                                # (CPU2's budget: docs/pinn.md)


@dataclass(frozen=True)
class Metrics:
    settling_band_pct: float
    steady_window: float


@dataclass(frozen=True)
class Ratings:
    """The hardware's ratings the step protects (issue 11): a trip forces the switch off."""
    i_L_peak: float             # A: over-current trip on the measured i_L (switch / inductor peak)
    v_o_max: float              # V: over-voltage trip on the measured v_C
    v_C_max: float              # V: the output capacitor's rating (>= v_o_max; sim/ checks it)
    uvlo: Interval              # V: under-voltage lockout: off below uvlo[0], on again above uvlo[1]
    retry_after: float | None   # s: an OC/OV trip holds the switch off this long, then retries; None: until init()
    frozen_after: int | None = None   # periods: v_C's sample unchanged this long is a frozen sensor (a trip); None: off


@dataclass(frozen=True)
class Health:
    """The output capacitor's end-of-life criteria (issue 12 item 6a, pinn/health.py)."""
    C_min: float = 0.8              # flag when C falls below this fraction of converter.C
    ESR_max: float = 2.0            # flag when the ESR rises above this multiple of converter.R_C
    window_periods: int = 1024      # periods per estimate (on first or off first)
    every: int = 1                  # the monitor reads one period in this many (the C28x's budget: docs/pinn.md)


@dataclass(frozen=True)
class Spec:
    name: str
    description: str
    converter: Converter
    T_s: float
    controller: Controller
    envelope: Envelope
    target: Target
    source_sha256: str
    plant: PlantSpec | None = None
    baseline_pi: BaselinePI | None = None
    metrics: Metrics | None = None
    scenarios: tuple[Scenario, ...] = ()
    pinn: PinnSpec | None = None
    ratings: Ratings | None = None
    update_every: int = 1       # rates.update_every: the slow task's period, in control periods (1: single rate)
    health: Health = Health()
    pwm_periods: int = 1        # sampling.pwm_periods: PWM (switching) periods per control period (1: the paper's)
    tolerances: Tolerances | None = None   # tolerances: the board's spread (codegen.spec.tolerances; `pecgen sweep`)

    def scenario(self, name: str) -> Scenario:
        for sc in self.scenarios:
            if sc.name == name:
                return sc
        close = difflib.get_close_matches(name, [sc.name for sc in self.scenarios], n=1)
        raise SpecError("--scenario", f"no scenario {name!r} in spec '{self.name}'",
                        f"did you mean '{close[0]}'?" if close else "run `pecgen simulate SPEC --list`")

    @property
    def f_s(self) -> float:
        return 1.0 / self.T_s

    @property
    def T_pwm(self) -> float:
        """One switching period: T_s / sampling.pwm_periods."""
        return self.T_s / self.pwm_periods

    @property
    def f_sw(self) -> float:
        return 1.0 / self.T_pwm

    @property
    def c_prefix(self) -> str:
        return self.name
