"""The Cramér-Rao bound of the converter's parameters (issue 12, item 1)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from pecgen.cli import main
from pinn import identifiability as I
from sim.plant import model_circuit_period

from .conftest import SPEC


def test_the_window_simulation_is_the_exact_period(spec):
    """The batch propagation (the sympy modes, Putzer's e^{At}, Newton on the turn-off) ends
    each period where sim/'s exact piecewise-linear period does, CCM and DCM."""
    c = spec.converter
    rng = np.random.default_rng(0)
    seen_dcm = False
    for _ in range(40):
        i0, v0, d = rng.uniform(0, 6), rng.uniform(14, 40), rng.choice(spec.controller.duty_set)
        R = float(np.exp(rng.uniform(np.log(10), np.log(1000))))
        p = np.array([[c.L, c.C, R, c.R_L, c.R_C, i0, v0, R]])
        _, end = I.simulate(p, I.Window(np.array([d]), np.array([False])), c.V_in, spec.T_s)
        want = model_circuit_period(c, spec.T_s, 1, i0, v0, c.V_in, 1 / R, d)
        seen_dcm |= want[0] == 0.0
        assert end[0, 0] == pytest.approx(want[0], abs=1e-9)
        assert end[0, 1] == pytest.approx(want[1], rel=1e-12)
    assert seen_dcm


def test_the_esr_shows_in_v_o_while_the_diode_conducts(spec):
    c = spec.converter
    p = np.array([[c.L, c.C, 12.0, c.R_L, c.R_C, 3.0, 24.0, 12.0]])
    q = p.copy()
    q[0, 4] *= 2
    win = I.Window(np.array([0.5]), np.array([False]))
    (y, _), (z, _) = (I.simulate(x, win, c.V_in, spec.T_s) for x in (p, q))
    mid_off, mid_on = I.INSTANTS.index("mid_off"), I.INSTANTS.index("mid_on")
    i_mid = y[0, 0, mid_off, 0]
    # v_o = k (v_C + R_C i_D), k = R/(R + R_C): both samples move with k; only the one taken
    # while the diode conducts also moves with the ESR's drop k R_C i
    R = p[0, 2]
    drop = (R * q[0, 4] / (R + q[0, 4]) - R * p[0, 4] / (R + p[0, 4])) * i_mid
    moved = (z[0, 0, mid_off, 1] - y[0, 0, mid_off, 1]) - (z[0, 0, mid_on, 1] - y[0, 0, mid_on, 1])
    assert moved == pytest.approx(drop, rel=0.05)


def test_the_sensitivities_are_the_derivatives(spec):
    """The Fisher matrix's J is d y / d p: against a one-sided difference of the same window
    (a J twice too large, as the central difference over h once was, halves every CRLB)."""
    J, p = I.sensitivities(spec, "load_step", 8)
    win = I.window(spec, "load_step", 8)
    y0, _ = I.simulate(p[None], win, spec.converter.V_in, spec.T_s)
    for j, eps in ((0, 1e-6), (1, 1e-6), (2, 1e-6), (6, 1e-4), (7, 1e-6)):
        q = p.copy()
        q[j] += eps * abs(p[j])
        y1, _ = I.simulate(q[None], win, spec.converter.V_in, spec.T_s)
        one_sided = (y1[0] - y0[0]) / (eps * abs(p[j]))
        scale = np.abs(one_sided).max()
        assert np.abs(J[j] - one_sided).max() < 1e-3 * scale, I.PARAMS[j] if j < 5 else j


@pytest.fixture(scope="module")
def crlb(spec):
    return I.analyse(spec, windows=(16, 64, 256))


def _case(res, kind, n):
    return next(c for c in res["cases"] if c["excitation"] == kind and c["samples_per_period"] == n)


def test_period_start_samples_of_a_steady_converter_do_not_carry_the_parameters(crlb):
    """On the periodic orbit every period-start sample is the same two numbers: nothing is
    identifiable from them (the physics the PINN issue states)."""
    last = _case(crlb, "steady", 1)["rows"][-1]["crlb_rel"]
    assert all(v > 1.0 for v in last.values()), last


def test_a_dcm_load_step_seen_once_per_period_is_still_blind(crlb):
    """In DCM the period-start i_L is 0 and v_o's transient fixes only P(L) R, P(L) R_before and
    RC: nothing separates. (Sensitivities with a loosely solved turn-off posed as ~45 %.)"""
    last = _case(crlb, "load_step", 1)["rows"][-1]["crlb_rel"]
    assert all(v > 10.0 for v in last.values()), last


def test_four_samples_per_period_make_L_and_R_observable(crlb):
    rows = _case(crlb, "steady", 4)["rows"]
    assert rows[1]["crlb_rel"]["L"] < 0.01               # the ripple's slope: V/L, within 64 periods
    assert rows[-1]["crlb_rel"]["R"] < 0.01
    assert rows[-1]["crlb_rel"]["C"] > 0.01              # C needs a transient (or a far longer window)
    for name in I.PARAMS:                                # more data never lowers the information
        seq = [r["crlb_rel"][name] for r in rows]
        assert all(b <= a * (1 + 1e-6) for a, b in zip(seq, seq[1:])), (name, seq)
    need = _case(crlb, "steady", 4)["window_for_target"]
    assert need["L"] == {"periods": 16, "from": "measured"}


def test_a_load_step_is_what_reveals_C(crlb):
    steady = _case(crlb, "steady", 4)["rows"][-1]["crlb_rel"]["C"]
    step = _case(crlb, "load_step", 4)["rows"][-1]["crlb_rel"]["C"]
    assert step < 0.5 * steady


def test_cli_json_and_plot(tmp_path, capsys):
    png = tmp_path / "crlb.png"
    assert main(["identifiability", str(SPEC), "--windows", "16,32", "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["windows"] == [16, 32] and len(out["cases"]) == 6 and png.stat().st_size > 1000
    assert main(["identifiability", str(SPEC), "--windows", "16,1"]) == 2
    assert "--windows" in capsys.readouterr().err


def test_least_squares_recovers_the_parameters_from_clean_samples(spec):
    """The baseline's Levenberg-Marquardt, from a prior 10 % off, on noiseless samples of a
    window where L and R are observable (the others held at their true values)."""
    from pinn import baselines
    win = I.window(spec, "steady", 64)
    p_true = I.nominal_parameters(spec)
    p_true[5:7] = I.periodic_orbit(spec, p_true, win.d[0], False)
    inst = [I.INSTANTS.index(i) for i in I.SAMPLINGS[4]]
    y, _ = I.simulate(p_true[None], win, spec.converter.V_in, spec.T_s)
    p0 = p_true.copy()
    p0[0] *= 1.1
    p0[2] *= 0.9
    fit = baselines.least_squares(spec, win, inst, y[0][:, inst, :], p0, free=[0, 2, 5, 6])
    assert fit.converged
    assert abs(fit.p[0] / p_true[0] - 1) < 1e-6 and abs(fit.p[2] / p_true[2] - 1) < 1e-6


def test_the_ekf_learns_L_and_R_where_they_are_observable(spec):
    """The EKF baseline, from a prior 10 % off, on noisy samples (4 per period, 256 periods)."""
    from pinn import baselines
    win = I.window(spec, "steady", 256)
    p_true = I.nominal_parameters(spec)
    p_true[5:7] = I.periodic_orbit(spec, p_true, win.d[0], False)
    inst = [I.INSTANTS.index(i) for i in I.SAMPLINGS[4]]
    y, _ = I.simulate(p_true[None], win, spec.converter.V_in, spec.T_s)
    y = y[0][:, inst, :] + np.random.default_rng(4).standard_normal(y[0][:, inst, :].shape) * I.adc_sigma(spec)
    p0 = p_true.copy()
    p0[:5] *= 1.1
    est = baselines.ekf(spec, win, inst, y, p0, prior_error=0.1)
    assert abs(est[0] / p_true[0] - 1) < 0.002          # the CRLB here: 0.015 %
    assert abs(est[2] / p_true[2] - 1) < 0.03           # 0.45 %


def test_the_ekf_drift_prior_is_the_identifiers_training_distribution(spec):
    """pinn.identifier.drift_prior, the EKF's prior for the like-for-like comparison, is the centre and
    spread of the parameters pinn.identifier.windows draws."""
    from pinn import identifier as ID
    R = spec.converter.R_load
    theta = ID.windows(spec, np.random.default_rng(5), 20000, 2, "steady", R=R).theta
    mean, sd = ID.drift_prior(spec, R)
    np.testing.assert_allclose(theta.mean(0), mean, rtol=0.01)
    np.testing.assert_allclose(theta.std(0), sd, rtol=0.03)
