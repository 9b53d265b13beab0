"""Periodic steady states of the plant (Newton shooting on the period map) and the
baseline PI's tuning on the linearised period map (crossover and phase margin from the spec).
"""
from __future__ import annotations

import cmath
import functools
import math
from dataclasses import dataclass

import numpy as np

from codegen.core import contract
from codegen.errors import PecgenError
from codegen.spec.schema import Spec

from .plant import Load, Plant, PlantParams


def plant_params(spec: Spec, scale: dict[str, float] | None = None, ideal: bool = False,
                 v_in: float | None = None, saturation: tuple[tuple[float, float], ...] | None = None) -> PlantParams:
    """The simulated plant of a spec; ``ideal`` drops the plant-only non-idealities. The
    inductor saturates as ``saturation`` says (None: as ``plant.L_saturation`` says), its
    table scaled with L."""
    c, p = spec.converter, spec.plant
    scale = scale or {}
    period = contract.pwm_period_ticks(spec)
    table = p.L_saturation if saturation is None else saturation
    return PlantParams(
        L_saturation=() if ideal else tuple((i, L * scale.get("L", 1.0)) for i, L in table),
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
    """x* with period_map(x*) = x* (Newton on F(x) = P(x) - x, finite-difference Jacobian),
    from ``x0`` and, where Newton does not converge from there, from the ideal boost's orbit
    (a start on the other side of a DCM kink can leave Newton cycling); the closer of the two
    where neither converges."""
    default = [0.5, p.V_in / max(1e-3, 1 - n_on / p.period_ticks)]
    if x0 is None:
        return _newton_orbit(p, load, n_on, u, default, tol)[0]
    x, res = _newton_orbit(p, load, n_on, u, x0, tol)
    if res < tol:
        return x
    x2, res2 = _newton_orbit(p, load, n_on, u, default, tol)
    return x2 if res2 < res else x


def _newton_orbit(p: PlantParams, load: Load, n_on: int, u: int, x0, tol: float):
    """(x, its residual max |P(x) - x|) after at most 50 Newton steps from x0."""
    x = np.array(x0, dtype=float)
    for _ in range(50):
        f = np.array(period_map(p, load, x, u, n_on)) - x
        if np.max(np.abs(f)) < tol:
            return x, float(np.max(np.abs(f)))
        J = np.zeros((2, 2))
        for k in range(2):
            h = 1e-6 * max(1.0, abs(x[k]))
            xp = x.copy()
            xp[k] += h
            J[:, k] = (np.array(period_map(p, load, xp, u, n_on)) - xp - f) / h
        step = np.linalg.lstsq(J, -f, rcond=None)[0]
        x = x + step
        x[0] = max(x[0], 0.0) if not p.synchronous else x[0]
    return x, float(np.max(np.abs(np.array(period_map(p, load, x, u, n_on)) - x)))


def _bisect_ticks(p: PlantParams, load: Load, v_C: float, lo: int, hi: int, x) -> tuple[int, int]:
    """Narrow the on-times [lo, hi] to adjacent ones, lo's periodic orbit below v_C and hi's
    not (v_C rises monotonically with the on-time); ``x`` is lo's orbit, the first Newton start."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        x = periodic_steady_state(p, load, mid, x0=x)
        lo, hi = (mid, hi) if x[1] < v_C else (lo, mid)
    return lo, hi


def duty_for_voltage(p: PlantParams, load: Load, V_ref: float) -> tuple[int, np.ndarray]:
    """The on-time (whole ticks) whose periodic steady state has v_C closest to V_ref."""
    N = p.period_ticks
    lo, hi = 0, N - 1
    x_lo = periodic_steady_state(p, load, lo)
    if x_lo[1] > V_ref:
        return lo, x_lo
    lo, hi = _bisect_ticks(p, load, V_ref, lo, hi, x_lo)
    x_lo, x_hi = periodic_steady_state(p, load, lo), periodic_steady_state(p, load, hi)
    return (lo, x_lo) if abs(x_lo[1] - V_ref) <= abs(x_hi[1] - V_ref) else (hi, x_hi)


def period_span(p: PlantParams, load: Load, x, n_on: int, u: int = 1) -> float:
    """v_o's span over one period from the state x: max minus min over both sides of every
    interval boundary, as the ripple metric takes it (sim/metrics.py)."""
    _, _, lo, hi = Plant(p, load, x[0], x[1]).period(u, n_on)
    return hi - lo


@dataclass(frozen=True)
class RippleFloor:
    """The least ripple of a controller that holds the period-averaged v_o within ``band``
    of V_ref at this load with whole ePWM ticks (:func:`ripple_floor`: any such controller in
    DCM, one that mixes the two ticks around the band's edge in CCM)."""
    n_on: int                 # the lowest on-time whose periodic orbit is not below the band
    floor_v: float            # its period's span, started from the orbit of one tick less
    orbit_ripple_v: float     # its own orbit's span
    below: tuple[int, float, float]    # (on-time, v_C - V_ref, orbit span) of the tick below
    above: tuple[int, float, float]    # the same for n_on
    within_band: bool         # n_on's orbit itself lies within the band
    band_v: float             # the band's half-width, V

    def as_dict(self) -> dict:
        return self.__dict__.copy()


def ripple_floor(p: PlantParams, load: Load, V_ref: float, band: float) -> RippleFloor:
    """The ripple floor a tick-quantised PWM sets (issue 10, point 5).

    v_C's periodic orbit rises with the on-time, one ePWM tick at a time. Let n be the lowest
    on-time whose orbit is not below V_ref - band. A controller that uses only shorter ones
    holds every orbit below the band, so one that meets the band spends some periods at n or
    longer, and v_o spans at least what such a period spans. In DCM each period starts at
    i_L = 0, so that is n's orbit span exactly. In CCM the span grows with the start current,
    and a controller that mixes n - 1 and n starts its n periods between their orbits'
    currents, so the floor is n's period started from the orbit of n - 1. Where no tick's
    orbit lies within the band (one tick moves v_o by more than the band), a controller that
    holds one tick fails the band, and its ripple is no yardstick for one that meets it."""
    x_0 = periodic_steady_state(p, load, 0)
    n = 0 if x_0[1] >= V_ref - band else _bisect_ticks(p, load, V_ref - band, 0, p.period_ticks, x_0)[1]
    x_n = periodic_steady_state(p, load, n)
    x_b = periodic_steady_state(p, load, max(n - 1, 0), x0=x_n)
    orbit_n = period_span(p, load, x_n, n)
    return RippleFloor(n_on=n, floor_v=min(orbit_n, period_span(p, load, x_b, n)), orbit_ripple_v=orbit_n,
                       below=(max(n - 1, 0), float(x_b[1] - V_ref), period_span(p, load, x_b, max(n - 1, 0))),
                       above=(n, float(x_n[1] - V_ref), orbit_n), within_band=bool(x_n[1] <= V_ref + band),
                       band_v=band)


def scenario_ripple_floor(spec: Spec, sc) -> RippleFloor | None:
    """:func:`ripple_floor` for a scenario that holds one resistive load on the spec's own
    plant from a settled start, within the settling band (``metrics.settling_band_pct``);
    None for any other scenario (steps, a constant current, drift, a fault)."""
    if (sc.start != "steady" or sc.load != "cr" or sc.steps or sc.vin_steps or sc.plant_scale or sc.plant_ramp
            or sc.v_C_stuck is not None or sc.L_saturation is not None):
        return None
    V_ref = spec.converter.V_o_ref
    return ripple_floor(plant_params(spec), Load("cr", sc.value), V_ref, spec.metrics.settling_band_pct / 100 * V_ref)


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


@dataclass(frozen=True)
class _Linearised:
    """The period map linearised at a load's steady state at V_ref: x+ = A x + B d, y = v_C."""
    A: np.ndarray
    B: np.ndarray
    n_on: int
    x: np.ndarray
    T: float
    delay: bool

    def G(self, z):
        """v_C over the duty (one sample of computation delay included), at z (array)."""
        z = np.asarray(z, dtype=complex)
        (a11, a12), (a21, a22) = self.A
        b1, b2 = self.B
        g = (a21 * b1 + (z - a11) * b2) / ((z - a11) * (z - a22) - a12 * a21)
        return g / z if self.delay else g


def control_map(p: PlantParams, load: Load, x, u: int, n_on: int, pwm_periods: int = 1) -> tuple[float, float]:
    """One control period: ``pwm_periods`` switching periods under the same (u, n_on)."""
    for _ in range(pwm_periods):
        x = period_map(p, load, x, u, n_on)
    return x


def _linearise(p: PlantParams, load: Load, V_ref: float, delay: bool, pwm_periods: int = 1) -> _Linearised:
    """The control period's map (sampling.pwm_periods switching periods under one decision),
    linearised on the switching period's orbit at V_ref."""
    n_on, x = duty_for_voltage(p, load, V_ref)

    def f(x_, n_):
        return np.array(control_map(p, load, x_, 1, n_, pwm_periods))
    f0 = f(x, n_on)
    A = np.zeros((2, 2))
    for k in range(2):
        h = 1e-5 * max(1.0, abs(x[k]))
        xp = x.copy()
        xp[k] += h
        A[:, k] = (f(xp, n_on) - f0) / h
    # duty sensitivity from +-1 tick (the ePWM resolution), per unit duty
    fp, fm = f(x, n_on + 1), f(x, max(n_on - 1, 0))
    B = (fp - fm) / (n_on + 1 - max(n_on - 1, 0)) * p.period_ticks
    return _Linearised(A, B, n_on, x, pwm_periods * p.period_ticks * p.tick, delay)


def _pi_gains(lin: _Linearised, f_c: float, pm_deg: float) -> tuple[float, float]:
    """(k_p, k_i) with |C G| = 1 and arg(C G) = -180 deg + PM at f_c, C(z) = k_p + k_i T z/(z - 1)."""
    z = cmath.exp(2j * math.pi * f_c * lin.T)
    target = cmath.exp(1j * (-math.pi + math.radians(pm_deg))) / complex(lin.G(z))
    wz = lin.T * z / (z - 1)
    k_i = target.imag / wz.imag
    return target.real - k_i * wz.real, k_i


def _margins(lin: _Linearised, k_p: float, k_i: float, w: np.ndarray, Gw: np.ndarray) -> tuple[bool, float, float, float]:
    """(closed loop stable, lowest crossover Hz, smallest phase margin deg, gain margin dB)
    of the PI on the linearised plant; ``Gw`` is G on the unit circle at ``w`` (rad/sample)."""
    (a11, a12), (a21, a22) = lin.A
    b1, b2 = lin.B
    den = np.array([1.0, -(a11 + a22), a11 * a22 - a12 * a21])      # det(zI - A)
    num = np.array([b2, a21 * b1 - a11 * b2])                        # c adj(zI - A) B
    pi_num = np.array([k_p + k_i * lin.T, -k_p])                     # C(z) (z - 1)
    char = np.polymul(np.polymul(den, [1.0, -1.0]), [1.0, 0.0] if lin.delay else [1.0])
    char = np.polyadd(char, np.polymul(pi_num, num))
    stable = bool(np.all(np.abs(np.roots(char)) < 1.0))
    z = np.exp(1j * w)
    Lw = (k_p + k_i * lin.T * z / (z - 1)) * Gw
    mag = np.abs(Lw)
    cross = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0) | (mag[:-1] < 1.0) & (mag[1:] >= 1.0))[0]
    if cross.size == 0:
        return stable, 0.0, 180.0, float("inf")
    pm = float(np.min(np.mod(np.degrees(np.angle(Lw[cross])) + 360.0, 360.0) - 180.0))   # in [-180, 180)
    phase = np.unwrap(np.angle(Lw))
    turn = np.nonzero(np.diff(np.floor((phase + math.pi) / (2 * math.pi))))[0]     # arg L crosses -180 deg
    gm = float(-20 * np.log10(np.max(mag[turn]))) if turn.size else float("inf")
    return stable, float(w[cross[0]] / (2 * math.pi * lin.T)), pm, gm


ENVELOPE_LOADS = 7          # loads log-spaced over envelope.R_load for the 'auto' tuning


def _envelope_loads(spec: Spec) -> list[float]:
    lo, hi = spec.envelope.R_load
    return sorted(set([float(r) for r in np.geomspace(lo, hi, ENVELOPE_LOADS)] + [spec.converter.R_load]))


@functools.lru_cache(maxsize=16)
def _envelope_plants(spec: Spec):
    """(w, [(R, linearised plant, G on the unit circle at w)], the nominal load's plant)."""
    p = plant_params(spec)
    lins = [(R, _linearise(p, Load("cr", R), spec.converter.V_o_ref, spec.plant.computation_delay, spec.pwm_periods))
            for R in _envelope_loads(spec)]
    nominal = next(lin for R, lin in lins if R == spec.converter.R_load)
    w = np.geomspace(2 * math.pi * 1.0 * nominal.T, math.pi * 0.999, 6000)
    return w, [(R, lin, lin.G(np.exp(1j * w))) for R, lin in lins], nominal


def pi_margins(spec: Spec, k_p: float, k_i: float) -> list[dict]:
    """The PI's loop at each load of the envelope (``ENVELOPE_LOADS`` log-spaced, and the
    nominal): closed-loop stability, lowest crossover, smallest phase margin, gain margin."""
    w, plants, _ = _envelope_plants(spec)
    out = []
    for R, lin, Gw in plants:
        stable, fc, pm, gm = _margins(lin, k_p, k_i, w, Gw)
        out.append({"R_ohm": R, "stable": stable, "crossover_hz": fc, "phase_margin_deg": pm, "gain_margin_db": gm})
    return out


@functools.lru_cache(maxsize=16)           # a build tunes it once per scenario run
def tune_pi_envelope(spec: Spec) -> PITuning:
    """The best PI the tuner can find (issue 10): over a grid of proportional gains k_p
    (1e-4 to 1 per volt) and PI zeros f_z = k_i / (2 pi k_p) (0 and 0.1 Hz to 2 kHz), the one
    whose lowest crossover over the envelope's loads is highest, among those whose closed
    loop is stable, with at least baseline_pi.phase_margin of phase margin, at every load
    (``ENVELOPE_LOADS`` log-spaced over envelope.R_load, and the nominal). Each load's plant
    is the period map linearised at its steady state at V_o,ref, as :func:`tune_pi` does."""
    w, plants, nominal = _envelope_plants(spec)
    need = spec.baseline_pi.phase_margin_deg
    best = None
    for k_p in np.geomspace(1e-4, 1.0, 81):
        for f_z in [0.0] + list(np.geomspace(0.1, 2000.0, 44)):
            k_i = float(k_p * 2 * math.pi * f_z)
            rows = []
            for R, lin, Gw in plants:
                stable, fc_R, pm_R, gm_R = _margins(lin, float(k_p), k_i, w, Gw)
                if not stable or pm_R < need or fc_R == 0.0:
                    break
                rows.append((R, fc_R, pm_R, gm_R))
            else:
                score = (min(r[1] for r in rows), k_i, min(r[2] for r in rows))
                if best is None or score > best[0]:
                    best = (score, float(k_p), k_i, float(f_z), rows)
    if best is None or best[2] <= 0:
        raise PecgenError(f"baseline_pi: no PI is stable with {need:g} deg of phase margin at every load of the "
                          f"envelope ({spec.envelope.R_load[0]:g} to {spec.envelope.R_load[1]:g} ohm); "
                          "fix: lower baseline_pi.phase_margin, or give baseline_pi.crossover")
    (fc_min, _, pm_min), k_p, k_i, f_z, rows = best
    worst = min(rows, key=lambda r: r[2])
    return PITuning(k_p=k_p, k_i=k_i, d_ff=nominal.n_on / contract.pwm_period_ticks(spec), crossover_hz=fc_min,
                    phase_margin_deg=pm_min, gain_at_crossover=1.0,
                    operating_point=f"k_p = {k_p:.4g} /V with its zero at {f_z:.4g} Hz; over the envelope's loads "
                                    f"the crossover is {fc_min:.4g} Hz or more and the phase margin {pm_min:.1f} deg "
                                    f"or more (least at {worst[0]:.4g} ohm)")


def tune_pi(spec: Spec) -> PITuning:
    """PI gains for the spec's crossover and phase margin on the nominal plant's period map
    (linearised at its steady state, the one-sample computation delay included):
    C(z) = k_p + k_i T z/(z - 1), |C G| = 1 and arg(C G) = -180 deg + PM at f_c.
    ``baseline_pi.crossover: auto``: :func:`tune_pi_envelope`."""
    if spec.baseline_pi.crossover_hz is None:
        return tune_pi_envelope(spec)
    p = plant_params(spec)
    load = Load("cr", spec.converter.R_load)
    lin = _linearise(p, load, spec.converter.V_o_ref, spec.plant.computation_delay, spec.pwm_periods)
    k_p, k_i = _pi_gains(lin, spec.baseline_pi.crossover_hz, spec.baseline_pi.phase_margin_deg)
    if k_i <= 0 or k_p < 0:
        raise PecgenError(f"baseline_pi: a PI cannot give {spec.baseline_pi.phase_margin_deg:g} deg of phase margin at "
                          f"{spec.baseline_pi.crossover_hz:g} Hz on this plant (k_p={k_p:.3g}, k_i={k_i:.3g}); "
                          "fix: lower the crossover or the phase margin")
    z = cmath.exp(2j * math.pi * spec.baseline_pi.crossover_hz * lin.T)
    L = (k_p + k_i * lin.T * z / (z - 1)) * complex(lin.G(z))
    x, n_on = lin.x, lin.n_on
    return PITuning(k_p=k_p, k_i=k_i, d_ff=n_on / p.period_ticks, crossover_hz=spec.baseline_pi.crossover_hz,
                    phase_margin_deg=math.degrees(cmath.phase(L) + math.pi), gain_at_crossover=abs(L),
                    operating_point=f"R = {spec.converter.R_load:g} ohm, v_C = {x[1]:.4g} V, i_L(k) = {x[0]:.4g} A, "
                                    f"d = {n_on}/{p.period_ticks}")
