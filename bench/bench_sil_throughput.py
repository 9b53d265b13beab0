"""Closed-loop SIL throughput: control periods simulated per second of wall time, one core,
with the generated C in the loop (target >= 20,000), per scenario and overall.

    python bench/bench_sil_throughput.py [SPEC] [--json]

Beside it, the same runs with the plant alone (open loop) and with the PI baseline, so the
cost of the ctypes call to the generated step shows as a ratio measured in the same run; and
``pecgen simulate``'s ``mpc``, which, where CPU2 hands the identifier's L to the step, samples
the plant at four instants per period and runs the identifier's C beside the step
(sim.firmware.IdentifierTwin).
"""
from __future__ import annotations

import json
import sys
import time

import common  # noqa: E402  (puts the repository on sys.path)

ROOT = common.ROOT

from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402
from sim.controllers import GeneratedMPC, OpenLoop  # noqa: E402
from sim.loop import run  # noqa: E402
from sim.simulate import make_controller  # noqa: E402

SCENARIOS = ("step_cc_1a_to_0a2", "step_cc_0a2_to_1a", "step_cr_200_to_500", "steady_12ohm", "steady_500ohm")


def main() -> int:
    ap = common.parser(__doc__)
    a = ap.parse_args()
    spec = load_spec(a.spec)
    comp = compile_spec(spec)
    ctls = {"mpc (generated C)": GeneratedMPC(comp), "mpc (as simulate runs it)": make_controller(spec, "mpc", comp=comp),
            "pi": make_controller(spec, "pi"), "open-loop (plant only)": OpenLoop(0.5)}
    rows = []
    for name in SCENARIOS:
        sc = spec.scenario(name)
        row = {"scenario": name}
        for label, ctl in ctls.items():
            t0 = time.perf_counter()
            r = run(spec, sc, ctl)
            row[label] = round(r.periods_per_s)
            row[f"{label} total_s"] = round(time.perf_counter() - t0, 3)
        rows.append(row)
    overall = {label: min(row[label] for row in rows) for label in ctls}
    res = {"rows": rows, "min_periods_per_s": overall, "target_periods_per_s": 20000,
           "mpc_over_plant_only": round(overall["mpc (generated C)"] / overall["open-loop (plant only)"], 3),
           "simulate_mpc_over_step_alone": round(overall["mpc (as simulate runs it)"] / overall["mpc (generated C)"], 3)}
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print("closed-loop periods per second of wall time (one core):")
        print(f"  {'scenario':<22}" + "".join(f"{label:>24}" for label in ctls))
        for row in rows:
            print(f"  {row['scenario']:<22}" + "".join(f"{row[label]:>24,}" for label in ctls))
        print(f"  {'slowest':<22}" + "".join(f"{overall[label]:>24,}" for label in ctls))
        print(f"  target >= 20,000 with the generated C; mpc / plant-only = {res['mpc_over_plant_only']}; "
              f"simulate's mpc / the step alone = {res['simulate_mpc_over_step_alone']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
