"""The symbolic model: Eq. 19 term by term, Heun's step, tau, the pwm/switched relation."""
import copy

import numpy as np
import sympy as sp
import yaml

from codegen.core import model as M
from codegen.core.contract import ccm_boundary
from codegen.core.reference import build_reference
from codegen.pipeline import compile_spec
from codegen.spec.parse import parse_spec

from .conftest import SPEC

x = sp.Matrix([M.i_L, M.v_C])


def _zero(e):
    return sp.simplify(e) == 0


def test_eq19_reproduces_the_modes_term_by_term():
    """Forward Euler of each mode row == Phi(tau) x + Gamma(x) u + Xi(tau) V_in (Eq. 19)."""
    modes = M.modes()
    for mode, tau_, u_ in (("on", 1, 1), ("off", 1, 0), ("dcm", 0, 0)):
        Phi, Gamma, Xi, _, _ = M.eq19_matrices(tau_)
        eq19 = Phi * x + Gamma * u_ + Xi * M.V_in
        euler = M.euler_step(modes[mode], x, M.T_s)
        if mode == "dcm":           # in DCM the inductor current is zero: only v_C evolves
            euler = euler.subs(M.i_L, 0)
            eq19 = eq19.subs(M.i_L, 0)
        for r in range(2):
            # compare coefficient by coefficient of i_L, v_C and V_in
            diff = sp.expand(sp.together(eq19[r] - euler[r]))
            for var in (M.i_L, M.v_C, M.V_in):
                assert _zero(diff.coeff(var)), (mode, r, var)
            assert _zero(diff.subs({M.i_L: 0, M.v_C: 0, M.V_in: 0}))


def test_eq19_output_equation():
    """y = Upsilon x + Pi u reproduces v_o of each mode (DESIGN §2 table)."""
    modes = M.modes()
    for mode, tau_, u_ in (("on", 1, 1), ("off", 1, 0), ("dcm", 0, 0)):
        _, _, _, Ups, Pi = M.eq19_matrices(tau_)
        y = Ups * x + Pi * u_
        assert _zero(y[0] - M.i_L)
        assert _zero(y[1] - (modes[mode].c_out * x)[0]), mode


def test_eq19_mismatch_would_be_caught():
    """The comparison above fails for a wrong model (the test can fail)."""
    Phi, Gamma, Xi, _, _ = M.eq19_matrices(1)
    wrong = M.modes()["off"].A.copy()
    wrong[0, 1] *= 2
    euler = x + M.T_s * (wrong * x + M.modes()["off"].b * M.V_in)
    assert not _zero(sp.expand(sp.together((Phi * x + Xi * M.V_in)[0] - euler[0])))


def test_heun_is_second_order_taylor_for_linear_modes():
    h = sp.Symbol("h", positive=True)
    for m in M.modes().values():
        step = M.heun_step(m.A, m.b, x, M.V_in, h)
        f = m.A * x + m.b * M.V_in
        taylor = x + h * f + h ** 2 / 2 * m.A * f
        assert all(_zero(sp.expand(step[r] - taylor[r])) for r in range(2))


def test_compiled_intervals_match_heun_of_the_modes(spec):
    """on_interval/off_interval (the compiled forms) equal Heun's method of the symbolic modes."""
    h = sp.Symbol("h", positive=True)
    G = sp.Symbol("G", positive=True)
    R_ = 1 / G
    md = M.modes(R_)
    k_R = 1 / (1 + M.R_C * G)
    a_vv = -M.T_s * G * k_R / M.C
    a_ii = -M.T_s * (M.R_L + M.R_C * k_R) / M.L
    a_iv = -M.T_s * k_R / M.L
    a_vi = M.T_s * k_R / M.C
    b_v = M.T_s * M.V_in / M.L
    i1, v1 = M.on_interval((M.i_L, M.v_C), h, -M.T_s * M.R_L / M.L, a_vv, b_v)
    ref = M.heun_step(md["on"].A, md["on"].b, x, M.V_in, h * M.T_s)
    assert _zero(sp.simplify(i1 - ref[0])) and _zero(sp.simplify(v1 - ref[1]))
    # off interval with tau = 1 (CCM throughout) is Heun of A_off
    _, i2, v2, _, _, dv = M.off_interval((M.i_L, M.v_C), h, a_ii, a_iv, a_vi, a_vv, b_v, "tau")
    assert _zero(sp.simplify(dv - (v2 - M.v_C)))      # the change, summed without taking v2 - v (pwm_periods)
    t = sp.Symbol("tau", real=True)
    ref = M.heun_step(md["off"].A, md["off"].b, x, M.V_in, h * M.T_s)
    assert _zero(sp.simplify(v2.subs(t, 1) - ref[1]))
    assert isinstance(i2, sp.Max)          # i_L >= 0 at the end: the diode blocks reverse current
    i2_ccm = next(a for a in i2.args if a != 0)
    assert _zero(sp.simplify(i2_ccm.subs(t, 1) - ref[0]))
    # tau = 0 (DCM): the inductor current stays, v_C decays as in the DCM mode
    ref = M.heun_step(md["dcm"].A, md["dcm"].b, x, M.V_in, h * M.T_s)
    assert _zero(sp.simplify(v2.subs(t, 0) - ref[1]))


def _spec_with(**controller):
    data = yaml.safe_load(SPEC.read_text())
    data["controller"].update(copy.deepcopy(controller))
    return parse_spec(data, spec_dir=str(SPEC.parent))


def test_pwm_reduces_to_switched_at_d_0_and_1():
    """DESIGN §3.5: for d in {0, 1} the pwm model is the switched model."""
    # (without delay compensation, whose prologue prediction uses each model's own d_prev)
    # (and without the ESR correction, which refuses a duty of 0 or 1, and the observer, whose prior
    # is the delay compensation's)
    plain = {"delay_compensation": False, "esr_compensation": False, "observer_gain": 1.0}
    pwm = build_reference(compile_spec(_spec_with(duty_set=[0.0, 1.0], **plain), with_pinn=False).program)
    sw = build_reference(compile_spec(_spec_with(duty_set=[0.0, 1.0], model="switched", **plain),
                                      with_pinn=False).program)
    rng = np.random.default_rng(1)
    n = 200
    leaves = {"i_L": rng.uniform(0, 10, n), "v_C": rng.uniform(15, 30, n), "v_in": rng.uniform(10, 14, n),
              "u_prev": rng.integers(0, 2, n).astype(float), "d_prev": np.full(n, 0.5), "G_hat": rng.uniform(0.002, 0.08, n),
              "v_C_prev": rng.uniform(15, 30, n), "i_D_avg": rng.uniform(0, 5, n), "integ": rng.uniform(-1, 1, n),
              "trip": np.zeros(n), "uvlo": np.zeros(n), "frozen": np.zeros(n)}
    leaves["i_L"][:20] = 0.0
    leaves.update({k: np.full(n, v) for k, v in M.nominal_model_params(_spec_with()).items()})
    a, b = pwm.evaluate(leaves), sw.evaluate(leaves)
    # candidate order k = u*M + j with D = (0, 1): pwm(u, d=1) == switched(u=1), pwm(u, d=0) == switched(u=0)
    for name in ("i_L_pred_all", "v_C_pred_all"):
        for u_ in (0, 1):
            np.testing.assert_allclose(a[name][:, 2 * u_ + 1], b[name][:, 3], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(a[name][:, 2 * u_ + 0], b[name][:, 0], rtol=1e-12, atol=1e-12)


def test_dcm_prediction_never_reverses_current(comp):
    ref = build_reference(comp.program)
    n = 500
    rng = np.random.default_rng(2)
    leaves = {"i_L": rng.uniform(0, 0.5, n), "v_C": rng.uniform(20, 40, n), "v_in": rng.uniform(9, 15, n),
              "u_prev": np.zeros(n), "d_prev": np.full(n, 0.5), "G_hat": np.full(n, 0.002), "v_C_prev": rng.uniform(20, 40, n),
              "i_D_avg": np.zeros(n), "integ": np.zeros(n), "trip": np.zeros(n), "uvlo": np.zeros(n),
              "frozen": np.zeros(n), "off_last": rng.integers(0, 2, n).astype(float)}
    leaves["v_C_seen"] = leaves["v_C_prior"] = leaves["v_C"]
    leaves = {k: v for k, v in leaves.items() if k in comp.program.inputs + comp.program.state}
    leaves.update({k: np.full(n, v) for k, v in M.nominal_model_params(comp.spec).items()})
    out = ref.evaluate(leaves)
    assert np.all(out["i_L_pred_all"] >= 0)


def test_boundary_load_formula():
    # K = 2L/(R T_s) = D(1-D)^2 at the boundary
    _, R = ccm_boundary(12.0, 24.0, 1 / 600e3, 10e-6)
    D = 0.5
    assert abs(2 * 10e-6 / (R / 600e3) - D * (1 - D) ** 2) < 1e-12


def test_float_reference_equals_sympys_own_evaluation(comp):
    """The CasADi reference is built from the lowered IR through the operation table; sympy
    evaluates the step program's bindings directly. They must agree, so that a lowering
    mistake cannot hide behind a reference that shares it."""
    prog = comp.program
    rng = np.random.default_rng(11)
    n = 200
    spec = comp.spec
    leaves = {"i_L": rng.uniform(-1, 12, n), "v_C": rng.uniform(5, 45, n), "v_in": rng.uniform(9, 15, n),
              "u_prev": rng.integers(0, 2, n).astype(float), "d_prev": rng.choice(np.array(spec.controller.duty_set), n),
              "G_hat": rng.uniform(0.002, 0.08, n), "v_C_prev": rng.uniform(5, 45, n),
              "i_D_avg": rng.uniform(0, 5, n), "integ": rng.uniform(-3, 3, n),
              "trip": rng.choice(np.array([0.0, 1.0, 300.0]), n), "uvlo": rng.integers(0, 2, n).astype(float),
              "frozen": rng.choice(np.array([0.0, 127.0, 128.0]), n), "v_C_seen": rng.uniform(5, 45, n),
              "off_last": rng.integers(0, 2, n).astype(float), "v_C_prior": rng.uniform(5, 45, n)}
    leaves["i_L"][:20] = 15.0                      # some vectors trip the over-current protection
    leaves = {k: v for k, v in leaves.items() if k in prog.inputs + prog.state}
    leaves.update({k: np.full(n, v) for k, v in M.nominal_model_params(spec).items()})
    ref = build_reference(prog).evaluate(leaves)
    values = {sp.Symbol(k, real=True): np.asarray(v, dtype=float) for k, v in leaves.items()}
    values.update({k: float(v) for k, v in prog.params.items()})

    def bind(b, scope):
        expr = b.expr.rewrite(sp.Min)
        syms = sorted(expr.free_symbols, key=str)
        scope[b.symbol] = np.broadcast_to(sp.lambdify(syms, expr, "numpy")(*[scope[x] for x in syms]), (n,))
    for b in prog.prologue:
        bind(b, values)
    names = ("G_f", "d_ss", "i_L_ref", "integ_next") + (("protect", "trip_next", "uvlo_next") if spec.ratings else ())
    for name in names:
        assert np.allclose(values[sp.Symbol(name, real=True)], ref[name], rtol=1e-9, atol=1e-9), name
    for u_ in (0, 1):
        for j, dv in enumerate(prog.duty_set):
            scope = dict(values)
            scope[M.d] = dv
            for b in prog.candidates[u_]:
                bind(b, scope)
            k = u_ * len(prog.duty_set) + j
            for name in ("J", "i_L_pred", "v_C_pred"):
                want = scope[sp.Symbol(name, real=True)]
                assert np.allclose(want, ref[f"{name}_all"][:, k], rtol=1e-9, atol=1e-9), (name, u_, j)


def test_one_period_prediction_matches_the_exact_piecewise_linear_period(spec):
    """Issue 9: the candidates' prediction (Heun per interval, CCM/DCM by the sign of Heun's
    end current, the diode's turn-off from the chord or Heun's parabola) against the exact
    solution of the same circuit, within 2 mA or 0.1 % over the envelope, DCM included.
    (The Euler crossing this replaced was 9.7 mA off where the current ends near zero.)"""
    from sim.plant import model_circuit_period
    env, D = spec.envelope, np.array(spec.controller.duty_set)
    rng = np.random.default_rng(3)
    n = 3000
    i0, v0 = rng.uniform(0, env.i_L[1], n), rng.uniform(env.V_in[0], env.v_C[1], n)
    vin = rng.uniform(*env.V_in, n)
    G = np.exp(rng.uniform(np.log(1 / env.R_load[1]), np.log(1 / env.R_load[0]), n))
    d, u = D[rng.integers(0, len(D), n)], rng.integers(0, 2, n)
    f = M.prediction_functions(spec)
    got = np.array([[f[u[k]][c](i0[k], v0[k], vin[k], G[k], d[k]) for c in range(3)] for k in range(n)])
    want = np.array([model_circuit_period(spec.converter, spec.T_s, u[k], i0[k], v0[k], vin[k], G[k], d[k])
                     for k in range(n)])
    err = np.abs(got - want)
    assert np.mean(want[:, 0] == 0.0) > 0.02              # the sample holds DCM periods
    assert np.all(err[:, 0] <= np.maximum(2e-3, 1e-3 * np.abs(want[:, 0])))
    assert np.all(err[:, 1] <= 1e-3 * np.abs(want[:, 1]))
    assert np.all(err[:, 2] <= np.maximum(2e-3, 1e-3 * np.abs(want[:, 2])))


def test_the_reference_on_rows_equals_its_scalar_functions(comp):
    """From reference.VECTORISE_FROM vectors on, evaluate() runs the MX row functions; below,
    the SX scalar functions by map. Both are the same lowering: every value agrees to rounding
    (SX folds some constants as it builds) and every decision is the same."""
    from codegen.check.verify import make_vectors
    from codegen.core import reference as R
    vec = make_vectors(comp, R.VECTORISE_FROM, seed=5)
    ref = build_reference(comp.program)
    rows = ref.evaluate(vec.si)
    scalar = build_reference(comp.program)
    scalar.graph = None                            # no rows: the map path
    one = scalar.evaluate(vec.si)
    assert sorted(rows) == sorted(one)
    for k in rows:
        a, b = np.asarray(rows[k], dtype=float), np.asarray(one[k], dtype=float)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9, err_msg=k)
    assert np.array_equal(rows["k_opt_enumerate"], one["k_opt_enumerate"])
    assert np.array_equal(rows["k_opt"], one["k_opt"])
