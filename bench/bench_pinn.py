"""PINN figures: training time of the default configuration on this machine's CPU cores
(target <= 4 min), and host instructions per inference of the generated fixed-point C
(callgrind) with the network's parameter count.

    python bench/bench_pinn.py [SPEC] [--skip-training] [--json]
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import common  # noqa: E402  (puts the repository on sys.path)
import numpy as np

ROOT = common.ROOT

from codegen.estimators.pinn import compile_pinn, quantise_window  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402
from pinn.data import generate  # noqa: E402

MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include "{name}_pinn.h"
int main(int argc, char **argv) {{
    FILE *f = fopen(argv[1], "rb"); int32_t n, k; int64_t acc = 0; int32_t est[8];
    if (!f || fread(&n, 4, 1, f) != 1) return 1;
    int32_t *w = malloc(sizeof(int32_t) * (size_t)n * 20u);
    if (fread(w, 4, (size_t)n * 20u, f) != (size_t)n * 20u) return 1;
    for (k = 0; k < n; ++k) {{ {name}_pinn(w + 20 * k, est); acc += est[3]; }}
    printf("%lld\n", (long long)acc);
    return 0;
}}
"""


def instructions(spec, k: int = 500) -> dict:
    cp = compile_pinn(spec)
    w = quantise_window(cp, generate(spec, k, seed=5).X).astype(np.int32)
    iq = (ROOT / "generated" / spec.name / "pecgen_iq.h").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for name, text in cp.files.items():
            (d / name).write_text(text)
        (d / "pecgen_iq.h").write_text(iq)
        (d / "main.c").write_text(MAIN.format(name=spec.name))
        (d / "w.bin").write_bytes(np.int32(k).tobytes() + w.tobytes())
        subprocess.run(["gcc", "-O2", "-std=c99", "-o", "pinn", "main.c", f"{spec.name}_pinn.c"], cwd=d, check=True)
        out = d / "cg.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                        f"--toggle-collect={spec.name}_pinn", "./pinn", "w.bin"], cwd=d, check=True, capture_output=True)
        total = int(re.search(r"^summary:\s+(\d+)", out.read_text(), re.M).group(1))
    return {"parameters": cp.net.parameters, "instructions_per_inference": round(total / k, 1),
            "ir_nodes": len(cp.graph.nodes)}


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("--skip-training", action="store_true")
    a = ap.parse_args()
    spec = load_spec(a.spec)
    res = {"inference": instructions(spec)}
    if not a.skip_training:
        import torch

        from pinn.train import train
        with tempfile.TemporaryDirectory() as tmp:
            r = train(spec, out=Path(tmp), progress=False)
        res["training"] = {"samples": spec.pinn.samples, "epochs": r.epochs, "train_seconds": r.train_seconds,
                           "data_seconds": r.data_seconds, "threads": torch.get_num_threads(), "target_seconds": 240}
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        inf = res["inference"]
        print(f"generated PINN C: {inf['parameters']} parameters, {inf['instructions_per_inference']:.0f} host "
              f"instructions per inference (callgrind), {inf['ir_nodes']} IR nodes")
        if "training" in res:
            t = res["training"]
            print(f"training, default configuration ({t['samples']} samples, {t['threads']} threads): "
                  f"{t['train_seconds']:.1f} s for {t['epochs']} epochs + {t['data_seconds']:.1f} s data "
                  f"(target <= {t['target_seconds']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
