"""The generated step under attack (issue 11), at the full count: 1,000,000 single-step
vectors over the full range of every input, state and parameter field plus sensor faults,
chained fault runs, and init() with arbitrary first samples; built with
-fsanitize=undefined,address -fno-sanitize-recover and compared with the emulator.
Targets: 0 sanitizer reports, 0 mismatches, 0 invalid decisions.

    python bench/bench_fuzz.py [SPEC] [-n N] [--json]
"""
from __future__ import annotations

import sys
import time

import common  # noqa: E402  (puts the repository on sys.path)

from codegen.check import fuzz  # noqa: E402
from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("-n", type=int, default=1_000_000, help="single-step vectors (default 1,000,000)")
    args = ap.parse_args()
    comp = compile_spec(load_spec(args.spec))
    t0 = time.perf_counter()

    def progress(done, total):
        if not args.json:
            print(f"\r  {done:>9,} / {total:,} vectors", end="", file=sys.stderr, flush=True)
    rep = fuzz.run(comp, n=args.n, chains=1000, steps=100, progress=progress)
    if not args.json:
        print(file=sys.stderr)
    result = {"spec": comp.spec.name, **rep.as_dict(), "seconds": round(time.perf_counter() - t0, 1)}

    def human(r):
        print(f"{r['spec']}: {r['vectors']:,} vectors in {r['seconds']} s")
        for k, v in r["by_category"].items():
            print(f"  {k:<36} {v:>9,}")
        print(f"  sanitizer reports {r['sanitizer_reports']}, mismatches vs emulator {r['mismatch_vs_emulator']}, "
              f"invalid decisions {r['invalid_decisions']}, init mismatches {r['init_mismatch']}: "
              f"{'PASS' if r['passed'] else 'FAIL'}")
        if rep.sanitizer_text:
            print(rep.sanitizer_text)
    common.finish(result, args.json, human)
    return 0 if rep.passed else 1


if __name__ == "__main__":
    sys.exit(main())
