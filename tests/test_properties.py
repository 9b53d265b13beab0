"""Property-based tests (hypothesis): tau*, the load estimator near zero current, d_ss at the
envelope's edges. Each compares the fixed-point emulator with the float reference."""
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from codegen.check.verify import quantised
from codegen.core import emulator
from codegen.core import model as M
from codegen.core.reference import build_reference
from codegen.fxp import fixed as F
from codegen.pipeline import compile_spec

from .conftest import edited_spec

SETTINGS = settings(max_examples=150, deadline=None)


@pytest.fixture(scope="module")
def comp():
    """The shipped spec taking the v_o sample as v_C (controller.esr_compensation off): these are
    properties of Eq. 23-26 on v_C; tests/test_esr.py checks the correction to v_C."""
    return compile_spec(edited_spec(controller__esr_compensation=False))


@pytest.fixture(scope="module")
def ref(comp):
    return build_reference(comp.program)


def _leaves(comp, **si):
    """SI scalars -> (int leaves, SI leaves as the C sees them)."""
    base = {"i_L": 1.0, "v_C": 24.0, "v_in": 12.0, "u_prev": 0.0, "d_prev": 0.5, "G_hat": 0.01, "v_C_prev": 24.0,
            "i_D_avg": 0.5, "integ": 0.0}
    if comp.program.model_params:
        base.update(M.nominal_model_params(comp.spec))
    base.update({k: 0.0 for k in ("trip", "uvlo", "frozen") if k in comp.program.state})     # running, no trip
    base.update({k: v for k, v in (("v_C_seen", 24.0), ("off_last", 0.0)) if k in comp.program.state})
    base.update(si)
    if "v_C_prior" in comp.program.state:          # the observer's prior: this sample, unless a test says
        base.setdefault("v_C_prior", base["v_C"])
    vec = quantised(comp, {k: [v] for k, v in base.items()})
    return vec.ints, vec.si


def _prologue(comp, ref, **si):
    ints, real = _leaves(comp, **si)
    fx = emulator.run(comp.graph, ints)
    fl = ref.evaluate(real)
    g = comp.graph
    return {k: (fx.outputs[k][0] * 2.0 ** -g.nodes[g.prologue_out[k]].q, float(fl[k][0]),
                g.nodes[g.prologue_out[k]].err) for k in ("G_f", "d_ss", "i_L_ref", "G_k")}


# --- tau* -------------------------------------------------------------------------------
_h, _i, _sig = sp.symbols("h i sigma", real=True)
# the model's own tau, with coefficients chosen so that the off-mode fall per period is sigma
_tau_expr = M.off_interval((_i, sp.Integer(0)), _h, 0, 0, 0, 0, -_sig, "tau")[0][0][1]
TAU = sp.lambdify((_i, _sig, _h), _tau_expr.rewrite(sp.Min).subs(M.eps_tau, M.EPS_TAU), "math")


@SETTINGS
@given(i=st.floats(0, 16), sigma=st.floats(-5, 10), h=st.floats(0.05, 1))
def test_tau_is_the_zero_crossing_of_the_off_interval(i, sigma, h):
    """tau in [0, 1]; tau*h is where the Euler line i - sigma*t reaches zero (clamped to h)."""
    tau = float(TAU(i, sigma, h))
    assert 0.0 <= tau <= 1.0
    if sigma * h >= M.EPS_TAU:
        exact = min(h, i / sigma)
        assert abs(tau * h - exact) <= 1e-12 * (1 + exact)
        if tau < 1:
            assert abs(i - sigma * tau * h) <= 1e-9 * (1 + i)
    if i >= sigma * h and sigma * h >= M.EPS_TAU:
        assert tau == 1.0                       # CCM: the current never reaches zero
    if i == 0 and sigma > 0:
        assert tau == 0.0                       # DCM: no diode conduction


@SETTINGS
@given(n=st.integers(0, 2 ** 31 - 1), m=st.integers(1, 2 ** 31 - 1))
def test_ratio01_primitive_is_floor_of_exact_quotient(n, m):
    got = int(F.ratio01(np.int64(n), np.int64(m)))
    want = 2 ** 30 if n >= m else (n * 2 ** 30) // m
    assert got == want


def test_tau_matches_the_symbolic_derivation():
    """The guarded ratio equals tau_star_time (Eq. 20-21 re-derived) away from the floor."""
    rng = np.random.default_rng(0)
    x = sp.Matrix([M.i_L, M.v_C])
    h = sp.Symbol("h", positive=True)
    vals = {M.L: 10e-6, M.C: 1030e-6, M.R_L: 0.02, M.R_C: 0.005, M.R: 100.0, M.T_s: 1 / 600e3}
    t_star = sp.lambdify((M.i_L, M.v_C, M.V_in, h), M.tau_star_time(x, M.V_in, h).subs(vals), "math")
    A, b = M.modes()["off"].A.subs(vals), M.modes()["off"].b.subs(vals)
    for _ in range(300):
        i, v, vin, hh = rng.uniform(0, 5), rng.uniform(5, 40), rng.uniform(9, 15), rng.uniform(0.1, 1) / 600e3
        sigma = -float((A * sp.Matrix([i, v]) + b * vin)[0]) / 600e3      # A per period
        tau = float(TAU(i, sigma, hh * 600e3))
        if sigma * hh * 600e3 >= M.EPS_TAU:
            assert abs(tau * hh - t_star(i, v, vin, hh)) <= 1e-9 * hh


# --- load estimator near zero current ------------------------------------------------------
@SETTINGS
@given(i_d=st.floats(0, 1e-3), v=st.floats(0, 1.0), dv=st.floats(-1e-3, 1e-3), g=st.floats(0.001, 0.1))
def test_estimator_near_zero_current_and_voltage(comp, ref, i_d, v, dv, g):
    """No division by a tiny number: G stays finite, inside [G_min, G_max], within its bound."""
    r = _prologue(comp, ref, i_D_avg=i_d, v_C=v, v_C_prev=max(0.0, v - dv), G_hat=g, i_L=0.0)
    fx, fl, err = r["G_f"]
    env = comp.spec.envelope
    assert np.isfinite(fl) and np.isfinite(fx)
    assert 1 / env.R_load[1] - 1e-9 <= fx <= 1 / env.R_load[0] + 1e-9
    assert abs(fx - fl) <= err + 1e-12
    fxk, flk, errk = r["G_k"]
    assert abs(fxk - flk) <= errk + 1e-12


@SETTINGS
@given(i_d=st.floats(0, 16), v=st.floats(5, 50), g=st.floats(0.001, 0.1))
def test_estimator_in_dcm_uses_diode_current(comp, ref, i_d, v, g):
    """With a steady v_C the instantaneous conductance is i_D_avg / v_C (Eq. 24 corrected)."""
    r = _prologue(comp, ref, i_D_avg=i_d, v_C=v, v_C_prev=v, G_hat=g, i_L=0.0)
    fxk, flk, errk = r["G_k"]
    assert abs(flk - i_d / v) <= 1e-6 * (1 + i_d / v)
    assert abs(fxk - flk) <= errk + 1e-12


# --- d_ss at the envelope's edges ----------------------------------------------------------
@SETTINGS
@given(vin=st.sampled_from(["lo", "hi", "mid"]), r=st.sampled_from(["lo", "hi", "mid"]),
       jitter=st.floats(-0.01, 0.01))
def test_d_ss_at_envelope_edges(comp, ref, vin, r, jitter):
    env, ctl, conv = comp.spec.envelope, comp.spec.controller, comp.spec.converter
    pick = {"lo": 0, "hi": 1}
    v = env.V_in[pick[vin]] if vin in pick else conv.V_in
    R = env.R_load[pick[r]] if r in pick else conv.R_load
    g = min(max(1 / R * (1 + jitter), 1 / env.R_load[1]), 1 / env.R_load[0])
    # beta filter with a steady v_C and i_D = v_C g keeps G at g: d_ss = Eq. 26 at R = 1/g
    res = _prologue(comp, ref, v_in=v, G_hat=g, i_D_avg=24.0 * g, v_C=24.0, v_C_prev=24.0)
    fx, fl, err = res["d_ss"]
    want = min(max(M.steady_state_duty(v, conv.V_o_ref, 1 / g, conv.R_L, conv.R_C), ctl.d_min), ctl.d_max)
    assert ctl.d_min - 1e-9 <= fx <= ctl.d_max + 1e-9
    assert abs(fl - float(want)) <= 1e-6
    assert abs(fx - fl) <= err + 1e-12


def test_d_ss_increases_with_load_resistance(comp, ref):
    vals = [_prologue(comp, ref, G_hat=1 / R, i_D_avg=24.0 / R)["d_ss"][1] for R in (10, 20, 50, 100, 500, 1000)]
    assert all(a <= b + 1e-12 for a, b in zip(vals, vals[1:]))
