"""The windowed identifier (issue 12, items 2 and 3): a network that estimates L, C, R, R_L and
R_C, with a standard deviation for each, from a window of four ADC samples per period.

The CRLB (pinn/identifiability.py) says one period-start sample per period carries nothing
about any parameter, and four ePWM-triggered samples per period (start, mid-on, turn-off,
mid-off) make L and R observable within tens to hundreds of periods. So:

* **Input: window accumulators.** Over a window of N periods the firmware keeps running sums
  of each of the 8 samples per period y_j (4 instants x [i_L, v_o]), of d_k y_j and of k y_j,
  and of d and d^2. From them come the window means, the slope of each sample against the
  duty (the MPC's dither) and its change over the window (a transient), the duty's mean and
  spread, V_in and ln N (the noise on a mean falls as 1/sqrt N; the network learns how
  much). Two physics guesses, from the means and the lossless circuit, are features too:
  L from the on-interval rise V_in d T / (i_off - i_start), and R from the power balance
  with the diode current of a triangular (DCM) or trapezoidal off-interval current.
* **Output: ln(theta / theta_0) and ln sigma** per parameter (theta_0 the spec's nominal
  values; for L and R the network learns the correction to its physics guess). The loss is
  the Gaussian negative log-likelihood, so sigma is a calibrated confidence: on held-out
  windows the standardised errors have unit spread.
* **Gating** (``Gate``): an estimate is taken where its sigma is below the parameter's
  threshold; otherwise the last taken value is held, so an idle converter never pulls an
  estimate back to the prior.

Training data: windows of the exact switched model (the CRLB's and the baselines' model, so
the comparison is on the same physics; with ``physics: plant``, the plant's losses and tick
grid too): a held duty, the MPC's dither between the two duties around d_ss, or a closed
loop's several duties with periods left out; some start off the orbit (a transient); over the
PINN's drift ranges, V_in and load envelope, with the CRLB's ADC noise on every sample.
"""
from __future__ import annotations

import copy
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from codegen.core import contract
from codegen.errors import PecgenError
from codegen.spec import formulas as design
from codegen.spec.schema import Spec
from sim.loop import ADC
from sim.plant import Load, Plant
from sim.tuning import periodic_steady_state, plant_params

from . import baselines
from . import identifiability as I

PARAMS = I.PARAMS
N_SAMPLES = len(I.INSTANTS) * 2          # per period: 4 instants x [i_L, v_o]
SAMPLE_NAMES = [f"{ch}_{inst}" for inst in I.INSTANTS for ch in ("i_L", "v_o")]
FEATURE_NAMES = ([f"mean_{s}" for s in SAMPLE_NAMES] + [f"duty_slope_{s}" for s in SAMPLE_NAMES]
                 + [f"change_{s}" for s in SAMPLE_NAMES]
                 + ["d_mean", "d_spread", "V_in", "ln_N", "ln_L_guess", "ln_R_guess", "R_L_guess",
                    "R_C_guess"])
GUESS = {"L": FEATURE_NAMES.index("ln_L_guess"), "R": FEATURE_NAMES.index("ln_R_guess")}
PERIODS = (64, 8192)                     # training windows, log-uniform (to 4,096: R there 0.13 to 0.38 % off)
EXCITATIONS = ("steady", "dither", "mpc")  # in turn over the operating points
TRANSIENT_FRACTION = 0.3                 # windows that start off the orbit
LOAD_SPREAD = 0.2                        # a window's load: R exp(u), u uniform on +-this, R the point's
# the absolute targets: an estimate is taken where its sigma is below these
THRESHOLDS = contract.IDENTIFIER_GATE
LIMIT = np.array([THRESHOLDS[p] for p in PARAMS])


@dataclass(frozen=True)
class IdentifierConfig:
    batches: int = 400                   # operating points; each gives `per_batch` windows
    per_batch: int = 100                 # (100 x 400 left R at 4,096 periods 0.08 to 0.34 % off)
    hidden: tuple[int, ...] = (64, 64)
    epochs: int = 500
    batch_size: int = 256
    learning_rate: float = 3e-3          # the one-cycle schedule's peak
    seed: int = 0
    physics: str = "model"               # "model": the controller's circuit (the CRLB's); "plant":
                                         # with sim/'s R_on, R_D, V_F and the ePWM's tick grid

    @staticmethod
    def of(spec: Spec, windows: int | None = None, epochs: int | None = None) -> "IdentifierConfig":
        """The spec's ``pinn.identifier`` (``windows`` and ``epochs`` override it)."""
        s = spec.pinn.identifier
        if s is None:
            raise PecgenError("the spec has no pinn.identifier section; fix: add 'identifier: {}' under 'pinn:' "
                              "(defaults: 4 samples per period, 256-period windows, plant physics)")
        per = IdentifierConfig.per_batch
        return IdentifierConfig(batches=max(1, (windows or s.windows) // per), per_batch=per, hidden=s.hidden,
                                epochs=epochs or s.epochs, seed=s.seed, physics=s.physics)


# --- data ------------------------------------------------------------------------------------

def _closed_loop(rng: np.random.Generator, duties: np.ndarray, d0: float, periods: int) -> np.ndarray:
    """A closed loop's duty sequence: first-order sigma-delta around d0 with a random
    quantiser input, so that it uses several duties of D (as the MPC does) and still
    averages d0."""
    step = float(np.median(np.diff(duties))) if len(duties) > 1 else 0.0
    acc, d = 0.0, np.empty(periods)
    for k in range(periods):
        want = d0 + acc + rng.uniform(-1.5, 1.5) * step
        pick = duties[np.argmin(np.abs(duties - want))]
        acc += d0 - pick
        d[k] = pick
    return d


def mid_off_offset(d: np.ndarray, ticks: int | None) -> np.ndarray:
    """Per period, the time from turn-off to the mid-off sample, as a fraction of the period:
    half the off-time, or on the ePWM's tick grid (``ticks`` per period) the instant
    (ticks - n_on) // 2 ticks after turn-off (``Circuit.window``)."""
    d = np.asarray(d, dtype=float)
    if ticks is None:
        return (1.0 - d) / 2
    return ((ticks - np.round(d * ticks).astype(int)) // 2) / ticks


def accumulate(y: np.ndarray, d: np.ndarray, k: np.ndarray | None = None,
               ticks: int | None = None) -> dict[str, np.ndarray]:
    """The window's running sums, as firmware keeps them: y (n, N, 4, 2) samples, d (N,) and
    each sample's period k from the window's start (default 0 .. N-1; a window that skips
    periods gives their indices); ``ticks`` the tick grid of the mid-off instant
    (``mid_off_offset``)."""
    yy = y.reshape(len(y), len(d), N_SAMPLES)
    k = np.arange(len(d), dtype=float) if k is None else np.asarray(k, dtype=float)
    return {"N": np.float64(len(d)), "s_d": d.sum(), "s_dd": (d * d).sum(), "s_k": k.sum(), "s_kk": (k * k).sum(),
            "s_h": mid_off_offset(d, ticks).sum(),
            "s_y": yy.sum(1), "s_dy": np.einsum("k,nkj->nj", d, yy), "s_ky": np.einsum("k,nkj->nj", k, yy)}


def features(spec: Spec, acc: dict[str, np.ndarray], V_in: float, T: float,
             losses: I.Losses | None = None) -> np.ndarray:
    """The network's input (FEATURE_NAMES) from the accumulators of ``accumulate``; T the
    PWM period, ``losses`` those of the circuit the samples come from (default
    ``guess_losses``)."""
    N = acc["N"]
    nom = I.nominal_parameters(spec)
    m = acc["s_y"] / N
    d_mean = acc["s_d"] / N
    d_var = max(acc["s_dd"] / N - d_mean ** 2, 0.0)
    k_mean = acc["s_k"] / N
    k_var = acc["s_kk"] / N - k_mean ** 2
    cov_d = acc["s_dy"] / N - d_mean * m
    cov_k = acc["s_ky"] / N - k_mean * m
    duty_slope = cov_d / math.sqrt(d_var) if d_var > 1e-12 else np.zeros_like(m)     # per unit spread of d
    change = cov_k / k_var * N if k_var > 0 else np.zeros_like(m)                     # over the window
    i_start, i_mid_on, i_off, i_mid_off = m[:, 0], m[:, 2], m[:, 4], m[:, 6]
    v_o = m[:, 3::2].mean(1)
    rise = np.maximum(i_off - i_start, 1e-3)
    los = guess_losses(spec) if losses is None else losses
    h_mean = acc["s_h"] / N
    L_guess, R_L_guess, flows = two_slope(spec, rise, i_mid_on, i_off, i_mid_off, m[:, 7], duty_slope[:, 6], V_in,
                                          d_mean, h_mean, T, los)
    R_guess = diode_R(spec, L_guess, R_L_guess, i_off, v_o, V_in, d_mean, T, los)
    R_C_guess = esr_R_C(spec, i_off, i_mid_off, m[:, 7] - m[:, 5], v_o / R_guess, h_mean, T, flows)
    one = np.ones((len(m), 1))
    return np.concatenate([m, duty_slope, change, d_mean * one, math.sqrt(d_var) * one, V_in * one,
                           math.log(N) * one, np.log(L_guess / nom[0])[:, None], np.log(R_guess / nom[2])[:, None],
                           R_L_guess[:, None], R_C_guess[:, None]], 1)


def diode_R(spec: Spec, L, R_L_ratio, i_off, v_o, V_in: float, d_mean: float, T: float, los: I.Losses):
    """The physics guess of R: the power balance v_o / R = the diode's mean current, a triangle
    (DCM) or a trapezoid (CCM) falling from i_off at (v_o - V_in + V_F + (R_L + R_D + R_C0) i) / L,
    with R_L from the two slopes and i the fall's mean current, (i_off + i_end) / 2, found in
    contract.R_GUESS_PASSES passes from i_end = 0 (i_end 0 where the current stops within the
    off time; the drive held at 0.1 V or more)."""
    r_fall = R_L_ratio * spec.converter.R_L + (los.R_D + spec.converter.R_C)
    t_off = (1 - d_mean) * T
    i_end = np.zeros_like(i_off)
    for _ in range(contract.R_GUESS_PASSES):
        dv = np.maximum(v_o - V_in + los.V_F + r_fall * 0.5 * (i_off + i_end), 0.1)
        i_end = np.maximum(i_off - dv * t_off / L, 0.0)          # 0 where the current stops (DCM)
    t_fall = np.minimum(L * i_off / dv, t_off)
    i_diode = 0.5 * (i_off + i_end) * t_fall / T
    return v_o / np.maximum(i_diode, 1e-3)


def guess_losses(spec: Spec) -> I.Losses:
    """The losses the physics guesses (L, R_L, R) account for by default: the plant's where
    the spec's identifier trains with ``physics: plant``, else none."""
    return I.Losses(*contract.identifier_losses(spec))


def two_slope(spec: Spec, rise, i_mid_on, i_off, i_mid_off, v_mid_off, slope_mid_off, V_in: float, d_mean: float,
              h_mean: float, T: float, los: I.Losses):
    """The physics guesses of L and of R_L / R_L0 from the window's means (DCM or CCM), and
    where the two slopes apply (``flows``).

    Where the current still flows at the mid-off sample in every period (its mean less three
    times its spread with the duty above a tenth of the rise), the on and off slopes give L
    and R_L together, so R_L's unknown drop does not bias L:
    L s_on + R_L i_a = V_in - R_on i_a and L s_off + R_L i_b = V_in - R_D i_b - V_F - v_b,
    with s_on = rise / (d T), s_off = (i_mid_off - i_off) / (h T), i_a the mid-on current,
    i_b the mean of the turn-off and mid-off currents and v_b the output there (the mid-off
    sample plus R_C0 (i_b - i_mid_off)). Elsewhere, the lossless on-interval rise
    V_in d T / rise for L, and 1 for R_L / R_L0 (no information). R_L / R_L0 is saturated to
    contract.R_L_GUESS_RANGE: near a small determinant it is noise."""
    L_rise = V_in * d_mean * T / rise
    fall = i_mid_off - i_off
    i_b = 0.5 * (i_off + i_mid_off)
    v_b = v_mid_off + spec.converter.R_C * (i_b - i_mid_off)
    r1 = V_in - los.R_on * i_mid_on
    r2 = V_in - los.R_D * i_b - los.V_F - v_b
    den = rise * i_b * h_mean - fall * i_mid_on * d_mean
    flows = ((i_mid_off - contract.TWO_SLOPE_SPREADS * np.abs(slope_mid_off) > contract.TWO_SLOPE_FLOOR * rise)
             & (den > 0))
    safe = np.where(flows, den, 1.0)
    L_two = T * (r1 * i_b - r2 * i_mid_on) * d_mean * h_mean / safe
    R_L_two = np.clip((r2 * rise * h_mean - r1 * fall * d_mean) / safe / spec.converter.R_L, *contract.R_L_GUESS_RANGE)
    return np.where(flows, L_two, L_rise), np.where(flows, R_L_two, 1.0), flows


def esr_R_C(spec: Spec, i_off, i_mid_off, v_step, i_R, h_mean: float, T: float, flows):
    """The physics guess of R_C / R_C0: from turn-off (the switch's topology: v_o = k v_C) to
    mid-off (the diode's: k (v_C + R_C i)), v_o rises by ``v_step`` = R_C i_mid-off plus
    what the capacitor gained, ((i_off + i_mid-off) / 2 - i_R) h T / C0 (k = R / (R + R_C)
    taken as 1: 5e-5 at 100 ohm). Where the current does not flow at mid-off in every period
    (``flows`` false), 1; saturated to contract.R_C_GUESS_RANGE."""
    c = spec.converter
    gained = (0.5 * (i_off + i_mid_off) - i_R) * h_mean * T / c.C
    R_C = (v_step - gained) / np.where(flows, i_mid_off, 1.0) / c.R_C
    return np.where(flows, np.clip(R_C, *contract.R_C_GUESS_RANGE), 1.0)


@dataclass
class Windows:
    X: np.ndarray            # (n, len(FEATURE_NAMES)) features
    theta: np.ndarray        # (n, 5) true L, C, R, R_L, R_C
    y: np.ndarray | None = None          # (n, N, 4, 2) noisy samples (kept only when asked)
    window: I.Window | None = None
    p: np.ndarray | None = None          # (n, 8) the full truth, as identifiability.nominal_parameters


@dataclass(frozen=True)
class Circuit:
    """What the windows are simulated with: the PWM period, the duty grid, the losses."""
    T: float
    ticks: int | None                    # the ePWM's period in ticks (None: continuous duties)
    losses: I.Losses

    @staticmethod
    def of(spec: Spec, physics: str) -> "Circuit":
        if physics == "model":
            return Circuit(spec.T_s, None, I.Losses())
        if physics == "plant":
            p = plant_params(spec)
            return Circuit(p.period_ticks * p.tick, p.period_ticks, I.Losses.of_plant(spec))
        raise ValueError(f"physics: 'model' or 'plant', not {physics!r}")

    def window(self, d: np.ndarray) -> I.Window:
        """The duties on the tick grid, and the mid-off instant the ePWM can trigger."""
        if self.ticks is None:
            return I.Window(d, np.zeros(len(d), dtype=bool))
        n_on = np.round(d * self.ticks).astype(int)
        n_off = self.ticks - n_on

        def half(n):                      # the instant n // 2 ticks into an interval of n ticks
            return np.where(n > 0, (n // 2) / np.maximum(n, 1), 0.5)
        return I.Window(n_on / self.ticks, np.zeros(len(d), dtype=bool), half(n_on), half(n_off))


def _operating_point(spec: Spec, rng: np.random.Generator, periods: int, kind: str, V_in: float | None,
                     R: float | None) -> tuple[float, float, np.ndarray]:
    """V_in, the load R (default: drawn from the PINN's envelope) and the duty pattern
    (``steady``: the duty of D nearest d_ss, held; ``dither``: the two around it; ``mpc``:
    several, as a closed loop uses them)."""
    cfg, c = spec.pinn, spec.converter
    D = np.array(sorted(spec.controller.duty_set))
    V_in = rng.uniform(*cfg.V_in_range) if V_in is None else V_in
    R = math.exp(rng.uniform(*np.log(cfg.R_range))) if R is None else R
    d0 = float(design.steady_state_duty(V_in, c.V_o_ref, R, c.R_L, c.R_C))
    if kind == "steady":
        d = np.full(periods, D[np.argmin(abs(D - d0))])
    elif kind == "dither":
        d = I.dither(D, d0, periods)
    elif kind == "mpc":
        d = _closed_loop(rng, D, d0, periods)
    else:
        raise ValueError(f"unknown excitation {kind!r}")
    return V_in, R, d


def drift_ranges(spec: Spec) -> tuple:
    """Per parameter of PARAMS, the drift range the windows draw it from uniformly (factors of
    the nominal value), None for R (the operating point's, spread by LOAD_SPREAD)."""
    cfg = spec.pinn
    return cfg.L_range, cfg.C_range, None, cfg.R_L_range, cfg.R_C_range


def drift_prior(spec: Spec, R: float) -> tuple[np.ndarray, np.ndarray]:
    """The identifier's own prior, as an EKF's: the training distribution's centre and spread
    per parameter (pinn.identifier.windows draws each uniformly over its drift_ranges, and R
    as the operating point's times exp(u), u uniform on +-LOAD_SPREAD). Returns
    (mean (5,), sigma (5,)) in absolute units."""
    nom = I.nominal_parameters(spec)
    mean, sd = np.empty(5), np.empty(5)
    for j, rng in enumerate(drift_ranges(spec)):
        if rng is None:                      # R exp(u), u uniform on +-a: E[e^u] and E[e^2u]
            a = LOAD_SPREAD
            m1, m2 = np.sinh(a) / a, np.sinh(2 * a) / (2 * a)
            mean[j], sd[j] = R * m1, R * np.sqrt(m2 - m1 ** 2)
        else:
            lo, hi = nom[j] * rng[0], nom[j] * rng[1]
            mean[j], sd[j] = (lo + hi) / 2, (hi - lo) / np.sqrt(12)
    return mean, sd


def windows(spec: Spec, rng: np.random.Generator, n: int, periods: int, kind: str, V_in: float | None = None,
            R: float | None = None, theta: np.ndarray | None = None, transient: bool | None = None,
            keep_samples: bool = False, physics: str = "model") -> Windows:
    """n windows of one operating point (``_operating_point``): theta is drawn per window
    from the drift ranges (or given), each window starts on its own orbit (or, ``transient``,
    3 % off it in v_C) and gets its own noise (the CRLB's Gaussian model). An ``mpc`` window
    also leaves out up to 60 % of its periods, as a loop that applies off-first periods too
    does (``pinn/online.py``)."""
    circuit = Circuit.of(spec, physics)
    V_in, R, d = _operating_point(spec, rng, periods, kind, V_in, R)
    win = circuit.window(d)
    nom = I.nominal_parameters(spec)
    p = np.zeros((n, 8))
    if theta is None:
        for j, drift in enumerate(drift_ranges(spec)):
            p[:, j] = (R * np.exp(rng.uniform(-LOAD_SPREAD, LOAD_SPREAD, n)) if drift is None
                       else nom[j] * rng.uniform(*drift, n))
    else:
        p[:, :5] = theta
    p[:, 7] = p[:, 2]
    x0 = np.stack([np.full(n, spec.converter.V_o_ref ** 2 / V_in) / p[:, 2], np.full(n, spec.converter.V_o_ref)], -1)
    p[:, 5:7] = I.periodic_orbits(p, float(win.d.mean()), V_in, circuit.T, x0, circuit.losses)
    if transient if transient is not None else rng.random() < TRANSIENT_FRACTION:
        p[:, 6] *= rng.uniform(0.97, 1.03, n)
    y, _ = I.simulate(p, win, V_in, circuit.T, circuit.losses)
    y = y + rng.standard_normal(y.shape) * I.adc_sigma(spec)
    keep = np.ones(periods, dtype=bool)
    if kind == "mpc":
        keep = rng.random(periods) >= rng.uniform(0.0, 0.6)
        keep[0] = True
    X = features(spec, accumulate(y[:, keep], win.d[keep], np.flatnonzero(keep), circuit.ticks), V_in, circuit.T,
                 circuit.losses)
    return Windows(X, p[:, :5].copy(), y if keep_samples else None, win, p)


def plant_windows(spec: Spec, rng: np.random.Generator, n: int, periods: int, kind: str,
                  V_in: float | None = None, R: float | None = None, scale: dict[str, float] | None = None,
                  warmup: int = 8) -> Windows:
    """n windows from sim/'s switching plant (``Plant.sampling``: its losses, the tick
    grid) read through the ADC model (12-bit quantiser, the spec's noise), at one operating
    point with the plant's parameters scaled by ``scale``, each from the periodic steady
    state of the held or mean duty after ``warmup`` periods: the transfer from the
    simulated circuit the identifier trained on to the plant the loop runs against."""
    V_in, R, d = _operating_point(spec, rng, periods, kind, V_in, R)
    p = plant_params(spec, scale, v_in=V_in)
    load = Load("cr", R)
    n_on = np.round(d * p.period_ticks).astype(int)
    adc = ADC(spec.plant.adc, 0)
    y = np.empty((n, periods, len(I.INSTANTS), 2))
    x0 = periodic_steady_state(p, load, int(round(n_on.mean())))
    for w in range(n):
        plant = Plant(p, load, float(x0[0]), float(x0[1]))
        plant.sampling = True
        for _ in range(warmup):
            plant.period(1, int(n_on[0]))
        noise = rng.standard_normal((periods, len(I.INSTANTS), 2)) * spec.plant.adc.noise_lsb
        for k in range(periods):
            plant.period(1, int(n_on[k]))
            y[w, k] = adc.instants(plant.samples, noise[k])
    theta = np.tile([p.L, p.C, R, p.R_L, p.R_C], (n, 1))
    X = features(spec, accumulate(y, n_on / p.period_ticks, ticks=p.period_ticks), V_in, p.period_ticks * p.tick,
                 I.Losses.of_plant(spec))
    return Windows(X, theta)


def training_windows(spec: Spec, cfg: IdentifierConfig, progress: bool = False) -> Windows:
    rng = np.random.default_rng(cfg.seed)
    Xs, ths = [], []
    for b in tqdm(range(cfg.batches), desc="identifier data", unit="point", file=sys.stderr, disable=not progress,
                  leave=False):
        N = int(2 ** rng.uniform(*np.log2(PERIODS)))
        w = windows(spec, rng, cfg.per_batch, N, EXCITATIONS[b % len(EXCITATIONS)], physics=cfg.physics)
        Xs.append(w.X)
        ths.append(w.theta)
    return Windows(np.concatenate(Xs), np.concatenate(ths))


# --- the network -----------------------------------------------------------------------------

def targets(spec: Spec, X: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """ln(theta / theta_0), less the physics guess for L and R."""
    z = np.log(theta / I.nominal_parameters(spec)[:5])
    for name, col in GUESS.items():
        z[:, PARAMS.index(name)] -= X[:, col]
    return z


def mlp(n_in: int, hidden: tuple[int, ...]) -> nn.Sequential:
    """tanh hidden layers, a linear output: [mean (5), ln sigma (5)], trained on standardised
    features and targets."""
    layers: list[nn.Module] = []
    width = n_in
    for h in hidden:
        layers += [nn.Linear(width, h), nn.Tanh()]
        width = h
    layers.append(nn.Linear(width, 2 * len(PARAMS)))
    return nn.Sequential(*layers).double()


class Identifier(nn.Module):
    """The exported graph, features (SI) -> [ln(theta / theta_0) (5), ln sigma (5)]: the
    trained MLP with its standardisation folded into the first and last layers, plus the
    physics guesses routed to the L and R outputs (Gemm, Tanh and Add only)."""

    def __init__(self, net: nn.Sequential, mu: np.ndarray, sd: np.ndarray, zm: np.ndarray, zs: np.ndarray):
        super().__init__()
        self.net = copy.deepcopy(net)
        k = len(PARAMS)
        first, last = self.net[0], self.net[-1]
        with torch.no_grad():
            W = first.weight / torch.tensor(sd)
            first.weight.copy_(W)
            first.bias.sub_(W @ torch.tensor(mu))
            scale = torch.tensor(np.r_[zs, np.ones(k)])
            last.weight.mul_(scale[:, None])
            last.bias.copy_(last.bias * scale + torch.tensor(np.r_[zm, np.log(zs)]))
        self.guess = nn.Linear(len(mu), 2 * k, bias=False).double()
        with torch.no_grad():
            self.guess.weight.zero_()
            for name, col in GUESS.items():
                self.guess.weight[PARAMS.index(name), col] = 1.0

    def forward(self, x):
        return self.net(x) + self.guess(x)


def nll(out: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """Gaussian negative log-likelihood of standardised targets z under (mean, ln sigma)."""
    k = len(PARAMS)
    mean, log_sigma = out[:, :k], out[:, k:].clamp(-20, 5)
    return (0.5 * ((z - mean) * torch.exp(-log_sigma)) ** 2 + log_sigma).mean()


@dataclass
class TrainedIdentifier:
    model: Identifier
    config: IdentifierConfig
    nominal: np.ndarray                   # theta_0
    seconds: dict[str, float]
    val: dict = field(default_factory=dict)
    feature_lo: np.ndarray | None = None  # each feature's range over the training windows
    feature_hi: np.ndarray | None = None

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(theta (n, 5) SI, sigma (n, 5) relative) for features X."""
        with torch.no_grad():
            return _estimates(self.model(torch.tensor(X, dtype=torch.float64)).numpy(), self.nominal)


def _estimates(out: np.ndarray, nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The network's [ln(theta / theta_0), ln sigma] as (theta SI, sigma relative)."""
    k = len(PARAMS)
    return nominal * np.exp(out[:, :k]), np.exp(out[:, k:])


identifier_hash = contract.identifier_hash       # the model's tie to its design (codegen.core.contract)


def export(spec: Spec, ident: "TrainedIdentifier", path) -> float:
    """Write the ONNX (stamped with ``identifier_hash`` and the features' training ranges,
    which the fixed-point C saturates to: codegen/estimators/identifier.py), check it with
    onnxruntime, return max |onnxruntime - torch|."""
    import json

    import onnx

    from .train import export_onnx
    X = windows(spec, np.random.default_rng(0), 16, 128, "dither", physics=ident.config.physics).X
    err = export_onnx(ident.model, path, X, identifier_hash(spec))
    model = onnx.load(str(path))
    bounds = [[n, float(lo), float(hi)] for n, lo, hi in zip(FEATURE_NAMES, ident.feature_lo, ident.feature_hi)]
    onnx.helper.set_model_props(model, {contract.SPEC_HASH_KEY: identifier_hash(spec),
                                        contract.FEATURE_BOUNDS_KEY: json.dumps(bounds)})
    onnx.save(model, str(path))
    return err


class OnnxIdentifier:
    """A trained identifier read back from its ONNX file and run with onnxruntime (what the
    loop uses: ``pecgen simulate --controller mpc-identified``)."""

    def __init__(self, spec: Spec, path=None):
        from pathlib import Path

        import onnx
        import onnxruntime as ort
        path = Path(path or spec.pinn.identifier_path)
        if not path.exists():
            raise PecgenError(f"{path}: no identifier model; fix: pecgen train SPEC --identifier")
        meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
        want = identifier_hash(spec)
        if meta.get(contract.SPEC_HASH_KEY) != want:
            raise PecgenError(f"{path}: the identifier was trained for another design "
                              f"({meta.get(contract.SPEC_HASH_KEY)} != {want}); fix: pecgen train SPEC --identifier "
                              "--force")
        self.session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        self.config = IdentifierConfig.of(spec)
        self.nominal = I.nominal_parameters(spec)[:5]

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _estimates(self.session.run(None, {"window": np.asarray(X, dtype=np.float64)})[0], self.nominal)


def train(spec: Spec, cfg: IdentifierConfig = IdentifierConfig(), progress: bool = False) -> TrainedIdentifier:
    """Generate the windows, train (Adam, one-cycle schedule, float64, seeded and
    deterministic), and report the held-out (15 %) errors and calibration."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)          # bit-reproducible whatever else the machine runs (and as fast: small matrices)
    try:
        return _train(spec, cfg, progress)
    finally:
        torch.set_num_threads(threads)


def _train(spec: Spec, cfg: IdentifierConfig, progress: bool) -> TrainedIdentifier:
    torch.manual_seed(cfg.seed)
    torch.use_deterministic_algorithms(True)
    t0 = time.perf_counter()
    data = training_windows(spec, cfg, progress)
    t_data = time.perf_counter() - t0
    Z = targets(spec, data.X, data.theta)
    idx = np.random.default_rng(cfg.seed).permutation(len(Z))
    n_tr = int(0.85 * len(Z))
    tr, va = idx[:n_tr], idx[n_tr:]
    mu, sd = data.X[tr].mean(0), data.X[tr].std(0)
    sd[sd < 1e-12] = 1.0
    zm, zs = Z[tr].mean(0), Z[tr].std(0)
    Xt, Zt = torch.tensor((data.X - mu) / sd), torch.tensor((Z - zm) / zs)
    net = mlp(data.X.shape[1], cfg.hidden)
    # foreach: the same arithmetic per parameter (bit for bit), fewer Python calls per step
    opt = torch.optim.Adam(net.parameters(), cfg.learning_rate / 3, foreach=True)
    steps = (n_tr + cfg.batch_size - 1) // cfg.batch_size
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.learning_rate, total_steps=cfg.epochs * steps)
    gen = torch.Generator().manual_seed(cfg.seed)
    bar = tqdm(total=cfg.epochs, desc="identifier training", unit="epoch", file=sys.stderr, disable=not progress,
               leave=False)
    for _ in range(cfg.epochs):
        perm = torch.tensor(tr)[torch.randperm(n_tr, generator=gen)]
        for i in range(0, n_tr, cfg.batch_size):
            b = perm[i:i + cfg.batch_size]
            opt.zero_grad()
            loss = nll(net(Xt[b]), Zt[b])
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            opt.step()
            sched.step()
        bar.update()
    bar.close()
    t_train = time.perf_counter() - t0 - t_data
    out = TrainedIdentifier(Identifier(net, mu, sd, zm, zs).eval(), cfg, I.nominal_parameters(spec)[:5],
                            {"data": round(t_data, 1), "training": round(t_train, 1)},
                            feature_lo=data.X.min(0), feature_hi=data.X.max(0))
    theta, sigma = out.predict(data.X[va])
    err = np.log(theta / data.theta[va])
    out.val = {"windows": int(len(va)),
               "rms_pct": dict(zip(PARAMS, map(float, 100 * np.sqrt(np.mean(err ** 2, 0))))),
               "median_sigma_pct": dict(zip(PARAMS, map(float, 100 * np.median(sigma, 0)))),
               "z_spread": dict(zip(PARAMS, map(float, np.std(err / sigma, 0))))}
    return out


# --- gating ----------------------------------------------------------------------------------

class Gate:
    """Per parameter: take the estimate where its sigma is below the threshold, else hold the
    last taken value (initially the prior). An uninformative window changes nothing."""

    def __init__(self, prior: np.ndarray, thresholds: dict[str, float] = THRESHOLDS):
        self.value = np.asarray(prior, dtype=float).copy()
        self.limit = np.array([thresholds[p] for p in PARAMS])
        self.taken = np.zeros(len(PARAMS), dtype=int)

    def update(self, theta: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        ok = sigma <= self.limit
        self.value = np.where(ok, theta, self.value)
        self.taken += ok
        return self.value


# --- against the physical limit and the baselines ------------------------------------------

def per(values) -> dict[str, float]:
    """One value per parameter, as a {name: float} for the figures."""
    return dict(zip(PARAMS, map(float, values)))


def against_limit(spec: Spec, ident: TrainedIdentifier, kind: str, periods: int, trials: int, seed: int = 1,
                  baselines_trials: int = 0, prior_error: float = 0.1, ekf_trials: int = 0,
                  ekf_drift_prior: bool = False) -> dict:
    """At the nominal design, ``trials`` noise realisations of one window (``kind``,
    ``periods``): the identifier's RMS and mean error per parameter, its mean sigma, the share
    of windows the gate takes, and the CRLB of the same window. With ``baselines_trials``,
    the least-squares fit and the EKF (pinn/baselines.py) on the first that many of the same
    noisy windows; with ``ekf_trials`` (more), the EKF alone on that many, since a fit takes
    about 80 s and a filter's pass about a second. With ``ekf_drift_prior``, also the EKF with
    the identifier's own prior (:func:`drift_prior`) on the same windows."""
    rng = np.random.default_rng(seed)
    nom = I.nominal_parameters(spec)
    ekf_trials = max(ekf_trials, baselines_trials)
    w = windows(spec, rng, trials, periods, kind, V_in=spec.converter.V_in, R=spec.converter.R_load,
                theta=np.repeat(nom[None, :5], trials, 0), transient=False, keep_samples=ekf_trials > 0)
    theta, sigma = ident.predict(w.X)
    err = theta / w.theta - 1
    F, p_orbit = I.fisher_per_period(spec, kind, periods)
    bound = I.crlb(F.sum(axis=(0, 1)), p_orbit, kind)
    res = {"excitation": kind, "periods": periods, "trials": trials, "crlb_rel": per(bound),
           "rms_rel": per(np.sqrt(np.mean(err ** 2, 0))), "mean_rel": per(np.mean(err, 0)),
           "sigma_rel": per(np.mean(sigma, 0)), "taken": per(np.mean(sigma <= LIMIT, 0)),
           "rms_over_crlb": per(np.sqrt(np.mean(err ** 2, 0)) / bound)}
    if ekf_trials:
        instants = list(range(len(I.INSTANTS)))
        free = list(range(7))
        ls, ek, ek_drift = [], [], []
        drift_mean, drift_sd = drift_prior(spec, spec.converter.R_load)
        for t in range(ekf_trials):
            p0 = w.p[t].copy()
            p0[:5] *= 1 + prior_error * rng.choice([-1.0, 1.0], 5)
            if t < baselines_trials:
                ls.append(baselines.least_squares(spec, w.window, instants, w.y[t], p0, free).p[:5] / w.theta[t] - 1)
            ek.append(baselines.ekf(spec, w.window, instants, w.y[t], p0, prior_error)[:5] / w.theta[t] - 1)
            if ekf_drift_prior:
                q0 = w.p[t].copy()
                q0[:5] = drift_mean
                ek_drift.append(baselines.ekf(spec, w.window, instants, w.y[t], q0, prior_error, drift_sd)[:5]
                                / w.theta[t] - 1)

        def rms(e):
            return per(np.sqrt(np.mean(np.asarray(e) ** 2, 0)))
        if baselines_trials:
            res["baselines_trials"] = baselines_trials
            res["identifier_rms_rel_same_windows"] = rms(err[:baselines_trials])
            res["ls_rms_rel"] = rms(ls)
            res["ekf_rms_rel"] = rms(ek[:baselines_trials])
        res["ekf_trials"] = ekf_trials
        res["identifier_rms_rel_ekf_windows"] = rms(err[:ekf_trials])
        res["ekf_rms_rel_all"] = rms(ek)
        if ekf_drift_prior:
            res["ekf_drift_prior_rms_rel"] = rms(ek_drift)
    return res


def on_plant(spec: Spec, ident: TrainedIdentifier, kind: str, periods: int, trials: int, seed: int = 2,
             scale: dict[str, float] | None = None) -> dict:
    """The identifier on ``plant_windows`` (sim/'s switching plant through the ADC model) at
    the nominal operating point, the plant's parameters scaled by ``scale``: RMS and mean
    error, mean sigma and the share the gate takes, per parameter."""
    w = plant_windows(spec, np.random.default_rng(seed), trials, periods, kind, V_in=spec.converter.V_in,
                      R=spec.converter.R_load, scale=scale)
    theta, sigma = ident.predict(w.X)
    err = theta / w.theta - 1
    return {"excitation": kind, "periods": periods, "trials": trials, "scale": dict(scale or {}),
            "physics": ident.config.physics, "rms_rel": per(np.sqrt(np.mean(err ** 2, 0))),
            "mean_rel": per(np.mean(err, 0)), "sigma_rel": per(np.mean(sigma, 0)),
            "taken": per(np.mean(sigma <= LIMIT, 0))}
