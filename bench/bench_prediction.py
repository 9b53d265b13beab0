"""One-period prediction of the controller's model (Heun per interval, the guarded-ratio
tau for DCM: codegen.model.period_prediction) against the exact piecewise-linear solution
of the same circuit (matrix exponentials per interval and the exact diode turn-off instant,
sim.plant.Affine2), over the envelope: i_L in [0, i_L,max], v_C in [V_in,min, v_C,max], V_in,
R (log-uniform), u and d in D. Issue 9's target: within 2 mA or 0.1 % at the 99.9th
percentile."""
from __future__ import annotations

import sys

import numpy as np
import sympy as sp

from common import finish, parser

from codegen import model as M
from codegen.spec import load_spec
from sim.plant import Affine2

TARGET_A, TARGET_REL = 2e-3, 1e-3


def model_functions(spec):
    """(i, v, V_in, G, d) -> (i_L, v_C) after one period, per u, in float (numpy)."""
    c, T = spec.converter, spec.T_s
    i, v, vin, G, dd = sp.symbols("i v vin G dd", real=True)
    k_R = 1 / (1 + c.R_C * G)
    coeffs = (-T * c.R_L / c.L, -T * G * k_R / c.C, -T * (c.R_L + c.R_C * k_R) / c.L, -T * k_R / c.L,
              T * k_R / c.C, T * vin / c.L)
    out = {}
    for u_ in (0, 1):
        binds = {}

        def let(name, expr, doc, binds=binds):
            s = sp.Symbol(name, real=True)
            binds[s] = expr
            return s
        pr = M.period_prediction(let, "", (i, v), u_, dd, spec.controller.model, coeffs)
        fns = []
        for key in ("i_p", "v_p"):
            e = sp.sympify(pr[key])
            while e.free_symbols & set(binds):
                e = e.subs(binds)
            e = e.subs(M.eps_tau, M.EPS_TAU).replace(lambda x: isinstance(x, M.ratio01),
                                                     lambda x: sp.Min(1, x.args[0] / x.args[1]))
            fns.append(sp.lambdify((i, v, vin, G, dd), e, "numpy"))
        out[u_] = fns
    return out


def exact(spec, u_, i0, v0, V_in, G, d):
    c, T = spec.converter, spec.T_s
    R = 1 / G
    Rt, k = R + c.R_C, R / (R + c.R_C)
    on = Affine2(-c.R_L / c.L, 0.0, 0.0, -1 / (Rt * c.C), V_in / c.L, 0.0)
    off = Affine2(-(c.R_L + c.R_C * k) / c.L, -k / c.L, R / (Rt * c.C), -1 / (Rt * c.C), V_in / c.L, 0.0)
    dcm = Affine2(0.0, 0.0, 0.0, -1 / (Rt * c.C), 0.0, 0.0)

    def off_for(x, h):
        if h <= 0:
            return x
        if x[0] <= 0 and V_in - k * x[1] <= 0:
            return 0.0, dcm.propagate(0.0, x[1], h)[1]
        i1, v1 = off.propagate(max(x[0], 0.0), x[1], h)
        if i1 > 0:
            return i1, v1
        t = off.zero_crossing(max(x[0], 0.0), x[1], h)
        return 0.0, dcm.propagate(0.0, off.propagate(max(x[0], 0.0), x[1], t)[1], h - t)[1]

    def on_for(x, h):
        return on.propagate(max(x[0], 0.0), x[1], h) if h > 0 else x
    x = (i0, v0)
    return off_for(on_for(x, d * T), (1 - d) * T) if u_ == 1 else on_for(off_for(x, (1 - d) * T), d * T)


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--vectors", type=int, default=50_000)
    a = ap.parse_args()
    spec = load_spec(a.spec)
    env, D = spec.envelope, np.array(spec.controller.duty_set)
    rng = np.random.default_rng(0)
    n = a.vectors
    i0 = rng.uniform(0, env.i_L[1], n)
    v0 = rng.uniform(env.V_in[0], env.v_C[1], n)
    vin = rng.uniform(*env.V_in, n)
    G = np.exp(rng.uniform(np.log(1 / env.R_load[1]), np.log(1 / env.R_load[0]), n))
    d = D[rng.integers(0, len(D), n)]
    u = rng.integers(0, 2, n)
    f = model_functions(spec)
    got = np.zeros((n, 2))
    for u_ in (0, 1):
        m = u == u_
        got[m, 0] = f[u_][0](i0[m], v0[m], vin[m], G[m], d[m])
        got[m, 1] = f[u_][1](i0[m], v0[m], vin[m], G[m], d[m])
    want = np.array([exact(spec, u[k], i0[k], v0[k], vin[k], G[k], d[k]) for k in range(n)])
    res = {"spec": spec.name, "vectors": n, "target_A": TARGET_A, "target_rel": TARGET_REL}
    for col, name in ((0, "i_L"), (1, "v_C")):
        err = np.abs(got[:, col] - want[:, col])
        # within when |error| <= 2 mA or <= 0.1 % of the value (the looser of the two)
        excess = err / np.maximum(TARGET_A if name == "i_L" else 0.0, TARGET_REL * np.abs(want[:, col]))
        worst = int(np.argmax(err))
        res[name] = {"p99_9_abs": float(np.quantile(err, 0.999)), "max_abs": float(err.max()),
                     "p99_9_excess": float(np.quantile(excess, 0.999)), "within": bool(np.quantile(excess, 0.999) <= 1),
                     "worst": {"u": int(u[worst]), "i_L": float(i0[worst]), "v_C": float(v0[worst]),
                               "V_in": float(vin[worst]), "R": float(1 / G[worst]), "d": float(d[worst]),
                               "model": float(got[worst, col]), "exact": float(want[worst, col])}}

    def human(r):
        print(f"{r['spec']}: one-period prediction vs the exact piecewise-linear solution, {r['vectors']} vectors")
        for name in ("i_L", "v_C"):
            x = r[name]
            w = x["worst"]
            print(f"  {name}: 99.9th percentile |error| {x['p99_9_abs']:.3g}, max {x['max_abs']:.3g}; "
                  f"{'within' if x['within'] else 'OUTSIDE'} 2 mA / 0.1 % (99.9th percentile of error/limit "
                  f"{x['p99_9_excess']:.2f})")
            print(f"    worst: u={w['u']} i_L={w['i_L']:.3f} A v_C={w['v_C']:.2f} V V_in={w['V_in']:.2f} V "
                  f"R={w['R']:.1f} ohm d={w['d']:.2f}: model {w['model']:.5g}, exact {w['exact']:.5g}")
    return finish(res, a.json, human)


if __name__ == "__main__":
    sys.exit(main())
