"""One-period prediction of the controller's model (Heun per interval, the guarded-ratio
tau for DCM: codegen.core.model.period_prediction) against the exact piecewise-linear solution
of the same circuit (matrix exponentials per interval and the exact diode turn-off instant,
sim.plant.Affine2), over the envelope: i_L in [0, i_L,max], v_C in [V_in,min, v_C,max], V_in,
R (log-uniform), u and d in D: the end state and the period-average i_L (what the cost
tracks). Issue 9's target: within 2 mA or 0.1 % at the 99.9th percentile. With
sampling.pwm_periods > 1 the period is the control period, against as many exact switching
periods (docs/timing.md)."""
from __future__ import annotations

import sys

import numpy as np
from common import finish, parser

from codegen.core import model as M
from codegen.spec.parse import load_spec
from sim.plant import model_circuit_control_period

TARGET_A, TARGET_REL = 2e-3, 1e-3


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
    u = np.array(spec.controller.patterns)[rng.integers(0, len(spec.controller.patterns), n)]   # the candidates' u
    f = M.prediction_functions(spec)
    got = np.zeros((n, 3))
    for u_ in (0, 1):
        m = u == u_
        for col in range(3):
            got[m, col] = f[u_][col](i0[m], v0[m], vin[m], G[m], d[m])
    want = np.array([model_circuit_control_period(spec.converter, spec.T_pwm, spec.pwm_periods, u[k], i0[k], v0[k],
                                                  vin[k], G[k], d[k]) for k in range(n)])
    res = {"spec": spec.name, "vectors": n, "target_A": TARGET_A, "target_rel": TARGET_REL}
    for col, name in ((0, "i_L"), (1, "v_C"), (2, "i_L_avg")):
        err = np.abs(got[:, col] - want[:, col])
        # within when |error| <= 2 mA or <= 0.1 % of the value (the looser of the two)
        excess = err / np.maximum(0.0 if name == "v_C" else TARGET_A, TARGET_REL * np.abs(want[:, col]))
        worst = int(np.argmax(err))
        res[name] = {"p99_9_abs": float(np.quantile(err, 0.999)), "max_abs": float(err.max()),
                     "p99_9_excess": float(np.quantile(excess, 0.999)), "within": bool(np.quantile(excess, 0.999) <= 1),
                     "worst": {"u": int(u[worst]), "i_L": float(i0[worst]), "v_C": float(v0[worst]),
                               "V_in": float(vin[worst]), "R": float(1 / G[worst]), "d": float(d[worst]),
                               "model": float(got[worst, col]), "exact": float(want[worst, col])}}

    def human(r):
        print(f"{r['spec']}: one-period prediction vs the exact piecewise-linear solution, {r['vectors']} vectors")
        for name in ("i_L", "v_C", "i_L_avg"):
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
