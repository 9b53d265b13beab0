"""Training data for the PINN from sim/'s switching plant, non-idealities on (DESIGN §4).

Each sample is a window of five consecutive period-start samples of one short trajectory:
the first four (i_L, v_C, u, d, V_in) are the network's inputs, the fifth is the next state
it must predict; the true parameters Psi = [L, C, R, R_L, R_C] of that trajectory are the
parameter targets. Trajectories cover the envelope: resistive loads 12-500 ohm and
constant-current loads, V_in 10-14 V, L +-20 %, C -30 % to +10 %, ADC noise (optional).
The excitation is what the MPC applies: duties from D, sticky switch patterns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from codegen.core import contract
from codegen.spec.schema import Spec
from sim.loop import ADC
from sim.plant import Load, Plant
from sim.tuning import periodic_steady_state, plant_params

FEATURES = contract.PINN_FEATURES
WINDOW = contract.PINN_WINDOW
PARAMS = contract.PINN_PARAMS


@dataclass
class Dataset:
    X: np.ndarray          # (n, 4 * 5) raw SI features, oldest sample first
    x_next: np.ndarray     # (n, 2) measured [i_L, v_C] one period after the window
    u_next: np.ndarray     # (n,) switch pattern applied in the next period
    psi: np.ndarray        # (n, 5) true parameters, SI
    psi_nominal: np.ndarray

    def split(self, fractions=(0.70, 0.15, 0.15), seed: int = 0):
        n = len(self.X)
        idx = np.random.default_rng(seed).permutation(n)
        a = int(round(fractions[0] * n))
        b = a + int(round(fractions[1] * n))
        return tuple(self._take(idx[s]) for s in (slice(0, a), slice(a, b), slice(b, n)))

    def _take(self, idx):
        return Dataset(self.X[idx], self.x_next[idx], self.u_next[idx], self.psi[idx], self.psi_nominal)


def nominal_psi(spec: Spec) -> np.ndarray:
    c = spec.converter
    return np.array([c.L, c.C, c.R_load, c.R_L, c.R_C])


def generate(spec: Spec, n: int = 3000, seed: int = 0, noise_lsb: float | None = None,
             periods: int = 14) -> Dataset:
    """n windows from n independent short trajectories inside the envelope (seeded, reproducible).
    ``noise_lsb``: ADC noise in LSB rms (None: the spec's ADC; 0: clean, no quantisation)."""
    rng = np.random.default_rng(seed)
    cfg = spec.pinn
    duties = np.array(spec.controller.duty_set)
    X = np.zeros((n, WINDOW * len(FEATURES)))
    x_next = np.zeros((n, 2))
    u_next = np.zeros(n)
    psi = np.zeros((n, len(PARAMS)))
    env = spec.envelope
    adc_spec = spec.plant.adc
    if noise_lsb is not None:
        adc_spec = replace(adc_spec, enabled=noise_lsb > 0, noise_lsb=noise_lsb)
    s = 0
    while s < n:
        scale = {"L": rng.uniform(*cfg.L_range), "C": rng.uniform(*cfg.C_range),
                 "R_L": rng.uniform(*cfg.R_L_range), "R_C": rng.uniform(*cfg.R_C_range)}
        v_in = rng.uniform(*cfg.V_in_range)
        p = plant_params(spec, scale, v_in=v_in)
        if rng.random() < cfg.cc_fraction:
            load = Load("cc", rng.uniform(*cfg.I_cc_range))
        else:
            load = Load("cr", math.exp(rng.uniform(math.log(cfg.R_range[0]), math.log(cfg.R_range[1]))))
        n_on = int(rng.integers(round(0.2 * p.period_ticks), round(0.6 * p.period_ticks)))
        x0 = periodic_steady_state(p, load, n_on)
        v0 = x0[1] * rng.uniform(0.97, 1.03)
        plant = Plant(p, load, float(x0[0]), float(v0))
        adc = ADC(adc_spec, periods + 1)
        adc.noise = (np.random.default_rng(seed * 100003 + s).standard_normal((periods + 2, 3))
                     * adc_spec.noise_lsb).tolist()
        u = int(rng.integers(0, 2))
        rows = []
        for _ in range(periods):
            d = float(rng.choice(duties))
            if rng.random() < 0.2:
                u = 1 - u
            i_m, v_m, vin_m = adc.sample(plant.x[0], plant.v_o_now(), v_in)
            rows.append((i_m, v_m, u, d, vin_m))
            plant.period(u, int(round(d * p.period_ticks)))
        i_m, v_m, _ = adc.sample(plant.x[0], plant.v_o_now(), v_in)
        window = rows[-WINDOW:]
        inside = all(env.i_L[0] <= r[0] <= env.i_L[1] and env.v_C[0] <= r[1] <= env.v_C[1] for r in window)
        if not inside or not (env.i_L[0] <= i_m <= env.i_L[1] and env.v_C[0] <= v_m <= env.v_C[1]):
            continue              # the operating envelope only (the controller saturates to it)
        X[s] = np.array(window).ravel()
        x_next[s] = (i_m, v_m)
        u_next[s] = 1 - u if rng.random() < 0.2 else u      # the pattern of the next period
        R_eff = load.value if load.kind == "cr" else max(plant.v_o_now(), 1e-3) / max(load.value, 1e-6)
        psi[s] = (p.L, p.C, R_eff, p.R_L, p.R_C)
        s += 1
    return Dataset(X, x_next, u_next, psi, nominal_psi(spec))
