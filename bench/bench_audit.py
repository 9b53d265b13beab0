"""Timing audit: the C28x figures of the shipped spec, and the method checked against simavr.

Prints `pecgen audit` for the shipped spec on the C28x (per function, CPU load, where the
step's cycles go), then the same audit with the AVR cost model against the cycles simavr
measures for the same generated functions built with avr-gcc: the shipped step (structured
solver), the enumerating step unrolled and in loops, another design's step, and the PINN. Target: every call within +-15 %.
`--calibrate` first re-times each cost class alone and rewrites codegen/targets/avr/cost.yaml.
"""
from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import common  # noqa: E402  (puts the repository on sys.path)

from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402
from codegen.targets.avr import measure as avr_timing  # noqa: E402
from codegen.timing.audit import audit  # noqa: E402
from pecgen.report import audit_lines  # noqa: E402

ROOT = common.ROOT


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("--calibrate", action="store_true", help="re-time the cost classes, rewrite targets/avr/cost.yaml")
    ap.add_argument("--vectors", type=int, default=24, help="step vectors timed per spec (default 24)")
    a = ap.parse_args()
    spec = load_spec(a.spec)
    comp = compile_spec(spec)
    res = {"c28x": audit(comp, "c28x"), "avr_check": []}
    with tempfile.TemporaryDirectory() as tmp:
        if a.calibrate:
            costs = avr_timing.calibrate(Path(tmp) / "calibrate")
            avr_timing.write_avr_model(costs, ROOT / "codegen" / "targets" / "avr" / "cost.yaml")
        def enumerating(unroll):
            return compile_spec(dataclasses.replace(spec, target=dataclasses.replace(spec.target, unroll=unroll),
                                                    controller=dataclasses.replace(spec.controller, solver="enumerate")))
        cases = [("shipped", comp, "step"), ("enumerate, unrolled", enumerating(True), "step"),
                 ("enumerate, loops", enumerating(False), "step"),
                 ("5 V -> 12 V, 100 kHz", compile_spec(load_spec(ROOT / "tests" / "data" / "boost_5v_12v.yaml")), "step"), ("shipped", comp, "pinn")]
        for k, (label, c, fn) in enumerate(cases):
            work = Path(tmp) / f"case{k}"
            check = (avr_timing.measure_pinn(c, 8, work) if fn == "pinn"
                     else avr_timing.measure_step(c, a.vectors, work))
            res["avr_check"].append({"case": label, **check.as_dict()})
    res["avr_all_within_15_percent"] = all(0.85 <= r["ratio_min"] and r["ratio_max"] <= 1.15
                                           for r in res["avr_check"])

    def human(r):
        print("\n".join(audit_lines(r["c28x"], markdown=False)))
        print("\naudit (AVR cost model) vs simavr, per call:")
        print(f"  {'case':<24} {'function':<6} {'calls':>5} {'measured mean':>14} {'predicted mean':>15} "
              f"{'ratio min..max':>16} {'worst case / max':>17}")
        for c in r["avr_check"]:
            print(f"  {c['case']:<24} {c['function']:<6} {c['calls']:>5} {c['measured_mean']:>14,.0f} "
                  f"{c['predicted_mean']:>15,.0f} {c['ratio_min']:>8.3f}..{c['ratio_max']:.3f} "
                  f"{c['worst_case_over_measured_max']:>17.3f}")
        print(f"  all within +-15 %: {r['avr_all_within_15_percent']}")
    return common.finish(res, a.json, human)


if __name__ == "__main__":
    sys.exit(main())
