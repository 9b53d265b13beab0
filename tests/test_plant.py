"""The switching-level plant (sim/) against closed forms."""
import dataclasses
import math

import numpy as np
import pytest

from sim.plant import Affine2, Load, Plant, PlantParams
from sim.tuning import periodic_steady_state

N = 167
TICK = 10e-9
T = N * TICK


def ideal(**kw):
    base = dict(V_in=12.0, L=10e-6, C=1030e-6, R_L=0.0, R_C=0.0, tick=TICK, period_ticks=N)
    base.update(kw)
    return PlantParams(**base)


def period_average_v_o(p, load, x, n_on, samples=400):
    """Average of v_o over one period from the exact solution, sampled finely."""
    acc = 0.0
    pl = Plant(p, load, *x)
    dt = T / samples
    top = pl.top
    t_on = n_on * TICK
    for k in range(samples):
        tm = (k + 0.5) * dt
        if tm < t_on:
            ii, vv = top.S.propagate(x[0], x[1], tm)
            acc += pl.v_o("S", ii, vv)
        else:
            i1, v1 = top.S.propagate(x[0], x[1], t_on)
            ii, vv = top.D.propagate(i1, v1, tm - t_on)
            acc += pl.v_o("D", ii, vv)
    return acc / samples


def test_ccm_steady_state_matches_the_analytic_conversion_ratio():
    """CCM with inductor DCR only: M = 1/(1-D) * 1/(1 + R_L/(R (1-D)^2))."""
    p = ideal(R_L=0.02)
    R = 12.0
    n_on = 83
    D = n_on / N
    x = periodic_steady_state(p, Load("cr", R), n_on)
    assert x[0] > 0                                   # CCM: the valley current is positive
    M = 1 / (1 - D) / (1 + p.R_L / (R * (1 - D) ** 2))
    v_avg = period_average_v_o(p, Load("cr", R), x, n_on)
    assert abs(v_avg / (M * p.V_in) - 1) < 0.005


def test_ccm_dcm_boundary_load():
    """K = 2L/(R T_s) = D(1-D)^2 at the boundary: CCM just below R_crit, DCM just above."""
    p = ideal()
    n_on = 83
    D = n_on / N
    R_crit = 2 * p.L / (T * D * (1 - D) ** 2)
    below = periodic_steady_state(p, Load("cr", R_crit * 0.995), n_on)
    above = periodic_steady_state(p, Load("cr", R_crit * 1.005), n_on)
    assert below[0] > 1e-4
    assert above[0] == pytest.approx(0.0, abs=1e-9)
    # and the valley current shrinks linearly to zero as R approaches R_crit
    near = periodic_steady_state(p, Load("cr", R_crit * 0.99), n_on)
    assert near[0] < below[0] * 3


def test_dcm_zero_crossing_is_exact():
    """Undamped LC (no load, no parasitics): i(t) = i0 cos(wt) + (V_in - v0)/Z sin(wt)."""
    p = ideal()
    i0, v0 = 2.0, 24.0
    plant = Plant(p, Load("cc", 0.0), i0, v0)
    plant.period(0, 0)                     # off for the whole period: the diode current falls to zero
    assert plant.x[0] == 0.0
    w = 1 / math.sqrt(p.L * p.C)
    Z = math.sqrt(p.L / p.C)
    t_exact = math.atan2(i0 * Z, v0 - p.V_in) / w
    assert len(plant.dcm_events) == 1
    assert abs(plant.dcm_events[0] - t_exact) < 1e-9
    assert abs(plant.dcm_events[0] - t_exact) < 1e-12       # in fact to round-off


def test_inductor_current_never_negative_in_dcm():
    p = ideal(R_L=0.02, R_C=0.005)
    plant = Plant(p, Load("cr", 500.0), 0.0, 24.0)
    plant.trace = []
    for k in range(300):
        plant.period(k % 2, 40 + (k * 7) % 40)
    assert min(min(i0, i1) for _, _, _, i0, i1, _ in plant.trace) >= 0.0
    assert any(name == "Z" for _, _, name, *_ in plant.trace)


def test_cached_propagation_equals_direct():
    a = Affine2(-1e3, -1e5, 9.7e2, -10.0, 1.2e6, 0.0)
    for n in (1, 17, 83, 167):
        x1 = a.propagate_ticks(1.5, 20.0, n, TICK)
        x2 = a.propagate(1.5, 20.0, n * TICK)
        assert np.allclose(x1, x2, rtol=1e-13, atol=1e-13)
    # the exact solution satisfies the ODE: d/dt x = A x + b (central difference)
    h = 1e-9
    xp, xm, x0 = a.propagate(1.5, 20.0, 1e-6 + h), a.propagate(1.5, 20.0, 1e-6 - h), a.propagate(1.5, 20.0, 1e-6)
    deriv = [(xp[k] - xm[k]) / (2 * h) for k in range(2)]
    rate = a.rate(*x0)
    assert np.allclose(deriv, rate, rtol=1e-5)


def test_synchronous_rectifier_allows_negative_current():
    p = dataclasses.replace(ideal(R_L=0.02), synchronous=True, dead_time_ticks=2, R_on=0.015, V_F=0.7)
    plant = Plant(p, Load("cr", 500.0), 0.0, 24.0)
    plant.trace = []
    for _ in range(50):
        plant.period(1, 83)
    assert min(i1 for *_, i1, _ in plant.trace) < 0        # forced CCM: the current reverses



def test_v_o_extremes_include_the_esr_step_at_turn_off():
    """v_o jumps by R_C times the diode current where the diode starts conducting. An
    on-first DCM period's extremes must see that step, as an off-first period's start does
    (they once missed it: an on-first PI's ripple read 0.13 mV where the output's is 3.5 mV)."""
    p = ideal(R_C=0.005)
    plant = Plant(p, Load("cr", 200.0), 0.0, 24.0)
    n_on = 60
    _, _, v_min, v_max = plant.period(1, n_on)
    i_peak = p.V_in * n_on * TICK / p.L          # DCM from i_L = 0: the on interval's rise
    k = 200.0 / (200.0 + p.R_C)
    assert v_max - v_min == pytest.approx(k * p.R_C * i_peak, rel=0.02)


SATURATING = ((0.0, 10e-6), (4.0, 9.4e-6), (8.0, 8.2e-6), (12.0, 7.0e-6), (16.0, 6.0e-6))


def test_flat_saturation_table_is_the_linear_inductor():
    """The chunked propagation of a saturating inductor composes exactly when L is constant:
    over CCM and DCM periods it reproduces the linear plant to rounding."""
    lin = ideal(R_L=0.02, R_C=0.005, R_on=0.015, V_F=0.45, R_D=0.02)
    flat = dataclasses.replace(lin, L_saturation=((0.0, 10e-6), (16.0, 10e-6)))
    for R, n_on in ((12.0, 84), (200.0, 30)):
        a, b = Plant(lin, Load("cr", R), 1.0, 23.0), Plant(flat, Load("cr", R), 1.0, 23.0)
        for _ in range(40):
            xa, xb = a.period(1, n_on), b.period(1, n_on)
            assert xb == pytest.approx(xa, rel=1e-10, abs=1e-12)
        assert len(a.dcm_events) == len(b.dcm_events)


def test_saturating_inductor_against_a_fine_integration():
    """L(i) di/dt = V_in - R i on the switch and L(i) di/dt = V_in - v_C - R i on the diode,
    integrated by RK4 at 0.1 ns with v_C held (C large): the chunked plant agrees within 0.2 mA
    over a period that ramps from 12 A, where L is 30 % down, and falls 8 % faster than a
    linear 10 uH inductor would say."""
    p = ideal(C=1.0, R_L=0.02, L_saturation=SATURATING)
    v_C, i0, n_on = 20.0, 12.0, 100

    def rk4(i, v_L, t):
        h = 1e-10
        f = lambda x: (v_L - 0.02 * x) / p.L_at(x)  # noqa: E731
        for _ in range(round(t / h)):
            k1 = f(i)
            k2 = f(i + 0.5 * h * k1)
            k3 = f(i + 0.5 * h * k2)
            k4 = f(i + h * k3)
            i += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        return i
    i_on = rk4(i0, 12.0, n_on * TICK)
    i_end = rk4(i_on, 12.0 - v_C, (N - n_on) * TICK)
    pl = Plant(p, Load("cc", 0.0), i0, v_C)
    i1, _, _, _ = pl.period(1, n_on)
    assert pl._i_mid == pytest.approx(i_on, abs=2e-4)
    assert i1 == pytest.approx(i_end, abs=2e-4)
    linear = Plant(ideal(C=1.0, R_L=0.02), Load("cc", 0.0), i0, v_C)
    linear.period(1, n_on)
    assert (pl._i_mid - i0) / (linear._i_mid - i0) > 1.3      # the rise at ~7 uH against 10 uH


def test_saturation_chunks_converge():
    """One period from 200 states over CCM and DCM, 10 to 200 ohm, 0 to 15 A (across the
    table's points, where L's slope jumps): 8-tick chunks against 1-tick chunks within 0.2 mA
    (0.10 mA measured), a thirtieth of an ADC LSB of i_L."""
    import sim.plant as plant_mod
    p = ideal(R_L=0.02, R_C=0.005, L_saturation=SATURATING)
    rng = np.random.default_rng(0)
    states = [(rng.uniform(0, 15), rng.uniform(15, 30), int(rng.integers(20, 150)), float(rng.choice([10, 50, 200])))
              for _ in range(200)]
    runs = []
    for chunk in (plant_mod.SATURATION_CHUNK_TICKS, 1):
        saved, plant_mod.SATURATION_CHUNK_TICKS = plant_mod.SATURATION_CHUNK_TICKS, chunk
        try:
            runs.append([Plant(p, Load("cr", R), i, v).period(1, n)[:2] for i, v, n, R in states])
        finally:
            plant_mod.SATURATION_CHUNK_TICKS = saved
    err = np.abs(np.array(runs[0]) - np.array(runs[1]))
    assert np.max(err[:, 0]) < 2e-4 and np.max(err[:, 1]) < 1e-5
