"""The audit's method, checked where cycles can be measured: an ATmega2560 under simavr.

No cycle-accurate C28x simulator exists, so the way the audit composes costs (one cost per
operation class, summed along the path the printer emits) is checked on a machine that has
one. Two steps, kept apart so the check is not circular:

1. :func:`calibrate`: each cost class alone (one operation in a small function, the
   generated helpers of pecgen_iq.h, random operands) is timed in simavr; the means become
   ``codegen/targets/avr/cost.yaml`` (``bench/bench_audit.py --calibrate`` rewrites it).
2. :func:`measure_step` / :func:`measure_pinn`: the generated functions themselves are timed
   on test vectors, and compared with ``audit(comp, "avr")`` composed from those costs. A
   ratio01 costs its division only where it takes it, so each vector's prediction follows the
   branches the emulator says it takes.

Builds use the flags of the 16-bit-int check (-Os, ATmega2560, 16 MHz) and
PEC_SHIFT_SUBTRACT_DIVISION, the division the C28x build uses.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from codegen.check.selftest import write_selftest_header
from codegen.check.verify import make_vectors
from codegen.core import branches, emulator
from codegen.core.ir import prologue_nodes
from codegen.emit import printer as emit
from codegen.errors import PecgenError
from codegen.estimators.pinn import quantise_window, window_bounds
from codegen.fxp import fixed as F
from codegen.fxp import qformat
from codegen.fxp.fixed import align
from codegen.timing.audit import audit, cycles_of, load_target

ROOT = Path(__file__).resolve().parents[3]      # the source tree: codegen/targets/avr/ -> the root
HARNESS = ROOT / "firmware" / "host" / "avr_cycles.c"
# the weight tables in flash (__flash, a GNU C address space: 8 KB of RAM holds no network)
AVR_FLAGS = ["-std=gnu99", "-Os", "-mmcu=atmega2560", "-DPEC_SHIFT_SUBTRACT_DIVISION", "-DPEC_TABLE=__flash",
             "-Wall", "-Wextra"]


def have_tools() -> bool:
    return shutil.which("avr-gcc") is not None and shutil.which("simavr") is not None


def run_avr(workdir: Path, sources: list[Path], bench_h: str, timeout: float = 300) -> dict[str, list[int]]:
    """Build the harness with ``bench_h`` (BENCH_RUN) and ``sources``, run it in simavr; the
    cycles of every measured call, by name."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "bench.h").write_text(bench_h)
    elf = workdir / "bench.elf"
    cmd = ["avr-gcc", *AVR_FLAGS, f"-I{workdir}", '-DBENCH_H="bench.h"', "-o", str(elf), str(HARNESS),
           *map(str, sources)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise PecgenError(f"avr-gcc failed: {res.stderr.strip()[:2000]}")
    run = subprocess.run(["simavr", "-m", "atmega2560", "-f", "16000000", str(elf)], capture_output=True,
                         timeout=timeout)
    out = (run.stdout + run.stderr).decode("latin-1")
    if "done" not in out:
        raise PecgenError(f"simavr run did not finish: {out[-500:]}")
    cycles: dict[str, list[int]] = {}
    for name, c in re.findall(r"cycles (\S+) (\d+)", out):
        cycles.setdefault(name, []).append(int(c))
    return cycles


# ---------------------------------------------------------------------------------------
# 1. calibration: each cost class alone
# ---------------------------------------------------------------------------------------
MUL_SHIFTS = range(0, F.MAX_PRODUCT_SHIFT + 1)
ALIGN_SHIFTS = [k for k in range(-31, 32) if k != 0]
DIV_SHIFTS = range(-31, 32)
TANH_SHIFTS = range(0, 27)
SAMPLES = 12


def _kernels() -> list[tuple[str, str, int | None, str]]:
    """(kernel name, cost class, parameter, C body computing r from a, b)."""
    k: list[tuple[str, str, int | None, str]] = []
    for s in MUL_SHIFTS:
        k.append((f"mul_{s}", "mul", s, f"r = pec_mpy_c(a, b, {s});"))
    for s in ALIGN_SHIFTS:
        body = f"r = a >> {s};" if s > 0 else f"r = pec_shl(a, {-s});"
        k.append((f"shift_{s}".replace("-", "m"), "shift", s, body))
    for s in DIV_SHIFTS:
        body = f"r = pec_div_shl(a, b, {s});" if s >= 0 else f"r = pec_div_shr(a, b, {-s});"
        k.append((f"div_{s}".replace("-", "m"), "div", s, body))
    for s in TANH_SHIFTS:
        k.append((f"tanh_{s}", "tanh", s, f"r = pec_tanh(a, {s});"))
    k += [("add", "add", None, "r = a + b;"), ("neg", "neg", None, "r = -a;"),
          ("minmax", "minmax", None, "r = pec_max(a, b);"),
          ("sat", "sat", None, "r = pec_sat(a, INT32_C(-1000000), INT32_C(1000000));"),
          # the dot kernel: its length not a compile-time constant (as in a network), and every
          # operand -1, the slowest for avr-gcc's 64-bit multiply (the audit prices the worst path)
          ("dot_8", "dot", 8, "volatile uint16_t nn = 8u; r = pec_dot(kernel_w, kernel_x, nn) + 0 * a;"),
          ("dot_32", "dot", 32, "volatile uint16_t nn = 32u; r = pec_dot(kernel_w, kernel_x, nn) + 0 * a;"),
          ("compare", "compare", None, "r = (a >= b) ? INT32_C(1073741824) : INT32_C(0);"),
          ("select", "select", None, "r = (a != INT32_C(0)) ? b : a;"),
          # a flag's if/else as codegen.core.branches prints it, inside the statement chain (values
          # live across it spill at the join): priced as this kernel less the plain chain
          ("branch_chain", "branch_chain", STATEMENT_CHAIN, _statement_chain(STATEMENT_CHAIN, branch_at=STATEMENT_CHAIN)),
          ("ratio01", "ratio01", None, "r = pec_ratio01(a < 0 ? -(a / 2) : a / 2, (a < 0 ? -a : a) + 1);"),
          ("ratio01_skip", "ratio01.skip", None, "r = pec_ratio01((a < 0 ? -a : a) + 1, (a < 0 ? -a : a) + 1);"),
          ("immediate", "immediate", None, "r = INT32_C(123456789) + 0 * a;"),
          ("table_load", "table_load", None, "r = kernel_table[(uint8_t)a & 7u];"),
          ("store", "store", None, "kernel_out.x = a; r = 0;"),
          ("argmin", "argmin", None,
           "if (a < best_J) { best_J = a; best_u = 1; best_j = 3; best_p1 = b; best_p2 = a; best_p3 = b; } r = 0;"),
          ("baseline", "baseline", None, "r = a;"),
          ("statement_chain", "statement_chain", STATEMENT_CHAIN, _statement_chain(STATEMENT_CHAIN))]
    return k


STATEMENT_CHAIN = 16      # live values in the statement kernel: more than the AVR's registers hold
CHAIN_STATEMENTS = 32


def _statement_chain(live: int, n: int = CHAIN_STATEMENTS, branch_at: int | None = None) -> str:
    """A straight-line block as the printer emits it: n statements ``t_k = t_(k-1) + t_(k-live)``
    with ``live`` values live at once, so the compiler keeps some in registers and spills the
    rest (the generated step's live set is larger than the AVR's 32 registers hold).
    ``branch_at``: statement k becomes an if/else on a flag (add in one arm, subtract in the
    other), as :mod:`codegen.core.branches` prints one."""
    lines = ["int32_t t0 = a;", "int32_t t1 = b;"]
    for k in range(2, n):
        x, y = f"t{k - 1}", f"t{max(0, k - live)}"
        if k == branch_at:
            lines.append(f"int32_t t{k}; if (t{k - 3} != INT32_C(0)) {{ t{k} = {x} + {y}; }} else {{ t{k} = {x} - {y}; }}")
        else:
            lines.append(f"int32_t t{k} = {x} + {y};")
    lines.append("r = " + " + ".join(f"t{k}" for k in range(n - live, n)) + ";")
    return " ".join(lines)


def _operands(cls: str, param, rng) -> tuple[int, int]:
    """Operands the class sees in the generated code: in range, no quotient overflow."""
    if cls == "div":
        m = int(rng.integers(1 << 20, 1 << 30)) * int(rng.choice([-1, 1]))
        s = max(param or 0, 0)
        n = int(rng.integers(-(1 << 30), 1 << 30)) >> s if s else int(rng.integers(-(1 << 30), 1 << 30))
        return n, m
    if cls == "tanh":                  # |x| < 8 in IQ(6 + s), mostly inside the table
        bound = min(8 << (6 + param), 2 ** 31 - 1)
        return int(rng.integers(-bound, bound)), 0
    return int(rng.integers(-(2 ** 31), 2 ** 31)), int(rng.integers(-(2 ** 31), 2 ** 31))


def calibration_source(kernels, seed: int = 0) -> tuple[str, str]:
    """(kernels C file, bench header): each kernel timed on SAMPLES operand pairs."""
    rng = np.random.default_rng(seed)
    lines = ['#include <stdint.h>', '#include "pecgen_iq.h"', '#include "pecgen_tanh.h"',
             "volatile int32_t kin_a, kin_b, kout;",
             "const int32_t kernel_table[8] = { 1, 2, 3, 4, 5, 6, 7, 8 };",
             "const PEC_TABLE int32_t kernel_w[32] = { " + ", ".join(["INT32_C(-1)"] * 32) + " };",
             "const int32_t kernel_x[32] = { " + ", ".join(["INT32_C(-1)"] * 32) + " };",
             "volatile struct { int32_t x; } kernel_out;",
             "static int32_t best_J = INT32_MAX, best_p1, best_p2, best_p3;",
             "static int16_t best_u, best_j;"]
    calls, data = [], []
    for name, cls, param, body in kernels:
        lines.append(f"__attribute__((noinline)) void k_{name}(void);")
        lines.append(f"__attribute__((noinline)) void k_{name}(void) "
                     f"{{ const int32_t a = kin_a; const int32_t b = kin_b; int32_t r; (void)b; {body} kout = r; }}")
        pairs = [_operands(cls, param, rng) for _ in range(SAMPLES)]
        data.append(f"static const int32_t d_{name}[{SAMPLES}][2] = {{ " +
                    ", ".join(f"{{ INT32_C({a}), INT32_C({b}) }}" for a, b in pairs) + " };")
        calls.append(f'    for (k = 0; k < {SAMPLES}; ++k) {{ kin_a = d_{name}[k][0]; kin_b = d_{name}[k][1]; '
                     f'MEASURE("{name}", k_{name}()); kernels_reset(); }}')
    lines.append("void kernels_reset(void);")
    lines.append("void kernels_reset(void) { best_J = INT32_MAX; (void)best_u; (void)best_j; "
                 "(void)best_p1; (void)best_p2; (void)best_p3; }")
    decls = "\n".join([f"void k_{name}(void);" for name, *_ in kernels] + ["void kernels_reset(void);"])
    bench = "\n".join(["#include <stdint.h>", "extern volatile int32_t kin_a, kin_b;", decls, *data,
                       "static void BENCH_RUN(void)", "{", "    uint8_t k;", *calls, "}", ""])
    return "\n".join(lines) + "\n", bench


def calibrate(workdir: Path) -> dict[tuple[str, int | None], float]:
    """Worst cycles of each (cost class, parameter) over its operand pairs, less the baseline
    kernel (r = a from and to volatile memory: a kernel's own loads and store). Each statement of the generated code then
    adds ``statement``: the loads and stores of a straight-line block whose live values exceed
    the registers, per statement (:func:`_statement_chain`; about 10 cycles against the
    baseline's 24: most operands come from registers or the stack, not volatile memory)."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "pecgen_iq.h").write_text(emit.render_runtime())
    (workdir / "pecgen_tanh.h").write_text(emit.render_tanh())
    kernels = _kernels()
    got: dict[str, list[int]] = {}
    for start in range(0, len(kernels), 40):      # the ATmega2560's 8 KB of RAM holds 40 at a time
        batch = kernels[start:start + 40]
        if not any(k[1] == "baseline" for k in batch):
            batch = batch + [k for k in kernels if k[1] == "baseline"]
        src, bench = calibration_source(batch, seed=start)
        (workdir / "kernels.c").write_text(src)
        got.update(run_avr(workdir, [workdir / "kernels.c"], bench))
    base = float(np.mean(got["baseline"]))
    # the slowest of the operand pairs: the audit prices the worst path (avr-gcc's 64-bit
    # multiply and the division take longer on some operands than on others)
    costs = {(cls, param): max(0.0, float(np.max(got[name])) - base) for name, cls, param, _ in _kernels()
             if cls not in ("baseline", "statement_chain", "branch_chain")}
    # what a statement of straight-line code adds to its operation: its operands' loads and its
    # result's store where they spill, measured on the chain (the adds, 4 cycles each alone, less)
    n_adds = CHAIN_STATEMENTS - 2 + STATEMENT_CHAIN - 1
    chain = float(np.mean(got["statement_chain"])) - base
    costs[("statement", None)] = max(0.0, chain / n_adds - costs[("add", None)])
    costs[("branch", None)] = max(0.0, float(np.max(got["branch_chain"])) - float(np.max(got["statement_chain"])))
    return costs


def write_avr_model(costs: dict[tuple[str, int | None], float], path: Path) -> None:
    """targets/avr/cost.yaml from calibrated costs (the classes the C28x model prices, on the AVR)."""
    by: dict[str, dict] = {}
    for (cls, param), c in sorted(costs.items(), key=lambda kv: (kv[0][0], -999 if kv[0][1] is None else kv[0][1])):
        by.setdefault(cls, {})[param] = round(c, 1)
    ops_out = {}
    for cls, table in by.items():
        if None in table and len(table) == 1:
            ops_out[cls] = {"cycles": table[None]}
        else:
            vals = [v for k, v in table.items() if k is not None]
            ops_out[cls] = {"cycles": round(float(np.mean(vals)), 1), "by_param": {k: v for k, v in table.items()}}
    stmt = ops_out.pop("statement")["cycles"]
    # the classes the audit uses: each operation's statement also loads and stores (baseline)
    model_ops = {}
    for cls, key in (("add", "add"), ("neg", "neg"), ("minmax", "minmax"), ("sat", "sat"), ("compare", "compare"),
                     ("select", "select"), ("div", "div"),
                     ("ratio01", "ratio01"), ("ratio01.skip", "ratio01.skip"), ("tanh", "tanh")):
        model_ops[cls] = dict(ops_out[key])
        model_ops[cls]["cycles"] = round(model_ops[cls]["cycles"] + stmt, 1)
        if "by_param" in model_ops[cls]:
            model_ops[cls]["by_param"] = {k: round(v + stmt, 1) for k, v in model_ops[cls]["by_param"].items()}
    for cls in ("mul.iqmpy", "mul.wide", "mul.int32"):
        model_ops[cls] = {"cycles": round(ops_out["mul"]["cycles"] + stmt, 1),
                          "by_param": {k: round(v + stmt, 1) for k, v in ops_out["mul"]["by_param"].items()}}
    model_ops["shift"] = {"cycles": ops_out["shift"]["cycles"], "by_param": ops_out["shift"]["by_param"]}
    d8, d32 = ops_out["dot"]["by_param"][8], ops_out["dot"]["by_param"][32]
    slope = (d32 - d8) / 24                       # the dot kernel: linear in its length
    model_ops["dot"] = {"cycles": round(d8 - 8 * slope + stmt, 1), "per_param": round(slope, 2)}
    model_ops["copy"] = {"cycles": 0.0}
    # a flag's if/else: its test, jumps and the spills at the join, measured in the statement
    # chain (the arms' statements and each result's assignment are priced as their own classes)
    model_ops["branch"] = {"cycles": round(max(ops_out["branch"]["cycles"], ops_out["select"]["cycles"] + stmt), 1)}
    for cls in ("immediate", "table_load", "store", "argmin"):
        model_ops[cls] = {"cycles": round(ops_out[cls]["cycles"] + (stmt if cls in ("immediate", "table_load") else 0), 1)}
    model_ops["loop_iteration"] = {"cycles": round(ops_out["table_load"]["cycles"] + 10.0, 1)}
    model_ops["call"] = {"cycles": 80.0}
    for v in model_ops.values():
        v.update({"words": 0, "basis": "calibrated" if v["cycles"] not in (0.0, 80.0) else "modelled",
                  "source": "SIMAVR" if v["cycles"] not in (0.0, 80.0) else "AVR"})
    model_ops["call"]["sequence"] = "call + ret (5+5) and the prologue/epilogue's 18 push/pop pairs (4 cycles each)"
    model_ops["loop_iteration"]["sequence"] = "the duty load (a table load) and the counter's increment, compare, branch"
    doc = {
        "target": "avr", "chip": "ATmega2560 (simavr, 16 MHz)", "clock_hz": 16.0e6,
        "sources": {"SIMAVR": "calibrated: each class timed alone in simavr (codegen/targets/avr/measure.py), slowest of "
                              f"{SAMPLES} operand pairs, avr-gcc {' '.join(AVR_FLAGS)}",
                    "AVR": "modelled from the AVR instruction set manual's cycle counts"},
        "ops": model_ops, "isr": {}, "adc_latency": {"cycles": 0},
        "placement": {"step": {"core": "CPU1"}, "pinn": {"core": "CPU2"}, "params_from_pinn": {"core": "CPU2"}},
        "memory": {"registers_int32": 4, "stack_context_words": 0},
    }
    header = ("# Cost model of the generated C on an ATmega2560 (avr-gcc -Os), for checking the audit's\n"
              "# method against simavr. Written by `python bench/bench_audit.py --calibrate` from kernels\n"
              "# timed alone; do not edit by hand. cycles: the slowest of the operand pairs; by_param:\n"
              "# per shift count.\n")
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, width=120))


# ---------------------------------------------------------------------------------------
# 2. the generated functions themselves
# ---------------------------------------------------------------------------------------
@dataclass
class Check:
    function: str
    measured: np.ndarray         # cycles per call (simavr)
    predicted: np.ndarray        # the audit's cycles for the same call's path
    worst_case: float            # the audit's worst path

    @property
    def ratio(self) -> np.ndarray:
        return self.predicted / self.measured

    def as_dict(self) -> dict:
        r = self.ratio
        return {"function": self.function, "calls": int(len(self.measured)),
                "measured_mean": float(self.measured.mean()), "measured_max": float(self.measured.max()),
                "predicted_mean": float(self.predicted.mean()), "audit_worst_case": self.worst_case,
                "ratio_mean": float(r.mean()), "ratio_min": float(r.min()), "ratio_max": float(r.max()),
                "worst_case_over_measured_max": self.worst_case / float(self.measured.max())}


def _path_prediction(comp, vec, model, worst: float) -> np.ndarray:
    """Each vector's cycles on the path it takes, from the audit's worst path: less, per if
    (codegen.core.branches) where it runs the shorter arm, the difference of the arms, and per
    ratio01 on its path that skips the division (n >= m), the division's saving."""
    g = comp.graph
    order = list(prologue_nodes(g, branches.outputs(g)))
    found = branches.find(g, order)
    watch = {b.cond for b in found}
    seen: dict[int, np.ndarray] = {}
    ratios: dict[int, np.ndarray] = {}          # ratio01 node -> the divisions it skipped, per vector
    n_vec = len(next(iter(vec.ints.values())))

    def on_eval(i, n, vals):
        if n.op == "ratio01":
            p = qformat.plan(n, [g.nodes[a] for a in n.args])
            a, b = (align(v, qf, qt) for v, (qf, qt) in zip(vals, p["align"]))
            skips = np.broadcast_to(a >= b, (n_vec,)).astype(np.int64)     # once per evaluation (a loop's: per candidate)
            ratios[i] = ratios.get(i, 0) + skips
        elif n.op == "select" and n.args[0] in watch:        # the flag, as the if tests it
            seen[n.args[0]] = np.broadcast_to(np.asarray(vals[0]) != 0, (n_vec,))
    emulator.run(g, vec.ints, with_errors=False, on_eval=on_eval)
    on_path = {i: np.ones(n_vec, dtype=bool) for i in ratios}
    consts = {i for i, n in enumerate(g.nodes) if n.op == "const"}
    predicted = np.full(n_vec, float(worst))
    for b in found:
        c_then, c_else = (cycles_of(model, g, arm, consts) for arm in (b.then, b.other))
        takes_then = seen[b.cond]
        shorter_then = c_then < c_else      # the audit charged the longer (ties: the else arm)
        predicted -= np.where(takes_then == shorter_then, abs(c_then - c_else), 0.0)
        for arm, mask in ((b.then, takes_then), (b.other, ~takes_then)):
            for i in arm:
                if i in on_path:
                    on_path[i] = mask
    saving = model.ops["ratio01"].cycles - model.ops["ratio01.skip"].cycles
    for i, skips in ratios.items():
        predicted -= np.where(on_path[i], skips, 0) * saving
    return predicted


def measure_step(comp, n: int, workdir: Path, seed: int = 1) -> Check:
    if comp.step_graph is not None:
        raise PecgenError("the simavr check measures the single-rate step; fix: measure the spec with "
                          "rates.update_every: 1 (the split moves the same operations)")
    workdir.mkdir(parents=True, exist_ok=True)
    for fname, text in comp.files.items():
        (workdir / fname).write_text(text)
    name = comp.spec.c_prefix
    write_selftest_header(comp, n, workdir / "vectors.h", seed=seed)
    ins, state, outs = emit.interface(comp.graph)
    params = emit.param_fields(comp.graph)
    body = ["#include \"vectors.h\"", "static void BENCH_RUN(void)", "{", "    int16_t k;",
            f"    for (k = 0; k < {name.upper()}_N_VECTORS; ++k) {{",
            f"        {name}_in_t x;", f"        {name}_state_t s;", f"        {name}_out_t o;"]
    if params:
        body.append(f"        {name}_params_t p;")
        body += [f"        p.{f.name} = {name}_vec_params[k][{i}];" for i, f in enumerate(params)]
    body += [f"        x.{f.name} = ({f.ctype}){name}_vec_in[k][{i}];" for i, f in enumerate(ins)]
    body += [f"        s.{f.name} = ({f.ctype}){name}_vec_state[k][{i}];" for i, f in enumerate(state)]
    call = f"{name}_step(&s, {'&p, ' if params else ''}&x, &o)"
    body += [f'        MEASURE("step", {call});', "        (void)o;", "    }", "}", ""]
    got = run_avr(workdir, [workdir / f"{name}.c"], "\n".join(body))
    measured = np.array(got["step"], dtype=float)
    model = load_target("avr")
    worst = audit(comp, "avr")["functions"][f"{name}_step"]["cycles"]
    predicted = _path_prediction(comp, make_vectors(comp, n, seed), model, worst)
    return Check("step", measured, predicted.astype(float), worst)


def measure_pinn(comp, n: int, workdir: Path, seed: int = 2) -> Check:
    """The generated PINN on n random windows inside its envelope (no data-dependent branch
    but tanh's table range)."""
    workdir.mkdir(parents=True, exist_ok=True)
    for fname, text in comp.files.items():
        (workdir / fname).write_text(text)
    name = comp.spec.c_prefix
    cp = comp.pinn
    bounds = window_bounds(comp.spec)
    rng = np.random.default_rng(seed)
    lo = np.array([bounds[k][0] for k in cp.input_names])
    hi = np.array([bounds[k][1] for k in cp.input_names])
    w = quantise_window(cp, rng.uniform(lo, hi, (n, len(lo))))
    rows = ",\n".join("    { " + ", ".join(f"INT32_C({int(v)})" for v in row) + " }" for row in w)
    bench = "\n".join([f'#include "{name}_pinn.h"', f"static const int32_t windows[{n}][{len(lo)}] = {{", rows,
                       "};", "static void BENCH_RUN(void)", "{", "    int16_t k;", f"    int32_t est[{len(cp.graph.prologue_out)}];",
                       f"    for (k = 0; k < {n}; ++k) {{", f'        MEASURE("pinn", {name}_pinn(windows[k], est));',
                       "    }", "}", ""])
    got = run_avr(workdir, [workdir / f"{name}_pinn.c"], bench)
    measured = np.array(got["pinn"], dtype=float)
    worst = audit(comp, "avr")["functions"][f"{name}_pinn"]["cycles"]
    return Check("pinn", measured, np.full(len(measured), worst), worst)
