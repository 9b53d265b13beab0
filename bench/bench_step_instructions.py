"""Host instructions per controller step (valgrind callgrind): the generated C (fixed point, or
float32 with --target cla / c28x_fpu) vs CasADi-generated float C of the same 2M-candidate
enumeration, same inputs, one run.

    python bench/bench_step_instructions.py [SPEC] [--vectors K] [--target T] [--json]

Only the step function is counted (--toggle-collect), inclusive of what it calls; both
builds use gcc -O2. Instruction counts are repeatable on a noisy machine; wall time is not.
"""
from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import common  # noqa: E402  (puts the repository on sys.path)
import numpy as np

ROOT = common.ROOT

from codegen.check.verify import make_vectors  # noqa: E402
from codegen.core import contract  # noqa: E402
from codegen.core.reference import build_reference  # noqa: E402
from codegen.emit import printer as emit  # noqa: E402
from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402

FIXED_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include "{name}.h"
int main(int argc, char **argv) {{
    FILE *f = fopen(argv[1], "rb"); int32_t n; int32_t k; int64_t acc = 0;
    if (!f || fread(&n, 4, 1, f) != 1) return 1;
    {buf_t} *buf = malloc(sizeof({buf_t}) * (size_t)n * {K}u);
    if (fread(buf, 4, (size_t)n * {K}u, f) != (size_t)n * {K}u) return 1;
    for (k = 0; k < n; ++k) {{
        {name}_in_t x = {{ {in_init} }};
        {name}_state_t s = {{ {state_init} }};
        {name}_out_t o;
        {param_decl}
        {name}_step(&s, {param_arg}&x, &o);
        acc += o.d_index + o.u;
    }}
    printf("%lld\n", (long long)acc);
    return 0;
}}
"""

FLOAT_MAIN = r"""
#define K LEAVES
#include <stdio.h>
#include <stdlib.h>
#include "mpc_float.h"
int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "rb"); int n; int k; double acc = 0;
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (!f || fread(&n, sizeof(int), 1, f) != 1) return 1;
    double *buf = malloc(sizeof(double) * (size_t)n * K);
    if (fread(buf, sizeof(double), (size_t)n * K, f) != (size_t)n * K) return 1;
    mpc_step_float_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const casadi_real *arg[8]; casadi_real *res[8]; casadi_int iw[64]; casadi_real *w = malloc(sizeof(double) * (size_t)(sz_w + 1));
    double kopt, Jopt;
    for (k = 0; k < n; ++k) {
        arg[0] = buf + K * k; res[0] = &kopt; res[1] = &Jopt;
        mpc_step_float(arg, res, iw, w, 0);
        acc += kopt;
    }
    printf("%g\n", acc);
    return 0;
}
"""


def callgrind(exe: Path, args: list[str], fn: str, workdir: Path) -> int:
    out = workdir / f"cg.{exe.name}.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", f"--toggle-collect={fn}",
                    str(exe), *args], check=True, capture_output=True, cwd=workdir)
    text = out.read_text()
    m = re.search(r"^summary:\s+(\d+)", text, re.M) or re.search(r"^totals:\s+(\d+)", text, re.M)
    return int(m.group(1))


def run(spec_path, k: int, target: str | None = None) -> dict:
    """``spec_path``: a spec file, or a parsed Spec (bench_solver's variants); ``target``: compile
    for that target instead of the spec's (cla, c28x_fpu: the float32 step)."""
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind not found (Debian: apt-get install valgrind)")
    spec = load_spec(spec_path) if isinstance(spec_path, (str, Path)) else spec_path
    if target is not None:
        spec = dataclasses.replace(spec, target=dataclasses.replace(spec.target, name=target))
    comp = compile_spec(spec, with_pinn=False)      # the step alone (a variant's D is not the PINN's design)
    vec = make_vectors(comp, k, seed=11)
    ins, state, _ = emit.interface(comp.graph)
    params = emit.param_fields(comp.graph)
    order = tuple(f.name for f in ins + state + params)        # the reference's leaf order is the same
    assert order == comp.program.inputs + comp.program.state + comp.program.model_params
    K = len(order)
    in_init = ", ".join(f"buf[{K}*k+{i}]" for i in range(len(ins)))
    state_init = ", ".join(f"({f.ctype})buf[{K}*k+{len(ins) + i}]" for i, f in enumerate(state))
    off = len(ins) + len(state)
    param_decl = (f"{spec.name}_params_t p = {{ " + ", ".join(f"buf[{K}*k+{off + i}]" for i in range(len(params)))
                  + " };") if params else ""
    param_arg = "&p, " if params else ""
    with tempfile.TemporaryDirectory(prefix="pecgen-bench-") as tmp:
        d = Path(tmp)
        for name, text in comp.files.items():
            (d / name).write_text(text)
        (d / "other").mkdir()
        # the other emission mode too (loops vs unrolled), same IR, for the side-by-side figure
        other = dataclasses.replace(spec, target=dataclasses.replace(spec.target, unroll=not spec.target.unroll))
        for name, text in emit.with_runtime(emit.render(other, comp.graph)).items():
            (d / "other" / name).write_text(text)
        is_float = comp.graph.number_format.c_type(contract.VALUE) == "float"
        ints = np.stack([vec.ints[o] for o in order], axis=1).astype(np.float32 if is_float else np.int32)
        (d / "fixed.bin").write_bytes(np.int32(k).tobytes() + ints.tobytes())
        reals = np.stack([vec.si[o] for o in order], axis=1).astype(np.float64)
        (d / "float.bin").write_bytes(np.intc(k).tobytes() + reals.tobytes())
        (d / "fixed_main.c").write_text(FIXED_MAIN.format(name=spec.name, K=K, in_init=in_init, state_init=state_init,
                                                          param_decl=param_decl, param_arg=param_arg,
                                                          buf_t="float" if is_float else "int32_t"))
        subprocess.run(["gcc", "-O2", "-std=c99", "-o", "fixed", "fixed_main.c", f"{spec.name}.c"], cwd=d, check=True)
        subprocess.run(["gcc", "-O2", "-std=c99", "-Iother", "-o", "fixed_other", "fixed_main.c", f"other/{spec.name}.c"],
                       cwd=d, check=True)
        ref = build_reference(comp.program)
        cg = ca.CodeGenerator("mpc_float.c", {"with_header": True, "casadi_int": "long long int"})
        cg.add(ref.step)
        cg.generate(str(d) + "/")
        (d / "float_main.c").write_text(FLOAT_MAIN.replace("LEAVES", f"{K}u"))
        subprocess.run(["gcc", "-O2", "-std=c99", "-o", "float", "float_main.c", "mpc_float.c", "-lm"], cwd=d, check=True)
        fixed_ins = callgrind(d / "fixed", ["fixed.bin"], f"{spec.name}_step", d)
        other_ins = callgrind(d / "fixed_other", ["fixed.bin"], f"{spec.name}_step", d)
        float_ins = callgrind(d / "float", ["float.bin"], "mpc_step_float", d)
    per_fixed, per_float, per_other = fixed_ins / k, float_ins / k, other_ins / k
    mode = "unrolled" if spec.target.unroll else "loops"
    other_mode = "loops" if spec.target.unroll else "unrolled"
    return {"spec": spec.name, "target": spec.target.name, "vectors": k, "candidates": 2 * len(spec.controller.duty_set),
            "emission": mode,
            "fixed_instructions_per_step": round(per_fixed, 1),
            f"fixed_{other_mode}_instructions_per_step": round(per_other, 1),
            f"ratio_{other_mode}_over_float": round(per_other / per_float, 4),
            "casadi_float_instructions_per_step": round(per_float, 1),
            "ratio_fixed_over_float": round(per_fixed / per_float, 4), "target_ratio": 0.3}   # issue 9


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("--vectors", type=int, default=2000)
    ap.add_argument("--target", default=None, help="compile for this target (cla, c28x_fpu: the float32 step)")
    a = ap.parse_args()
    r = run(a.spec, a.vectors, a.target)
    if a.json:
        print(json.dumps(r, indent=2))
    else:
        print(f"host instructions per step, target {r['target']}, {r['vectors']} vectors (callgrind):")
        other = "loops" if r["emission"] == "unrolled" else "unrolled"
        print(f"  generated C ({r['emission']}, as the spec asks): {r['fixed_instructions_per_step']:>10.1f}")
        print(f"  generated C ({other}): {r[f'fixed_{other}_instructions_per_step']:>10.1f}")
        print(f"  CasADi float C (all {r['candidates']} candidates): {r['casadi_float_instructions_per_step']:>10.1f}")
        print(f"  ratio generated / CasADi ({r['emission']}): {r['ratio_fixed_over_float']:.3f}   (target <= {r['target_ratio']})")
        print(f"  ratio generated / CasADi ({other}): {r[f'ratio_{other}_over_float']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
