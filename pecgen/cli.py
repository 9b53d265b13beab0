"""``pecgen``: the command line (also ``python -m pecgen`` and ``python -m codegen``).

Every command takes a spec path, exits 2 with a one-line reason on bad input, and prints
JSON with ``--json``. The commands import their stage when they run, so that ``pecgen
generate`` does not pay for matplotlib (sim/'s plots) or PyTorch (pinn/'s training).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from codegen import __version__
from codegen.errors import PecgenError
from codegen.spec import load_spec


def _spec(path: str):
    return load_spec(path)


def _emit(obj: dict, as_json: bool, human) -> None:
    if as_json:
        print(json.dumps(obj, indent=2, sort_keys=True))
    else:
        human(obj)


def cmd_check(a) -> int:
    from codegen.figures import derived_figures
    spec = _spec(a.spec)
    figs = derived_figures(spec)

    def show(f):
        print(f"spec '{spec.name}': valid")
        for k, v in f.items():
            print(f"  {k:<34} {v}")
    _emit(figs, a.json, show)
    return 0


def cmd_generate(a) -> int:
    from codegen.ir import dump
    from codegen.pipeline import compile_spec, default_outdir, write_files
    spec = _spec(a.spec)
    comp = compile_spec(spec)
    out = Path(a.output) if a.output else default_outdir(spec)
    paths = write_files(comp.files, out)
    if a.dump_ir == "file":
        ir_path = out / f"{spec.name}.ir.txt"
        ir_path.write_text(dump(comp.graph))
        paths.append(ir_path)
    elif a.dump_ir == "stdout":
        print(dump(comp.graph), end="")
        return 0
    info = {"spec": spec.name, "files": [str(p) for p in paths], "nodes": len(comp.graph.nodes)}
    _emit(info, a.json, lambda i: print("\n".join(f"wrote {p}" for p in i["files"])))
    return 0


def cmd_verify(a) -> int:
    from codegen.pipeline import compile_spec
    from codegen.verify import verify
    comp = compile_spec(_spec(a.spec))
    res = verify(comp, n=a.vectors, seed=a.seed)

    def show(r):
        print(f"{r['vectors']} vectors, spec '{r['spec']}'")
        print(f"  C vs emulator: {r['mismatch_vs_emulator']} mismatching vectors (bit-exact required)")
        print(f"  C vs float:    {r['mismatch_vs_float']} decision mismatches, {r['near_ties_vs_float']} near-ties "
              f"({100 * r['near_tie_fraction']:.3f} %; limit 0.1 %)")
        print(f"  error bounds:  {r['bound_violations']} violations of the proven bound")
        for k, v in r["max_abs_error"].items():
            print(f"  max |C - float| {k:<10} {v:.3g}")
        print("PASS" if r["passed"] else "FAIL")
    _emit(res, a.json, show)
    return 0 if res["passed"] else 1


def cmd_vectors(a) -> int:
    from codegen.pipeline import compile_spec
    from codegen.selftest import write_selftest_header
    from codegen.verify import write_vectors_csv
    comp = compile_spec(_spec(a.spec))
    out = Path(a.output)
    write_vectors_csv(comp, a.n, out, seed=a.seed)
    header = write_selftest_header(comp, a.n, out.with_suffix(".h"), seed=a.seed)
    _emit({"csv": str(out), "header": str(header), "vectors": a.n}, a.json,
          lambda i: print(f"wrote {i['csv']} and {i['header']} ({i['vectors']} vectors)"))
    return 0


def cmd_audit(a) -> int:
    from codegen.audit import audit
    from codegen.pipeline import compile_spec
    from .report import audit_lines
    res = audit(compile_spec(_spec(a.spec)), target=a.target)
    _emit(res, a.json, lambda r: print("\n".join(audit_lines(r, markdown=False))))
    return 1 if a.fail_over_budget and not res["fits"] else 0


def cmd_build(a) -> int:
    from .report import build
    res = build(_spec(a.spec), vectors=a.vectors, outdir=Path(a.output) if a.output else None,
                simulate=not a.no_simulate)
    _emit(res, a.json, lambda r: print(f"report: {r['report']}\n{'PASS' if r['passed'] else 'FAIL'}"))
    return 0 if res["passed"] else 1


def cmd_simulate(a) -> int:
    spec = _spec(a.spec)
    if a.list:
        rows = [{"name": sc.name, "load": sc.load, "value": sc.value, "steps": sc.steps, "vin_steps": sc.vin_steps,
                 "duration_s": sc.duration, "start": sc.start, "description": sc.description} for sc in spec.scenarios]
        _emit({"scenarios": rows}, a.json, lambda r: print("\n".join(
            f"{x['name']:<22} {x['load']} {x['value']:g}{' steps ' + str(list(x['steps'])) if x['steps'] else ''}"
            f"{' V_in steps ' + str(list(x['vin_steps'])) if x['vin_steps'] else ''}  {x['duration_s'] * 1e3:g} ms"
            for x in r["scenarios"])))
        return 0
    if not a.scenario:
        raise PecgenError("give --scenario NAME (or --list to see them)")
    from sim.simulate import simulate
    res = simulate(spec, a.scenario, a.controller.split(","), impl=a.impl, duty=a.duty,
                   plot=Path(a.plot) if a.plot else None)

    def show(r):
        for m in r["runs"]:
            st = "not settled" if not m["settled"] else f"{m['settling_time_s'] * 1e6:.1f} us"
            print(f"{r['scenario']} / {m['controller']}: settling {st} (band +-{m['settling_band_v'] * 1e3:.0f} mV), "
                  f"peak {m['peak_deviation_v'] * 1e3:.2f} mV, IAE {m['iae_v_s'] * 1e6:.3f} uV s, "
                  f"ripple {m['ripple_pp_v'] * 1e3:.1f} mV pp, error {m['steady_state_error_v'] * 1e3:.2f} mV, "
                  f"{m['periods_per_s']:.0f} periods/s")
        if "plot" in r:
            print(f"plot: {r['plot']}")
    _emit(res, a.json, show)
    return 0


def cmd_netlist(a) -> int:
    from sim.netlist import netlist
    spec = _spec(a.spec)
    text = netlist(spec, a.duty, a.load_ohm if a.load_ohm else spec.converter.R_load, periods=a.periods)
    if a.output:
        Path(a.output).write_text(text)
        _emit({"netlist": a.output}, a.json, lambda r: print(f"wrote {r['netlist']}"))
    else:
        print(text, end="")
    return 0


def cmd_train(a) -> int:
    spec = _spec(a.spec)
    from pinn.train import train
    res = train(spec, samples=a.samples, max_epochs=a.epochs, out=Path(a.output) if a.output else None,
                progress=not a.no_progress)

    def show(r):
        print(f"trained {r['epochs']} epochs (best {r['best_epoch']}) in {r['train_seconds']:.1f} s "
              f"(+{r['data_seconds']:.1f} s data), {r['parameters']} parameters")
        print(f"  validation RMSE of the normalised next state: {r['val_rmse_state']:.4g}")
        for k, v in r["param_error_pct"].items():
            print(f"  {k:<4} mean |error| {v:7.2f} % clean, {r['param_error_pct_noisy'].get(k, float('nan')):7.2f} % "
                  "with 10-LSB ADC noise")
        print(f"  ONNX: {r['onnx']} (max |onnxruntime - torch| = {r['onnx_max_abs_error_vs_torch']:.2g})")
        print(f"  plots: {', '.join(r['plots'])}")
    _emit(res.as_dict(), a.json, show)
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pecgen", description="Compile a boost converter's FCS-MPC spec into "
                                "verified fixed-point C for the TI C2000 (C28x).")
    p.add_argument("--version", action="version", version=f"pecgen {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, fn, help_):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("spec", help="spec YAML, e.g. spec/pmlkboostevm.yaml")
        sp.add_argument("--json", action="store_true", help="print JSON (for CI pipelines)")
        sp.set_defaults(fn=fn)
        return sp

    add("check", cmd_check, "validate the spec and print derived figures (d_ss, CCM/DCM boundary load, PWM period)")
    g = add("generate", cmd_generate, "write the fixed-point C (default generated/<spec name>/)")
    g.add_argument("-o", "--output", help="output folder")
    g.add_argument("--dump-ir", nargs="?", const="stdout", choices=["stdout", "file"],
                   help="print the IR: every node with its interval, Q format and error bound "
                        "('file': write <name>.ir.txt beside the C)")
    v = add("verify", cmd_verify, "generated C (gcc, ctypes) vs bit-exact emulator vs CasADi float reference")
    v.add_argument("--vectors", type=int, default=100_000, help="number of random vectors (default 100000)")
    v.add_argument("--seed", type=int, default=0)
    t = add("vectors", cmd_vectors, "write test vectors as CSV (SI units) and as a C header for an on-target self-test")
    t.add_argument("-n", type=int, default=100, help="number of vectors (default 100)")
    t.add_argument("-o", "--output", required=True, help="CSV path; the header goes beside it as .h")
    t.add_argument("--seed", type=int, default=0)
    sm = add("simulate", cmd_simulate, "closed loop against the switching-level plant (sim/): metrics, plot")
    sm.add_argument("--scenario", help="scenario name from the spec (see --list)")
    sm.add_argument("--controller", default="mpc",
                    help="mpc (generated C in the loop), mpc-nominal, pi, open-loop; several: mpc,pi")
    sm.add_argument("--impl", choices=["c", "reference"], default="c",
                    help="MPC implementation: the generated C (SIL) or the CasADi float reference")
    sm.add_argument("--duty", type=float, help="duty for --controller open-loop")
    sm.add_argument("--plot", help="write a PNG of v_o, i_L, duty and the switch node")
    sm.add_argument("--list", action="store_true", help="list the spec's scenarios")
    nl = add("netlist", cmd_netlist, "write a SPICE netlist of the converter (open loop, fixed duty) for ngspice")
    nl.add_argument("--duty", type=float, default=0.5)
    nl.add_argument("--load-ohm", type=float, help="resistive load (default: the spec's R_load)")
    nl.add_argument("--periods", type=int, default=400)
    nl.add_argument("-o", "--output", help="netlist path (default: stdout)")
    tr = add("train", cmd_train, "train the PINN on sim/ data (PyTorch), export ONNX, plot the losses and estimates")
    tr.add_argument("--samples", type=int, help="number of samples (default: the spec's pinn.samples)")
    tr.add_argument("--epochs", type=int, help="maximum epochs (default: the spec's pinn.max_epochs)")
    tr.add_argument("-o", "--output", help="folder for the ONNX model and plots (default: beside the spec)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    au = add("audit", cmd_audit, "static timing and memory audit of the generated functions on the target "
                                 "(cycles per function against its period, CPU load per core, code/data/stack)")
    au.add_argument("--target", default="c28x",
                    help="cost model: c28x (TMS320F28379D, the deployment target) or avr (ATmega2560, measurable "
                         "in simavr: the check of the method)")
    au.add_argument("--fail-over-budget", action="store_true", help="exit 1 when anything does not fit (for CI gates)")
    b = add("build", cmd_build, "the main job: check, generate, verify, simulate every scenario (MPC and PI); "
                                "report in build/<spec name>/")
    b.add_argument("--vectors", type=int, default=100_000, help="verification vectors (default 100000)")
    b.add_argument("-o", "--output", help="build folder (default build/<spec name>)")
    b.add_argument("--no-simulate", action="store_true", help="skip the closed-loop runs")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.fn(args)
    except PecgenError as exc:
        print(f"pecgen: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pecgen: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:          # e.g. `pecgen verify ... | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
