"""Periodic steady states of the plant (Newton shooting on the period map) and the
baseline PI's tuning on the linearised period map (crossover and phase margin from the spec).
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from codegen import contract
from codegen.errors import PecgenError
from codegen.spec import Spec

from .plant import Load, Plant, PlantParams


def plant_params(spec: Spec, scale: dict[str, float] | None = None, ideal: bool = False,
                 v_in: float | None = None) -> PlantParams:
    """The simulated plant of a spec; ``ideal`` drops the plant-only non-idealities."""
    c, p = spec.converter, spec.plant
    scale = scale or {}
    period = contract.pwm_period_ticks(spec)
    return PlantParams(
        V_in=c.V_in if v_in is None else v_in, L=c.L * scale.get("L", 1.0), C=c.C * scale.get("C", 1.0),
        R_L=c.R_L * scale.get("R_L", 1.0), R_C=c.R_C * scale.get("R_C", 1.0),
        R_on=0.0 if ideal else p.R_on, V_F=0.0 if ideal else p.V_F, R_D=0.0 if ideal else p.R_D,
        synchronous=p.rectifier == "synchronous" and not ideal,
        dead_time_ticks=0 if ideal else round(p.dead_time * spec.target.pwm_clock_hz),
        tick=1.0 / spec.target.pwm_clock_hz, period_ticks=period,
    )


def period_map(p: PlantParams, load: Load, x, u: int, n_on: int) -> tuple[float, float]:
    plant = Plant(p, load, x[0], x[1])
    i, v, _, _ = plant.period(u, n_on)
    return i, v


def periodic_steady_state(p: PlantParams, load: Load, n_on: int, u: int = 1, x0=None, tol: float = 1e-10):
    """x* with period_map(x*) = x* (Newton on F(x) = P(x) - x, finite-difference Jacobian)."""
    x = np.array(x0 if x0 is not None else [0.5, p.V_in / max(1e-3, 1 - n_on / p.period_ticks)], dtype=float)
    for _ in range(50):
        f = np.array(period_map(p, load, x, u, n_on)) - x
        if np.max(np.abs(f)) < tol:
            return x
        J = np.zeros((2, 2))
        for k in range(2):
            h = 1e-6 * max(1.0, abs(x[k]))
            xp = x.copy()
            xp[k] += h
            J[:, k] = (np.array(period_map(p, load, xp, u, n_on)) - xp - f) / h
        step = np.linalg.lstsq(J, -f, rcond=None)[0]
        x = x + step
        x[0] = max(x[0], 0.0) if not p.synchronous else x[0]
    return x


def duty_for_voltage(p: PlantParams, load: Load, V_ref: float) -> tuple[int, np.ndarray]:
    """The on-time (whole ticks) whose periodic steady state has v_C closest to V_ref."""
    N = p.period_ticks
    lo, hi = 0, N - 1
    x_lo = periodic_steady_state(p, load, lo)
    if x_lo[1] > V_ref:
        return lo, x_lo
    x = x_lo
    while hi - lo > 1:                      # v_C rises monotonically with the on-time
        mid = (lo + hi) // 2
        x = periodic_steady_state(p, load, mid, x0=x)
        lo, hi = (mid, hi) if x[1] < V_ref else (lo, mid)
    x_lo, x_hi = periodic_steady_state(p, load, lo), periodic_steady_state(p, load, hi)
    return (lo, x_lo) if abs(x_lo[1] - V_ref) <= abs(x_hi[1] - V_ref) else (hi, x_hi)


@dataclass(frozen=True)
class PITuning:
    k_p: float             # duty per volt
    k_i: float             # duty per volt-second
    d_ff: float
    crossover_hz: float
    phase_margin_deg: float
    gain_at_crossover: float
    operating_point: str

    def as_dict(self) -> dict:
        return self.__dict__.copy()


def tune_pi(spec: Spec) -> PITuning:
    """PI gains for the spec's crossover and phase margin on the nominal plant's period map
    (linearised at its steady state, the one-sample computation delay included):
    C(z) = k_p + k_i T z/(z - 1), |C G| = 1 and arg(C G) = -180 deg + PM at f_c."""
    p = plant_params(spec)
    load = Load("cr", spec.converter.R_load)
    n_on, x = duty_for_voltage(p, load, spec.converter.V_o_ref)
    T = p.period_ticks * p.tick
    f0 = np.array(period_map(p, load, x, 1, n_on))
    A = np.zeros((2, 2))
    for k in range(2):
        h = 1e-5 * max(1.0, abs(x[k]))
        xp = x.copy()
        xp[k] += h
        A[:, k] = (np.array(period_map(p, load, xp, 1, n_on)) - f0) / h
    # duty sensitivity from +-1 tick (the ePWM resolution), per unit duty
    fp = np.array(period_map(p, load, x, 1, n_on + 1))
    fm = np.array(period_map(p, load, x, 1, n_on - 1))
    B = (fp - fm) / 2 * p.period_ticks
    c = np.array([0.0, 1.0])
    w = 2 * math.pi * spec.baseline_pi.crossover_hz * T
    z = cmath.exp(1j * w)
    delay = 1 / z if spec.plant.computation_delay else 1.0
    G = complex(c @ np.linalg.solve(z * np.eye(2) - A, B)) * delay
    pm = math.radians(spec.baseline_pi.phase_margin_deg)
    target = cmath.exp(1j * (-math.pi + pm)) / G
    wz = T * z / (z - 1)
    k_i = target.imag / wz.imag
    k_p = target.real - k_i * wz.real
    if k_i <= 0 or k_p < 0:
        raise PecgenError(f"baseline_pi: a PI cannot give {spec.baseline_pi.phase_margin_deg:g} deg of phase margin at "
                          f"{spec.baseline_pi.crossover_hz:g} Hz on this plant (k_p={k_p:.3g}, k_i={k_i:.3g}); "
                          "fix: lower the crossover or the phase margin")
    L = (k_p + k_i * wz) * G
    return PITuning(k_p=k_p, k_i=k_i, d_ff=n_on / p.period_ticks, crossover_hz=spec.baseline_pi.crossover_hz,
                    phase_margin_deg=math.degrees(cmath.phase(L) + math.pi), gain_at_crossover=abs(L),
                    operating_point=f"R = {spec.converter.R_load:g} ohm, v_C = {x[1]:.4g} V, i_L(k) = {x[0]:.4g} A, "
                                    f"d = {n_on}/{p.period_ticks}")
