"""Wall time of `pecgen generate` for a spec (target: <= 2 s), whole command and compile only.

    python bench/bench_generate_time.py [SPEC] [--runs N] [--json]

Prints the median of N runs of the full command (a fresh Python process: imports included)
and of the in-process compile (spec -> IR -> C). A single wall-clock figure on a shared
machine is noisy: read the median, and compare it with the ratio it prints to a bare
`python -c pass` start-up measured in the same run.
"""
from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common  # noqa: E402  (puts the repository on sys.path)

ROOT = common.ROOT


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    from codegen.pipeline import compile_spec
    from codegen.spec.parse import load_spec
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pecgen", "generate", a.spec, "-o", tmp]
        full = [timed(cmd) for _ in range(a.runs)]
        bare = [timed([sys.executable, "-c", "pass"]) for _ in range(a.runs)]
    inproc = []
    for _ in range(a.runs):
        t0 = time.perf_counter()
        compile_spec(load_spec(a.spec))
        inproc.append(time.perf_counter() - t0)
    r = {"spec": Path(a.spec).stem, "runs": a.runs, "generate_command_median_s": round(statistics.median(full), 3),
         "compile_in_process_median_s": round(statistics.median(inproc), 3),
         "python_startup_median_s": round(statistics.median(bare), 3), "target_s": 2.0}
    r["command_over_startup_ratio"] = round(r["generate_command_median_s"] / r["python_startup_median_s"], 1)
    if a.json:
        print(json.dumps(r, indent=2))
    else:
        print(f"pecgen generate {r['spec']} ({a.runs} runs, median):")
        print(f"  whole command          : {r['generate_command_median_s']:.3f} s   (target <= {r['target_s']} s)")
        print(f"  compile, in process    : {r['compile_in_process_median_s']:.3f} s")
        print(f"  bare python start-up   : {r['python_startup_median_s']:.3f} s   "
              f"(command / start-up = {r['command_over_startup_ratio']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
