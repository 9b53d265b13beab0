"""Capacitor health (issue 12 item 6a, pinn/health.py) in the loop: the monitor beside the
generated step (nominal model) on every scenario of the spec. Per scenario: the windows it
closed, the flags it raised, and its ESR and C estimates with their sigmas. On the ageing
scenario (a ``plant_ramp`` on C or R_C): when each parameter crossed its end-of-life threshold
(``health.C_min``, ``health.ESR_max``), when its flag tripped, and the latency (target: within
10 ms, and no flag in any other scenario).

``--limit``: the monitor as an estimator of R_C and C against the physical limit, on the
CRLB's own windows (pinn/identifiability.py: the exact switched model at the nominal design,
and at 24 and 12 ohm; steady, four samples in every period, the spec's ADC noise; 200
realisations per window length), beside the CRLB of the same window.

    python bench/bench_health.py [SPEC] [--json] [--scenario NAME ...] [--limit]
"""
from __future__ import annotations

import sys

import numpy as np
from common import finish, parser

from codegen.pipeline import compile_spec
from codegen.spec.parse import load_spec
from pinn.health import MonitoredMPC, estimate, flag_times, normal_equations
from sim.loop import run


def against_limit(spec, periods: int, R: float, trials: int = 200, seed: int = 3) -> dict:
    """RMS and mean error of the monitor's ESR and C on ``trials`` noisy steady windows of the
    CRLB's model at the nominal design with the load R, its mean sigma, and the CRLB of the
    window."""
    from dataclasses import replace

    from pinn import identifiability as I
    from pinn import identifier as ID
    from pinn.identifiability import adc_sigma
    spec = replace(spec, converter=replace(spec.converter, R_load=R))
    rng = np.random.default_rng(seed)
    nom = I.nominal_parameters(spec)
    w = ID.windows(spec, rng, trials, periods, "steady", V_in=spec.converter.V_in, R=spec.converter.R_load,
                   theta=np.repeat(nom[None, :5], trials, 0), transient=False, keep_samples=True)
    T, d = spec.T_s, w.window.d
    every = np.ones(len(d), dtype=bool)           # every period on first: each start follows an off interval
    every[0] = False                               # the window's first: its predecessor is not known
    est = np.array([estimate(*normal_equations(w.y[t], d * T / 2, d * T / 2, (1 - d) * T / 2,
                                               float(adc_sigma(spec)[1]), every),
                             spec.converter.C, spec.converter.R_C) for t in range(trials)])
    F, p_orbit = I.fisher_per_period(spec, "steady", periods)
    bound = dict(zip(I.PARAMS, I.crlb(F.sum(axis=(0, 1)), p_orbit, "steady")))
    out = {"periods": periods, "R_load": R, "trials": trials}
    for name, col, sig in (("R_C", 0, 1), ("C", 2, 3)):
        err = est[:, col] - 1
        out[name] = {"rms": float(np.sqrt(np.mean(err ** 2))), "mean": float(np.mean(err)),
                     "sigma": float(np.mean(est[:, sig])), "crlb": float(bound[name])}
    return out


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--scenario", action="append", help="only these scenarios (default: all)")
    ap.add_argument("--limit", action="store_true", help="also against the CRLB on its own windows")
    a = ap.parse_args()
    spec = load_spec(a.spec)
    limit = ([against_limit(spec, n, R) for R in (spec.converter.R_load, 24.0, 12.0) for n in (256, 1024, 4096)]
             if a.limit else [])
    comp = compile_spec(spec, with_pinn=False)
    rows = []
    for sc in spec.scenarios:
        if a.scenario and sc.name not in a.scenario:
            continue
        ctl = MonitoredMPC(comp)
        r = run(spec, sc, ctl)
        h = ctl.health
        times = flag_times(spec, sc, h, r)
        row = {"scenario": sc.name, "windows": len(h.estimates),
               "flags_s": {k: t for k, (_, t) in times.items() if t is not None},
               "ESR": [(round(e.ESR_ratio, 4), round(e.ESR_sigma, 4)) for e in h.estimates],
               "steady": [e.steady for e in h.estimates],
               "C": [(round(e.C_ratio, 4), round(e.C_sigma, 4)) for e in h.estimates]}
        row["crossed_s"] = {k: t for k, (t, _) in times.items() if t is not None}
        row["compiled"] = ctl.compiled_agreement()      # codegen/estimators/health.py on the same samples
        row["latency_s"] = {k: row["flags_s"][k] - t for k, t in row["crossed_s"].items() if k in row["flags_s"]}
        rows.append(row)
        print(f"  {sc.name}: done", file=sys.stderr)
    aged = [r for r in rows if r["crossed_s"]]
    false_flags = [r["scenario"] for r in rows if r["flags_s"] and not r["crossed_s"]]
    # calibration: a healthy capacitor's ESR/ESR_0 against its sigma (about 95 % within 2 sigma
    # if the sigma is right; a scenario's warm-up window repeats where scenarios share it)
    z = [(r["scenario"], (m - 1.0) / s, st) for r in rows if not r["crossed_s"]
         for (m, s), st in zip(r["ESR"], r["steady"]) if s > 0]
    calibration = {"estimates": len(z), "within_2_sigma": sum(abs(x) <= 2 for _, x, _ in z),
                   "beyond_2_sigma": [(n, round(x, 1), st) for n, x, st in z if abs(x) > 2]}
    result = {"spec": spec.name, "health": vars(spec.health), "rows": rows, "false_flags": false_flags,
              "calibration": calibration, "target_latency_s": 10e-3, "against_limit": limit}

    def human(res):
        h = res["health"]
        print(f"{res['spec']}: flags at C < {h['C_min']:g} C_0, ESR > {h['ESR_max']:g} ESR_0; "
              f"{h['window_periods']} periods (on first or off first, one in {h['every']}) per estimate")
        for r in res["rows"]:
            esr = ", ".join(f"{m:.3f}+-{s:.3f}" for m, s in r["ESR"][-3:]) or "no window"
            c_sig = np.median([s for _, s in r["C"]]) if r["C"] else float("nan")
            flags = ", ".join(f"{k} at {t * 1e3:.2f} ms" for k, t in r["flags_s"].items()) or "none"
            print(f"  {r['scenario']:<22} windows {r['windows']:3d} ({sum(r['steady'])} steady)  ESR/ESR_0 (last) "
                  f"{esr:<44} C sigma (median) {c_sig:.2f}  flags: {flags}")
        for r in aged:
            for k, t in r["crossed_s"].items():
                lat = r["latency_s"].get(k)
                got = f"tripped {lat * 1e3:.2f} ms later" if lat is not None else "never tripped"
                print(f"  {r['scenario']}: {k} crossed at {t * 1e3:.2f} ms, {got} (target <= 10 ms)")
        print(f"  false flags (scenarios without a crossing): {res['false_flags'] or 'none'}")
        comp_rows = [r["compiled"] for r in res["rows"]]
        print(f"  compiled monitor (C, beside it): the same flags in {sum(c['same_flags'] for c in comp_rows)} of "
              f"{len(comp_rows)} scenarios, the same windows in "
              f"{sum(c['same_windows'] for c in comp_rows)}; ESR within "
              f"{max(c['max_esr_dev_sigma'] for c in comp_rows):.1e} sigma of the float monitor's")
        c = res["calibration"]
        print(f"  healthy ESR/ESR_0 within 2 sigma of 1: {c['within_2_sigma']} of {c['estimates']}; beyond: "
              + (", ".join(f"{n} {x:+.1f} sigma{'' if st else ' (not steady)'}" for n, x, st in c["beyond_2_sigma"])
                 or "none"))
        for w in res["against_limit"]:
            print(f"  steady window of {w['periods']} periods at {w['R_load']:g} ohm, {w['trials']} realisations: "
                  + "; ".join(f"{k} RMS {100 * w[k]['rms']:.2f} % (mean {100 * w[k]['mean']:+.2f} %, sigma "
                              f"{100 * w[k]['sigma']:.2f} %), CRLB {100 * w[k]['crlb']:.2f} %" for k in ("R_C", "C")))
    return finish(result, a.json, human)


if __name__ == "__main__":
    sys.exit(main())
