"""Structured solver (issue 9, item 2) against enumeration, for M = 10, 20, 50 and 100 duties
(uniform over the shipped duty range, 0.10 to 0.82), with the spec's solver_window K (the
shipped spec's: 3).

Per M: the audit's ISR cycles on the C28x for both solvers, the highest f_s each fits with a
20 % margin (ISR <= 80 % of the period less the ADC latency), the structured decisions against
the float enumeration of all 2M candidates on many vectors (equal, near-tie within 0.1 %, or
mismatch), and the closed-loop ripple at 200 ohm and 12 ohm with the structured C.
``--callgrind`` adds host instructions per step of the structured C against CasADi's float C
of the enumeration (valgrind), side by side in one run."""
from __future__ import annotations

import sys
from pathlib import Path

import yaml
from common import finish, parser

from codegen.check import verify
from codegen.pipeline import compile_spec
from codegen.spec.parse import parse_spec
from codegen.timing import audit
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.metrics import metrics

MARGIN = 0.8


def variant(path: Path, M: int, solver: str, window: int | None = None):
    data = yaml.safe_load(path.read_text())
    ctl = data["controller"]
    lo, hi = min(ctl["duty_set"]), max(ctl["duty_set"])
    ctl["duty_set"] = [round(lo + (hi - lo) * k / (M - 1), 6) for k in range(M)]
    ctl["solver"] = solver
    if window is not None:
        ctl["solver_window"] = window
    return parse_spec(data, path.stem, path.read_bytes(), str(path.parent))


def f_max_hz(a: dict, isr_cycles: float) -> float:
    """The highest sampling frequency whose period holds the ISR at 80 % after the ADC latency."""
    return audit.f_s_max(a, isr_cycles, MARGIN)


BATCH = 200_000       # vectors per verification run: memory grows with it (about 2 GB per 200,000)


def decisions(struct, n: int) -> tuple[dict, bool]:
    """The structured decisions against the float enumeration on n vectors, in batches of
    ``BATCH`` with successive seeds (summed; worst excess the largest), and whether the C was
    bit-exact with the emulator on all of them."""
    total: dict = {"vectors": 0, "equal": 0, "near_ties": 0, "mismatch": 0, "worst_excess": 0.0}
    exact = True
    for b in range(-(-n // BATCH)):
        v = verify.verify(struct, n=min(BATCH, n - b * BATCH), seed=7 + b)
        for k, x in v["vs_enumeration"].items():
            total[k] = max(total[k], x) if k == "worst_excess" else total[k] + x
        exact &= v["mismatch_vs_emulator"] == 0
    return total, exact


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--M", type=int, action="append", help="duty counts (default 10, 20, 50, 100)")
    ap.add_argument("--vectors", type=int, default=200_000, help="decision vectors per M (default 200,000)")
    ap.add_argument("--window", type=int, default=None, help="solver_window (default: the spec's)")
    ap.add_argument("--callgrind", action="store_true", help="host instructions per step (valgrind)")
    args = ap.parse_args()
    path = Path(args.spec)
    rows = []
    for M in args.M or (10, 20, 50, 100):
        enum, struct = (compile_spec(variant(path, M, s, args.window), with_pinn=False)
                        for s in ("enumerate", "structured"))
        row = {"M": M}
        for label, comp in (("enumerate", enum), ("structured", struct)):
            a = audit.audit(comp)
            isr = a["functions"][f"{comp.spec.name}_isr"]
            row[label] = {"isr_cycles": isr["cycles"], "isr_budget": isr["budget_cycles"],
                          "candidates": a["candidates_per_step"], "f_s_max_hz": f_max_hz(a, isr["cycles"])}
        row["vs_enumeration"], row["bit_exact"] = decisions(struct, args.vectors)
        spec = struct.spec
        for sc, R in (("steady_200ohm", 200), ("steady_12ohm", 12)):
            row[f"ripple_{R}ohm_mV"] = 1e3 * metrics(spec, run(spec, spec.scenario(sc), GeneratedMPC(struct, adaptive=False)))["ripple_pp_v"]
        if args.callgrind:
            from bench_step_instructions import run as instructions
            r = instructions(spec, 2000)
            row["host_instructions"] = {"structured": r["fixed_instructions_per_step"],
                                        "casadi_float_enumeration": r["casadi_float_instructions_per_step"],
                                        "ratio": r["ratio_fixed_over_float"], "target_ratio": 0.3}
        rows.append(row)
        print(f"  M = {M}: done", file=sys.stderr)
    result = {"spec": path.stem, "window": struct.spec.controller.solver_window, "vectors": args.vectors,
              "margin": MARGIN, "rows": rows}

    def human(r):
        print(f"{r['spec']}: structured solver (window {r['window']}) against enumeration, C28x audit; "
              f"{r['vectors']} decision vectors per M; f_s max with {1 - r['margin']:.0%} margin")
        print(f"  {'M':>4} {'ISR enum':>9} {'ISR struct':>10} {'budget':>6} {'cands':>9} {'f_s max enum':>12} "
              f"{'f_s max struct':>14} {'equal':>8} {'ties':>6} {'mismatch':>8} {'ripple 200/12 ohm':>18}")
        for x in r["rows"]:
            e, s, ve = x["enumerate"], x["structured"], x["vs_enumeration"]
            print(f"  {x['M']:>4} {e['isr_cycles']:>9.0f} {s['isr_cycles']:>10.0f} {s['isr_budget']:>6} "
                  f"{e['candidates']:>4}/{s['candidates']:<4} {e['f_s_max_hz'] / 1e3:>9.1f} kHz {s['f_s_max_hz'] / 1e3:>11.1f} kHz "
                  f"{ve['equal']:>8} {ve['near_ties']:>6} {ve['mismatch']:>8} "
                  f"{x['ripple_200ohm_mV']:>8.1f}/{x['ripple_12ohm_mV']:.1f} mV")
            if "host_instructions" in x:
                h = x["host_instructions"]
                print(f"       host instructions: structured {h['structured']:.0f}, CasADi float enumeration "
                      f"{h['casadi_float_enumeration']:.0f}, ratio {h['ratio']:.3f} (target <= {h['target_ratio']})")
    return finish(result, args.json, human)


if __name__ == "__main__":
    sys.exit(main())
