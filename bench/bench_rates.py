"""Rate split (issue 9): closed-loop metrics with rates.update_every = N against N = 1, every
scenario of the spec, the generated C in the loop (SIL), over several ADC noise seeds.

One run of an FCS-MPC is a dither pattern that any perturbation reshuffles: the single-rate
controller itself moves its IAE by ~+-17 % and its ripple by ~+-20 % between ADC noise
seeds. So each metric is the mean over the seeds, and it is within when the means differ
by <= 2 %, or by no more than twice the standard error of that difference (the seeds'
own scatter, which shrinks as 1/sqrt(seeds): more seeds, a tighter test), or by less than
the metric's floor (the run's resolution). Both rates run on the same seeds."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import yaml
from common import finish, parser

from codegen.pipeline import compile_spec
from codegen.spec.parse import parse_spec
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.metrics import metrics

KEYS = ("settling_time_s", "iae_v_s", "ripple_pp_v", "steady_state_error_v", "peak_deviation_v", "i_L_peak_a")
# below these a metric is at the noise of the run itself (ADC noise 0.5 LSB rms: ~7 mV on v_C):
# a ratio of two such figures says nothing, so the absolute difference is judged instead
FLOOR = {"settling_time_s": 10e-6, "iae_v_s": 1e-6, "ripple_pp_v": 1e-3, "steady_state_error_v": 1e-3,
         "peak_deviation_v": 1e-3, "i_L_peak_a": 0.05}
TOL = 0.02


def spec_with_rate(path: Path, n: int, seed: int | None = None):
    data = yaml.safe_load(path.read_text())
    data["rates"] = {"update_every": n}
    if seed is not None:
        data.setdefault("plant", {}).setdefault("adc", {})["seed"] = seed
    return parse_spec(data, path.stem, path.read_bytes(), str(path.parent))


def _cell(x: float) -> str:
    return "not settled" if x != x else f"{x:.4g}"


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("-N", type=int, default=10, help="update_every to compare with 1 (default 10)")
    ap.add_argument("--scenario", action="append", help="only these scenarios (default: all)")
    ap.add_argument("--seeds", type=int, default=3, help="ADC noise seeds per configuration (default 3)")
    args = ap.parse_args()
    path = Path(args.spec)
    specs = {n: spec_with_rate(path, n) for n in (1, args.N)}
    comps = {n: compile_spec(s) for n, s in specs.items()}
    names = args.scenario or [sc.name for sc in specs[1].scenarios]
    rows = []
    seeds = range(1, args.seeds + 1)
    plants = {seed: spec_with_rate(path, 1, seed) for seed in seeds}    # the controller is compiled once per N
    for name in names:
        m = {n: [metrics(plants[seed], run(plants[seed], plants[seed].scenario(name), GeneratedMPC(comps[n])))
                 for seed in seeds] for n in (1, args.N)}
        row = {"scenario": name}
        ok = True
        for k in KEYS:
            v1, vN = np.array([x[k] for x in m[1]]), np.array([x[k] for x in m[args.N]])
            a, b = float(np.mean(v1)), float(np.mean(vN))
            n = len(v1)
            se = float(np.sqrt((np.var(v1, ddof=1) + np.var(vN, ddof=1)) / n)) if n > 1 else 0.0
            within = abs(b - a) <= max(TOL * abs(a), 2 * se, FLOOR[k]) or (a != a and b != b)
            ok &= within
            row[k] = {"N1": a, f"N{args.N}": b, "se_of_difference": se, "within": bool(within),
                      "N1_runs": [float(x) for x in v1], f"N{args.N}_runs": [float(x) for x in vN]}
        row["within"] = bool(ok)
        rows.append(row)
        print(f"  {name}: {'within' if ok else 'OUTSIDE'}", file=sys.stderr)
    outside = sum(not r[k]["within"] for r in rows for k in KEYS)
    result = {"spec": specs[1].name, "N": args.N, "seeds": args.seeds, "tolerance": TOL, "floor": FLOOR, "scenarios": rows,
              "comparisons": len(rows) * len(KEYS), "outside": outside, "all_within": all(r["within"] for r in rows)}

    def human(r):
        print(f"{r['spec']}: closed loop, rates.update_every = {r['N']} against 1, means over {r['seeds']} ADC seeds "
              f"(within: {TOL:.0%}, two standard errors of the difference, or the floor; ! marks outside)")
        key = f"N{r['N']}"
        for row in r["scenarios"]:
            cells = "  ".join(f"{k.split('_')[0]} {_cell(row[k]['N1'])}->{_cell(row[k][key])}"
                              + ("" if row[k]["within"] else "!") for k in KEYS)
            print(f"  {row['scenario']:<22} {cells}")
        print("all within" if r["all_within"] else f"NOT all within: {r['outside']} of {r['comparisons']} comparisons outside")
    finish(result, args.json, human)
    return 0 if result["all_within"] else 1


if __name__ == "__main__":
    sys.exit(main())
