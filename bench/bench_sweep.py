"""Tolerance sweep scaling: the same sweep (same seed, same boards) on a local Dask cluster of 1
worker and of 2, side by side in one run (issue 40's target: >= 1.7x with 2 workers on 2 cores).

    python bench/bench_sweep.py [SPEC] [--samples N] [--scenarios a,b] [--json]

Two figures per worker count: the wall time of the whole command (cluster start, the per-worker
build of the generated C, the samples) and the samples' own throughput: each worker's rate from
its first sample to its last (built and warm), summed over the workers (the steady state a long
sweep runs in). It checks that both runs gave the same table.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import common  # noqa: E402  (puts the repository on sys.path)
import numpy as np

from codegen.spec.parse import load_spec  # noqa: E402
from sim.sweep import SweepSetup, run_sweep  # noqa: E402
from sim.tolerance import Plan  # noqa: E402


def _timed(setup, outdir: Path, workers: int) -> dict:
    landed: dict[int, list[float]] = {}          # worker pid -> the times its samples landed
    t0 = time.perf_counter()
    s = run_sweep(setup, outdir, workers=workers, progress=False,
                  on_result=lambda k, r: landed.setdefault(r["pid"], []).append(time.perf_counter()))
    wall = time.perf_counter() - t0
    # the steady state: each worker's rate from its first sample to its last (it is built and warm
    # by then), summed over the workers
    rates = [(len(t) - 1) / (t[-1] - t[0]) for t in landed.values() if len(t) > 1 and t[-1] > t[0]]
    import pyarrow.parquet as pq
    rows = pq.read_table(outdir / "samples.parquet").to_pylist()
    table = sorted((r["sample"], r["scenario"], r["iae_v_s"]) for r in rows)
    sil = float(np.median([r["periods_per_s"] for r in rows]))      # each run's own periods/s (warm-up included)
    return {"workers": workers, "wall_s": wall, "samples_per_s_steady": sum(rates) if rates else None,
            "per_worker_samples": sorted(len(t) for t in landed.values()), "samples": s["samples"],
            "sil_periods_per_s_median": sil,
            "yield": s["yield"]["value"], "table": table}


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("--samples", type=int, default=48)
    ap.add_argument("--scenarios", default="step_cr_200_to_500,step_cc_1a_to_0a2")
    ap.add_argument("--reverse", action="store_true", help="run 2 workers first, then 1")
    a = ap.parse_args()
    spec = load_spec(a.spec)
    setup = SweepSetup(spec, Plan(spec.tolerances, n=a.samples, seed=0, with_corners=False),
                       tuple(a.scenarios.split(",")), ("mpc",))
    with tempfile.TemporaryDirectory(prefix="pecgen-bench-sweep-") as tmp:
        order = (2, 1) if a.reverse else (1, 2)      # the order, to see that it does not matter
        runs = sorted((_timed(setup, Path(tmp) / f"w{w}", w) for w in order), key=lambda r: r["workers"])
    same = runs[0]["table"] == runs[1]["table"]
    for r in runs:
        r.pop("table")
    one, two = runs
    res = {"spec": spec.name, "samples": a.samples, "scenarios": list(setup.scenarios), "runs": runs,
           "speedup_wall": one["wall_s"] / two["wall_s"],
           "speedup_steady": (two["samples_per_s_steady"] / one["samples_per_s_steady"]
                              if one["samples_per_s_steady"] and two["samples_per_s_steady"] else None),
           "target": 1.7, "same_results": same}

    def show(r):
        print(f"{r['spec']}: {r['samples']} boards x {', '.join(r['scenarios'])} (mpc), same seed")
        for x in r["runs"]:
            print(f"  {x['workers']} worker(s): {x['wall_s']:.1f} s wall, {x['samples_per_s_steady']:.2f} samples/s "
                  f"summed over the workers, each from its first sample to its last ({x['per_worker_samples']})")
        print(f"  the SIL in the sweep: median {r['runs'][0]['sil_periods_per_s_median']:,.0f} periods/s per run with 1 "
              f"worker, {r['runs'][1]['sil_periods_per_s_median']:,.0f} with 2 (issue 40's target: >= 100,000)")
        print(f"  2 vs 1 workers: {r['speedup_wall']:.2f}x wall, {r['speedup_steady']:.2f}x steady (target >= 1.7x); "
              f"identical tables: {r['same_results']}")
    return common.finish(res, a.json, show)


if __name__ == "__main__":
    raise SystemExit(main())
