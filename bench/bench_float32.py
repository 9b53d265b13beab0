"""Issue 38's figures: the float32 C against its emulator and against exact arithmetic, the
same controller's audit on c28x (Q format), c28x_fpu and cla (float32), side by side, and the
closed loop (SIL, the generated C on the switching plant) in float against fixed point on the
paper's scenarios (Fig. 3: the load steps), both with the nominal model (the float targets
compile no PINN yet).

    python bench/bench_float32.py [--vectors 1000000] [--sil-only] [--json]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen.check.verify import verify  # noqa: E402
from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402
from codegen.timing.audit import audit  # noqa: E402
from sim.simulate import simulate  # noqa: E402

SPEC = "spec/pmlkboostevm.yaml"
TARGETS = ("c28x", "c28x_fpu", "cla")
SCENARIOS = ("step_cc_1a_to_0a2", "step_cc_0a2_to_1a", "step_cr_200_to_500", "steady_12ohm", "startup")
METRICS = ("iae_v_s", "ripple_pp_v", "settling_time_s")


def sil(spec) -> list[dict]:
    """Each paper scenario on c28x (Q format) and cla (float32): the metrics and their ratios."""
    rows = []
    cla = dataclasses.replace(spec, target=dataclasses.replace(spec.target, name="cla"))
    for sc in SCENARIOS:
        q = simulate(spec, sc, ["mpc-nominal"])
        f = simulate(cla, sc, ["mpc-nominal"])
        rows.append({"scenario": sc, **{f"{m}_q": q[m] for m in METRICS}, **{f"{m}_f32": f[m] for m in METRICS},
                     **{f"{m}_ratio": (f[m] / q[m] if q[m] else (1.0 if f[m] == q[m] else float("inf")))
                        for m in METRICS}, "settled": (q["settled"], f["settled"])})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vectors", type=int, default=1_000_000)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sil-only", action="store_true", help="only the closed-loop comparison")
    a = ap.parse_args()
    spec = load_spec(SPEC)
    rows, checks = [], {}
    loops = sil(spec)
    for t in TARGETS if not a.sil_only else ():
        comp = compile_spec(dataclasses.replace(spec, target=dataclasses.replace(spec.target, name=t)))
        res = audit(comp)
        isr = res["functions"][f"{spec.c_prefix}_isr"]
        step = res["functions"][f"{spec.c_prefix}_step"]
        ops = sum(r["count"] for r in step["breakdown"] if r["class"] not in ("store", "table_load", "call", "argmin",
                                                                               "loop_iteration", "branch", "copy",
                                                                               "immediate", "none"))
        rows.append({"target": t, "core": isr["core"], "isr_cycles": isr["cycles"], "budget_cycles": isr["budget_cycles"],
                     "over": isr["cycles"] / isr["budget_cycles"], "fits": res["fits"], "operations": ops,
                     "code_words": res["memory"]["code"]["words"], "data_words": res["memory"]["data"]["words"]})
        if t != "c28x":
            v = verify(comp, n=a.vectors, seed=0)
            checks[t] = {k: v[k] for k in ("vectors", "mismatch_vs_emulator", "mismatch_vs_float", "near_ties_vs_float",
                                           "near_tie_fraction", "bound_violations", "passed")}
            checks[t]["vs_enumeration"] = v["vs_enumeration"]
    if a.json:
        print(json.dumps({"audit": rows, "verify": checks, "sil": loops}, indent=2))
        return 0
    print(f"{'scenario':<20} " + " ".join(f"{m + ' f32/q':>22}" for m in METRICS))
    for r in loops:
        print(f"{r['scenario']:<20} " + " ".join(f"{r[m + '_ratio']:>22.3f}" for m in METRICS) + f"   settled {r['settled']}")
    print(f"spec {spec.name}: {1e-3 / spec.T_s:.0f} kHz, M = {len(spec.controller.duty_set)}")
    print(f"{'target':<10} {'runs on':<8} {'ISR cycles':>10} {'budget':>7} {'x over':>7} {'ops':>5} {'code w':>7} "
          f"{'data w':>7}  fits")
    for r in rows:
        print(f"{r['target']:<10} {r['core']:<8} {r['isr_cycles']:>10.0f} {r['budget_cycles']:>7.0f} {r['over']:>7.2f} "
              f"{r['operations']:>5} {r['code_words']:>7.0f} {r['data_words']:>7.0f}  {r['fits']}")
    for t, c in checks.items():
        print(f"{t}: {c['vectors']} vectors: C vs emulator {c['mismatch_vs_emulator']} mismatches; vs exact "
              f"{c['mismatch_vs_float']} mismatches, {c['near_ties_vs_float']} near-ties ({100 * c['near_tie_fraction']:.3f} %); "
              f"{c['bound_violations']} bound violations; vs enumeration {c['vs_enumeration']['mismatch']} mismatches")
    return 0


if __name__ == "__main__":
    sys.exit(main())
