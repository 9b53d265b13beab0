"""Output-capacitor health (issue 12, item 6a): C/C_0 and ESR/ESR_0 with end-of-life flags,
from the four ePWM-triggered samples of each period (``sim.plant.Plant.sampling``): start,
mid-on, turn-off and mid-off where the period runs on first; start, mid-off, turn-on and
mid-on where it runs off first.

The physics, per period, with v_o the output's sample (k = R/(R + R_C) ~ 1) in the
topology conducting just before each instant, v_o = v_C + R_C (i_D - i_R). The three
differences of a period's four v_o samples are, **on first**:

* **start to mid-on**: where the previous period ended with the diode conducting, v_o falls by
  its ESR drop R_C i_start as the switch turns on, and the capacitor feeds the load:
      v_mid-on - v_start = -R_C i_start - (i_R / C) tau_0;
* **mid-on to turn-off**: the capacitor alone feeds the load,
      v_turn-off - v_mid-on = -(i_R / C) tau_1;
* **turn-off to mid-off**: the diode conducts, v_o steps up by R_C i_L, and the capacitor
  charges by the diode's current less the load's:
      v_mid-off - v_turn-off = R_C i_mid-off + (1 / C)(i_turn-off + i_mid-off)/2 tau_2 - (i_R / C) tau_2;

and **off first**:

* **start to mid-off**: the diode conducts (v_o steps up by R_C i_start, unless the previous
  period ended with the diode conducting already) and charges the capacitor:
      v_mid-off - v_start = R_C (i_mid-off - c i_start) + (1 / C)(i_start + i_mid-off)/2 tau_0 - (i_R / C) tau_0;
* **mid-off to turn-on**: the same, without a step:
      v_turn-on - v_mid-off = R_C (i_turn-on - i_mid-off) + (1 / C)(i_mid-off + i_turn-on)/2 tau_1 - (i_R / C) tau_1;
* **turn-on to mid-on**: the ESR drop vanishes as the switch turns on:
      v_mid-on - v_turn-on = -R_C i_turn-on - (i_R / C) tau_2.

That is linear in theta = (R_C, 1/C, i_R/C). Their noises share samples (covariance
sigma_v^2 tridiag(-1, 2, -1)). Over a window of periods the monitor solves the generalised
least squares, with a prior on 1/C alone (C within its drift range: the steady ripple
barely shows C; DESIGN §4's CRLB is 47 % over 4,096 periods). It takes R_C and C = 1 / b,
with their standard deviations from the covariance. A start sample after a period that ended
with the switch on, or in DCM, carries no ESR step. A difference over which the diode stopped
(its current below ``I_MIN`` at the end, above it at the start) is left out: the trapezoid
does not hold there. A period without both intervals (the duty 0 or 1) is left out.

Which pattern the MPC settles into depends on its history (docs/simulation.md), so the
monitor reads both: a spec whose MPC runs off first is not left blind."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codegen.core import contract
from codegen.estimators import health as health_codegen
from codegen.pipeline import identifier_hands_over
from codegen.spec.schema import Spec
from sim.controllers import GeneratedMPC

from .identifiability import adc_sigma

I_MIN = contract.HEALTH_I_MIN        # A: a diode current below this carries no ESR step (DCM)
Z_FLAG = contract.HEALTH_Z_FLAG      # a flag's threshold lies this many sigmas from the nominal value
PRIOR_B = contract.HEALTH_PRIOR_B    # relative sigma of the prior on 1/C (the drift range C x[0.7, 1.1])
STEADY = 0.05         # a window whose two halves' mean i_L differ by more than this share is a transient


@dataclass
class HealthEstimate:
    """One window's estimate: ratios to the nominal values, their sigmas, and the flags so far."""
    period: int                 # the period (from the run's start) that closed the window
    C_ratio: float
    C_sigma: float
    ESR_ratio: float
    ESR_sigma: float
    periods: int                # periods used (either switch pattern)
    steady: bool                # the operating point held over the window (its two halves' mean i_L agree)
    C_low: bool = False         # latched: C below health.C_min of nominal
    ESR_high: bool = False      # latched: ESR above health.ESR_max times nominal


@dataclass
class HealthMonitor:
    """Window accumulators (the normal equations of the least squares) and the flags."""
    spec: Spec
    estimates: list[HealthEstimate] = field(default_factory=list)

    def __post_init__(self):
        h, c = self.spec.health, self.spec.converter
        self.window = h.window_periods
        self.C_0, self.R_C_0 = c.C, c.R_C
        self.tick = 1.0 / self.spec.target.pwm_clock_hz
        self.N = contract.pwm_period_ticks(self.spec)
        self.sigma_v = float(adc_sigma(self.spec)[1])
        self.C_low = self.ESR_high = False
        self.first_flag: dict[str, int] = {}
        self._on_first = False            # the last period: on first, so it ended with the switch off
        self._reset()

    def _reset(self) -> None:
        self._A = np.zeros((3, 3))
        self._g = np.zeros(3)
        self._n = 0
        self._i_half = [0.0, 0.0]        # the sum of the start samples' i_L in each half of the window

    def observe(self, samples, d: float, period: int, u: int | None = None) -> None:
        """One period's four samples [(i_L, v_o)] in SI (None: not sampled), its duty and its
        switch pattern ``u`` (1: on first; left out: 1 where there are samples)."""
        u = (1 if samples is not None else 0) if u is None else u
        after_on_first, self._on_first = self._on_first, u == 1
        n_on = round(d * self.N)
        if samples is None or not 0 < n_on < self.N:
            return
        first, second = (n_on, self.N - n_on) if u == 1 else (self.N - n_on, n_on)
        A, g = normal_equations(np.asarray(samples, dtype=float)[None], np.array([(first // 2) * self.tick]),
                                np.array([(first - first // 2) * self.tick]),
                                np.array([(second // 2) * self.tick]), self.sigma_v, np.array([after_on_first]),
                                np.array([u == 1]))
        self._A += A
        self._g += g
        self._i_half[2 * self._n >= self.window] += samples[0][0]
        self._n += 1
        if self._n >= self.window:
            self._estimate(period)
            self._reset()

    def _estimate(self, period: int) -> None:
        esr, esr_sigma, c_ratio, c_sigma = estimate(self._A, self._g, self.C_0, self.R_C_0)
        h = self.spec.health
        # a load step inside the window moves i_R / C, which the fit holds constant, and biases
        # R_C by up to 5 sigma (bench_health on spec/examples/): such a window raises no flag
        i1, i2 = self._i_half
        steady = abs(i2 - i1) <= STEADY * max(abs(i1), abs(i2), I_MIN * self.window / 2)
        if steady and esr > h.ESR_max and (h.ESR_max - 1.0) > Z_FLAG * esr_sigma:
            self.ESR_high = True
            self.first_flag.setdefault("ESR_high", period)
        if steady and c_ratio < h.C_min and (1.0 - h.C_min) > Z_FLAG * c_sigma:
            self.C_low = True
            self.first_flag.setdefault("C_low", period)
        self.estimates.append(HealthEstimate(period, c_ratio, c_sigma, esr, esr_sigma, self._n, steady, self.C_low,
                                             self.ESR_high))


# per subset of a period's three v_o differences kept (bit k: difference k), the inverse of
# their covariance in units of 1 / sigma_v^2, zero-padded (the compiled monitor's, times 12)
_W = health_codegen.W12 / 12.0


def normal_equations(y: np.ndarray, tau0: np.ndarray, tau1: np.ndarray, tau2: np.ndarray, sigma_v: float,
                     start_conducting: np.ndarray, on_first: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The generalised least squares' normal equations (A, g) over periods: ``y`` (n, 4, 2)
    the samples [i_L, v_o] at the start, the middle of the first interval, the switching
    instant and the middle of the second; ``tau0``, ``tau1``, ``tau2`` (n) the times between
    them; ``sigma_v`` the v_o noise; ``start_conducting`` (n) whether the diode conducted
    just before the start sample (the previous period ended off); ``on_first`` (n; default
    all) each period's pattern. The three differences share their noise
    (``_W``); one over which the diode stopped is left out."""
    n = len(y)
    on_first = np.ones(n, dtype=bool) if on_first is None else np.asarray(on_first, dtype=bool)
    i0, i1, i2, i3 = (y[:, k, 0] for k in range(4))
    v0, v1, v2, v3 = (y[:, k, 1] for k in range(4))
    c0 = np.where(np.asarray(start_conducting, dtype=bool) & (i0 >= I_MIN), i0, 0.0)
    zero = np.zeros(n)
    # on first: switch, switch, diode
    X_on = np.stack([np.stack([-c0, zero, -tau0], -1), np.stack([zero, zero, -tau1], -1),
                     np.stack([i3, 0.5 * (i2 + i3) * tau2, -tau2], -1)], 1)
    keep_on = np.stack([np.ones(n, dtype=bool), np.ones(n, dtype=bool), i3 >= I_MIN], -1)
    # off first: diode, diode, switch
    X_off = np.stack([np.stack([i1 - c0, 0.5 * (i0 + i1) * tau0, -tau0], -1),
                      np.stack([i2 - i1, 0.5 * (i1 + i2) * tau1, -tau1], -1),
                      np.stack([-np.where(i2 >= I_MIN, i2, 0.0), zero, -tau2], -1)], 1)
    keep_off = np.stack([(i1 >= I_MIN) | (i0 < I_MIN), (i2 >= I_MIN) | (i1 < I_MIN), np.ones(n, dtype=bool)], -1)
    X = np.where(on_first[:, None, None], X_on, X_off)
    keep = np.where(on_first[:, None], keep_on, keep_off)
    r = np.stack([v1 - v0, v2 - v1, v3 - v2], -1)
    W = _W[keep @ np.array([1, 2, 4])] / sigma_v ** 2
    return np.einsum("nki,nkl,nlj->ij", X, W, X), np.einsum("nki,nkl,nl->i", X, W, r)


def estimate(A: np.ndarray, g: np.ndarray, C_0: float, R_C_0: float) -> tuple[float, float, float, float]:
    """(ESR/ESR_0, its sigma, C/C_0, its sigma) from a window's normal equations, with the
    prior on 1/C (``PRIOR_B``)."""
    b_0 = 1.0 / C_0
    P = np.diag([0.0, 1.0 / (PRIOR_B * b_0) ** 2, 0.0])
    A = A + P
    A[0, 0] += 1e-30                      # a window with no ESR step: a stays unknown, not singular
    cov = np.linalg.inv(A)
    a, b, _ = cov @ (g + P @ np.array([0.0, b_0, 0.0]))
    c_ratio = (1.0 / b) / C_0 if b > 0 else np.inf
    c_sigma = np.sqrt(cov[1, 1]) / b ** 2 / C_0 if b > 0 else np.inf
    return float(a / R_C_0), float(np.sqrt(cov[0, 0]) / R_C_0), float(c_ratio), float(c_sigma)


def crossing_time(sc, name: str, threshold: float) -> float | None:
    """When a scenario's ``plant_ramp`` takes parameter ``name`` (a factor against nominal)
    across ``threshold``, in s from the scenario's start (linear between the ramp's points);
    None where it never does."""
    points = dict(sc.plant_ramp).get(name)
    if not points:
        return None
    for (t0, f0), (t1, f1) in zip(points, points[1:]):
        if (f0 - threshold) * (f1 - threshold) <= 0 and f0 != f1:
            return t0 + (threshold - f0) / (f1 - f0) * (t1 - t0)
    return None


def flag_times(spec: Spec, sc, health: "HealthMonitor", r) -> dict[str, tuple[float | None, float | None]]:
    """Per flag (ESR_high, C_low), when the scenario's plant crossed its threshold and when the
    monitor's flag tripped, in s from the scenario's start (None: never); ``r`` the run's result."""
    h = spec.health
    out = {}
    for flag, key, limit in (("ESR_high", "R_C", h.ESR_max), ("C_low", "C", h.C_min)):
        tripped = health.first_flag.get(flag)
        out[flag] = (crossing_time(sc, key, limit), None if tripped is None else (tripped - r.n_warm) * r.T)
    return out


class MonitoredMPC(GeneratedMPC):
    """The generated step (nominal model) with the health monitor beside it, reading the four
    samples of each period as the firmware does (``sim.loop``): the start is the step's own
    sample (SOC0), the other three the extra SOCs' codes, scaled as the firmware scales them;
    a period whose instants the ADC cannot convert in turn is left out
    (codegen.estimators.health.observable), as the firmware leaves it out."""
    name = "mpc-monitored"
    observes_instants = True
    observes_off_first = True
    observes_codes = True

    def __init__(self, comp, adaptive: bool = False, **kw):
        """``adaptive``: the PINN updates the step, as in the firmware (default: the nominal model)."""
        super().__init__(comp, adaptive=adaptive, **kw)
        self.spec = comp.spec
        self.formats = comp.health          # the compiled monitor (codegen/estimators/health.py) runs beside it

    def reset(self, v_o: float) -> None:
        super().reset(v_o)
        self.health = HealthMonitor(self.spec)
        self.c_health = None if self.formats is None else health_codegen.CMonitor(self.lib, self.spec.c_prefix)
        self.c_windows: list[dict] = []
        self.c_first_flag: dict[str, int] = {}
        self._period = 0

    def _step_iq(self, i_L: int, v_C: int, v_in: int):
        # this period's SOC0 sample, the monitor's start: the first pin's where v_C has several
        self._start = (i_L, v_C) if self.first_iq is None else self.first_iq[:2]
        return super()._step_iq(i_L, v_C, v_in)

    def _as_iq(self, samples) -> tuple[list[int], list[int]]:
        """The four samples in the step's IQ formats: the start the step's, the others from
        their codes (sim.loop passes codes where the ADC model is on; off, their exact values,
        rounded)."""
        f = self.formats
        if self.spec.plant.adc.enabled:
            rest = [(self.scales[0].iq(a), self.scales[1].iq(b)) for a, b in samples[1:]]
        else:
            rest = [(int(np.floor(a * 2.0 ** f.q_i + 0.5)), int(np.floor(b * 2.0 ** f.q_v + 0.5))) for a, b in samples[1:]]
        pairs = [self._start] + rest
        return [a for a, _ in pairs], [b for _, b in pairs]

    def observe(self, samples, d: float, v_in: float, u: int = 1) -> None:
        super().observe(samples, d, v_in, u)            # another observer of the same samples (firmware_twin)
        self._period += 1
        u_prev = int(self.health._on_first)     # the period before this one ran on first
        f = self.formats                                # None: not a diode stage, nothing sampled
        n_on = 0 if f is None else round(d * f.ticks)
        if self._period % self.spec.health.every:      # health.every: read one period in so many
            samples = None                              # (its pattern still counts for the next)
        elif f is None or (samples is not None and not health_codegen.observable(f, u, n_on)):
            samples = None                              # instants closer than the ADC converts
        i = v = None
        if samples is not None:
            i, v = self._as_iq(samples)
            samples = [(a / 2.0 ** f.q_i, b / 2.0 ** f.q_v) for a, b in zip(i, v)]   # what the C reads, in SI
        self.health.observe(samples, d, self._period, u)
        if self.c_health is not None and i is not None:
            out = self.c_health.observe(i, v, n_on, u, u_prev)
            if out is not None:
                self.c_windows.append(out)
                for flag in ("ESR_high", "C_low"):
                    if out[flag]:
                        self.c_first_flag.setdefault(flag, self._period)

    def compiled_agreement(self) -> dict:
        """The compiled monitor against the float one over the run: its windows, whether its
        flags tripped in the same periods, and its largest ESR difference in the float sigmas."""
        q = 2.0 ** health_codegen.Q_OUT
        return {"windows": len(self.c_windows),
                "same_windows": len(self.c_windows) == len(self.health.estimates),
                "same_flags": self.c_first_flag == self.health.first_flag,
                "max_esr_dev_sigma": max((abs(c["ESR_ratio"] / q - e.ESR_ratio) / e.ESR_sigma
                                          for c, e in zip(self.c_windows, self.health.estimates)), default=0.0)}

    def summary(self) -> dict:
        """The monitor's last estimate and its flags, for ``pecgen simulate``."""
        h, e = self.health, (self.health.estimates[-1] if self.health.estimates else None)
        c = self.c_windows[-1] if self.c_windows else None
        q = 2.0 ** health_codegen.Q_OUT
        return {"windows": len(h.estimates), "C_low": h.C_low, "ESR_high": h.ESR_high,
                "first_flag_period": dict(h.first_flag),
                "compiled": None if self.c_health is None else {
                    "windows": len(self.c_windows), "first_flag_period": dict(self.c_first_flag),
                    "last": None if c is None else {k: c[k] / q for k in ("C_ratio", "C_sigma", "ESR_ratio", "ESR_sigma")}},
                "last": None if e is None else {"C_ratio": e.C_ratio, "C_sigma": e.C_sigma,
                                                "ESR_ratio": e.ESR_ratio, "ESR_sigma": e.ESR_sigma}}

    def diagnostics(self) -> dict:
        out = super().diagnostics()
        out["C_low"] = float(self.health.C_low)
        out["ESR_high"] = float(self.health.ESR_high)
        return out


def firmware_twin(comp) -> MonitoredMPC:
    """The SIL monitor beside the step that the generated firmware runs: the PINN applied
    (``MonitoredMPC(adaptive=True)``), or, where CPU2 hands the identifier's L to the step,
    that hand-over (sim.firmware.IdentifierTwin) under the monitor. Its decisions and its
    compiled monitor's windows must equal the firmware's."""
    from sim.firmware import IdentifierTwin
    if not identifier_hands_over(comp):
        return MonitoredMPC(comp, adaptive=True)

    class MonitoredIdentifierTwin(MonitoredMPC, IdentifierTwin):
        name = "mpc-monitored-identified"
    return MonitoredIdentifierTwin(comp)


def factory(spec, comp, impl: str) -> MonitoredMPC:
    """``pecgen simulate --controller mpc-monitored``."""
    from codegen.errors import PecgenError
    if impl != "c":
        raise PecgenError("--controller mpc-monitored runs the generated step: drop --impl")
    if comp.health is None:
        raise PecgenError("--controller mpc-monitored: this design has no capacitor health monitor (it needs "
                          "plant.rectifier: diode and converter.R_C > 0); fix: give both, or run --controller mpc")
    return MonitoredMPC(comp)
