"""``pecgen``: the command line (also ``python -m pecgen`` and ``python -m codegen``).

Every command takes a spec path, exits 2 with a one-line reason on bad input, and prints
JSON with ``--json``. The commands import their stage when they run, so that ``pecgen
generate`` does not pay for matplotlib (sim/'s plots) or PyTorch (pinn/'s training).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import threading
from pathlib import Path

from codegen import __version__, targets
from codegen.errors import PecgenError, SpecError
from codegen.spec.parse import load_spec


def _spec(path: str, rules_stop: bool = True):
    """The spec, and its design rules: an error stops the command (one line; `pecgen check`
    lists every finding)."""
    spec = load_spec(path)
    if rules_stop:
        from codegen.design import rules
        errs = rules.errors(rules.check(spec))
        if errs:
            more = f" ({len(errs) - 1} more: pecgen check {path})" if len(errs) > 1 else ""
            raise SpecError(errs[0].field, errs[0].reason, errs[0].fix + more)
    return spec


def json_safe(obj):
    """JSON has no NaN or infinity (RFC 8259): undefined metrics become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def _emit(obj: dict, as_json: bool, human) -> None:
    if as_json:
        print(json.dumps(json_safe(obj), indent=2, sort_keys=True, allow_nan=False))
    else:
        human(obj)


# --- the arguments' contract: each checked before any work, one line naming it and the fix ---
class ArgumentError(SpecError):
    """A bad command-line argument (argparse's own errors arrive here too)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):           # argparse: "argument --vectors: <reason>"
        field, _, reason = message.partition(": ") if message.startswith("argument ") else ("", "", message)
        field = field.removeprefix("argument ").split("/")[-1] or self.prog
        problem, _, fix = reason.partition("; fix: ")
        raise ArgumentError(field, problem, fix or f"see `{self.prog} --help`")


def _typed(convert, what: str, bad, fix: str):
    """An argparse type: ``convert`` the text (else "not <what>"), then ``bad(v)`` says why a
    value is refused (None: accepted)."""
    def parse(text: str):
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}; fix: {fix}") from None
        why = bad(v)
        if why:
            raise argparse.ArgumentTypeError(f"{why}; fix: {fix}")
        return v
    return parse


def _count(hi: int, why_hi: str):
    return _typed(int, "a whole number",
                  lambda v: f"must be > 0, got {v}" if v <= 0 else (f"{v:,} is more than {hi:,} ({why_hi})" if v > hi
                                                                    else None),
                  f"give a count from 1 to {hi:,}")


count = _count(10_000_000, "a count this large would run for days")
vector_count = _count(1_000_000, "about 10 KB of memory each: run batches with --seed")
duty = _typed(float, "a number", lambda v: None if 0.0 <= v <= 1.0 else f"duty {v:g} is outside [0, 1]",
              "give a duty between 0 and 1")
sample_index = _typed(int, "a whole number", lambda v: "must be >= 0" if v < 0 else None, "give a sample index >= 0")
worker_count = _count(256, "more processes than a machine runs well")
ohms = _typed(float, "a number", lambda v: None if v > 0 and math.isfinite(v) else f"load {v:g} ohm is not > 0",
              "give a load in ohms > 0")


def _writable_parent(path: Path, field: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ArgumentError(field, f"{probe} is a file, not a folder", "choose a path inside a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ArgumentError(field, f"{probe} is not writable", "choose a folder you can write to")


def out_dir(path: str | None, field: str = "--output") -> Path | None:
    """An output folder: not an existing file, inside a writable folder."""
    if path is None:
        return None
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ArgumentError(field, f"{p} is a file, not a folder", "name a folder (it is created if absent)")
    _writable_parent(p / "x", field) if p.exists() else _writable_parent(p, field)
    return p


def out_file(path: str | None, field: str = "--output") -> Path | None:
    """An output file: not an existing folder, inside a writable folder."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise ArgumentError(field, f"{p} is a folder, not a file", "name a file")
    _writable_parent(p, field)
    return p


def cmd_new(a) -> int:
    """A complete starting spec from V_in, V_o, P and f_s (codegen/design/new.py)."""
    import yaml

    from codegen.design import rules
    from codegen.design.new import WINDOW_VECTORS, baseline_candidates, derive, render, size_window
    from codegen.spec.parse import MAX_PWM_PERIODS, parse_spec
    from codegen.spec.units import parse_quantity
    from sim.tuning import tune_pi
    out = out_file(a.output)
    if out is not None and out.exists() and not a.force:
        raise ArgumentError("--output", f"{out} exists", "pass --force to replace it, or name another file")
    values = [parse_quantity(v, unit, f) for v, unit, f in
              ((a.vin, "V", "--vin"), (a.vout, "V", "--vout"), (a.power, "W", "--power"), (a.fsw, "Hz", "--fsw"))]
    name = a.name or (out.stem if out is not None else "boost")
    if not name.isidentifier():
        raise ArgumentError("--name", f"{name!r} is not a C identifier", "give --name with letters, digits and '_'")
    if a.pwm_periods is not None and not 1 <= a.pwm_periods <= MAX_PWM_PERIODS:
        raise ArgumentError("--pwm-periods", f"{a.pwm_periods} is not a count of switching periods from 1 to "
                            f"{MAX_PWM_PERIODS}", "give e.g. --pwm-periods 20, or leave it out (the target's single-rate "
                            "limit and below: 1)")
    d = derive(name, *values, pwm_periods=a.pwm_periods, target=a.target)
    candidates = baseline_candidates(d)
    for baseline in candidates + [candidates[0]]:  # the first PI baseline the tuner can give on this plant
        text = render(d, baseline)                 # (none: the first; the build report then says why)
        spec = parse_spec(yaml.safe_load(text), default_name=name)   # what it writes must load and pass the rules
        try:
            tune_pi(spec)
            break
        except PecgenError:
            continue
    errs = rules.errors(rules.check(spec))
    if errs and errs[0].field.endswith(".source_impedance"):     # the period is shorter than the ADC's conversion
        _, latency = spec.target.device.adc.slowest(spec.plant.sensors, spec.target.clock_hz)
        raise ArgumentError("--fsw", f"its {spec.T_s * 1e9:.0f} ns period is shorter than the ADC's sample window and "
                                     f"conversion, {latency * 1e9:.0f} ns", f"give --fsw below {math.floor(1 / latency / 1e3):d} kHz "
                                     "(pecgen new then says up to which f_s the ISR fits)")
    if errs:
        raise PecgenError(f"internal: pecgen new wrote a spec that fails a design rule: {errs[0].line()}")

    def progress(K, res):
        print(f"  solver_window {K}: {res['mismatch']} of {res['vectors']:,} decisions differ from the enumeration's"
              + ("" if res["mismatch"] else " (beyond 0.1 % near-ties): taken"), file=sys.stderr, flush=True)
    print(f"sizing controller.solver_window on pecgen verify's {WINDOW_VECTORS:,} vectors", file=sys.stderr, flush=True)
    window = size_window(yaml.safe_load(text), name, progress)
    text = render(d, baseline, window)
    spec = parse_spec(yaml.safe_load(text), default_name=name)
    if out is None:
        print(text, end="")
        return 0
    out.write_text(text)
    from codegen.pipeline import compile_spec
    from codegen.timing.audit import audit, f_s_max
    a_ = audit(compile_spec(spec, with_pinn=False))
    isr = a_["functions"][f"{spec.c_prefix}_isr"]
    f_max = f_s_max(a_, isr["cycles"])
    warnings = [f.line() for f in rules.check(spec) if f.level == "warning" and f.field != "sampling.f_s"]
    _emit({"spec": str(out), "name": name, "L_H": spec.converter.L, "C_F": spec.converter.C, "warnings": warnings,
           "duty_set": list(spec.controller.duty_set), "k_p": spec.controller.k_p, "k_i": spec.controller.k_i,
           "solver": spec.controller.solver, "solver_window": window.K,
           "pwm_periods": spec.pwm_periods,
           "isr_cycles": isr["cycles"], "isr_budget_cycles": isr["budget_cycles"], "fits": isr["fits"],
           "f_s_max_hz": f_max},
          a.json, lambda r: print(f"wrote {r['spec']} (L {r['L_H'] * 1e6:.3g} uH, C {r['C_F'] * 1e6:.3g} uF, "
                                  f"M = {len(r['duty_set'])}, window {r['solver_window'] or 'none: enumerate'}, "
                                  f"k_p {r['k_p']:.3g} A/V"
                                  + (f", one decision per {r['pwm_periods']} switching periods"
                                     if r["pwm_periods"] > 1 else "") + "); the audit puts the ISR at "
                                  f"{r['isr_cycles']:,.0f} of its {r['isr_budget_cycles']:,.0f} cycles "
                                  f"({'fits' if r['fits'] else 'does not fit'}; f_s up to {r['f_s_max_hz'] / 1e3:.1f} kHz "
                                  f"fits); next: pecgen check {r['spec']}"
                                  + "".join(f"\n  {w}" for w in r["warnings"])))
    return 0


def cmd_check(a) -> int:
    from codegen.core.figures import derived_figures
    from codegen.design import rules
    spec = _spec(a.spec, rules_stop=False)
    findings = rules.check(spec)
    figs = derived_figures(spec)
    n_err = len(rules.errors(findings))
    if n_err == 0:                      # a design that can work: does what pecgen generates fit the period?
        from codegen.pipeline import compile_spec
        from codegen.timing.audit import audit
        try:        # the ISR as `pecgen audit` prices it: with the PINN's window where its model is trained
            comp = compile_spec(spec)
        except PecgenError:   # no model for this design yet (pecgen train): the step alone
            comp = compile_spec(spec, with_pinn=False)
        findings += rules.audit_findings(audit(comp, spec.target.name))
    figs["design_rules"] = [f.as_dict() for f in findings]

    def show(f):
        verdict = "valid" if n_err == 0 else f"{n_err} design-rule error{'s' if n_err > 1 else ''}"
        print(f"spec '{spec.name}': {verdict}")
        for x in findings:
            print(f"  {x.line()}")
        for k, v in f.items():
            if k != "design_rules":
                print(f"  {k:<34} {v}")
    _emit(figs, a.json, show)
    return 2 if n_err else 0


def cmd_generate(a) -> int:
    from codegen.core.ir import dump
    from codegen.pipeline import compile_spec, default_outdir, write_files
    from codegen.targets.backends import generated_files
    spec = _spec(a.spec)
    out = out_dir(a.output) or default_outdir(spec)
    ir_path = out_file(a.dump_ir, "--dump-ir") if a.dump_ir not in (None, "-") else None
    comp = compile_spec(spec)
    if a.dump_ir == "-":                # the IR to stdout, instead of the C: nothing is written
        print(dump(comp.graph), end="")
        return 0
    files, no_firmware = generated_files(comp)
    paths = write_files(files, out)
    if ir_path is not None:
        ir_path.parent.mkdir(parents=True, exist_ok=True)
        ir_path.write_text(dump(comp.graph))
        paths.append(ir_path)
    info = {"spec": spec.name, "files": [str(p) for p in paths], "nodes": len(comp.graph.nodes),
            "firmware": no_firmware is None, "firmware_note": no_firmware}
    _emit(info, a.json, lambda i: print("\n".join([f"wrote {p}" for p in i["files"]]
                                                  + ([f"firmware/ not generated: {no_firmware}"] if no_firmware else []))))
    return 0


def cmd_verify(a) -> int:
    from codegen.check.verify import verify
    from codegen.pipeline import compile_spec
    comp = compile_spec(_spec(a.spec))
    res = verify(comp, n=a.vectors, seed=a.seed)

    def show(r):
        print(f"{r['vectors']} vectors, spec '{r['spec']}'")
        print(f"  C vs emulator: {r['mismatch_vs_emulator']} mismatching vectors (bit-exact required)")
        print(f"  C vs float:    {r['mismatch_vs_float']} decision mismatches, {r['near_ties_vs_float']} near-ties "
              f"({100 * r['near_tie_fraction']:.3f} %; limit 0.1 %)")
        print(f"  error bounds:  {r['bound_violations']} violations of the proven bound")
        if r["solver"] == "structured":
            e = r["vs_enumeration"]
            print(f"  vs enumerate:  {e['mismatch']} decision mismatches, {e['near_ties']} near-ties (within 0.1 %) "
                  f"of {e['vectors']} running vectors")
            if "fix" in e:
                print(f"  fix: {e['fix']}")
        for k, v in r["max_abs_error"].items():
            print(f"  max |C - float| {k:<10} {v:.3g}")
        print("PASS" if r["passed"] else "FAIL: " + "; ".join(r["failed_because"]))
    _emit(res, a.json, show)
    return 0 if res["passed"] else 1


def cmd_vectors(a) -> int:
    from codegen.check.selftest import write_selftest_header
    from codegen.check.verify import write_vectors_csv
    from codegen.emit.staging import staged_folder
    from codegen.pipeline import compile_spec
    out = out_file(a.output)
    header = out_file(str(out.with_suffix(".h")))
    comp = compile_spec(_spec(a.spec))
    with staged_folder(out.parent) as stage:                  # the CSV and its header, both or neither
        write_vectors_csv(comp, a.n, stage / out.name, seed=a.seed)
        write_selftest_header(comp, a.n, stage / header.name, seed=a.seed)
    _emit({"csv": str(out), "header": str(header), "vectors": a.n}, a.json,
          lambda i: print(f"wrote {i['csv']} and {i['header']} ({i['vectors']} vectors)"))
    return 0


def target_rows() -> list[dict]:
    """The registry (codegen.targets), a row per target, for `pecgen targets`."""
    from codegen.targets.backends import firmware_for
    rows = []
    for t in targets.REGISTRY.values():
        rows.append({"name": t.name, "chip": t.chip, "clock_hz": t.clock_hz, "pwm_clock_hz": t.pwm_clock_hz,
                     "number_formats": list(t.number_formats), "deployable": t.deployable,
                     "firmware": firmware_for(t.name) is not None, "adc_model": t.adc is not None,
                     "cost_model": f"{t.package.replace('.', '/')}/cost.yaml", "summary": t.summary})
    return rows


def cmd_targets(a) -> int:
    rows = target_rows()

    def text(rs):
        for r in rs:
            pwm = f", PWM {r['pwm_clock_hz'] / 1e6:g} MHz" if r["pwm_clock_hz"] else ""
            print(f"{r['name']:6s} {r['chip']}: {r['clock_hz'] / 1e6:g} MHz{pwm}; formats {', '.join(r['number_formats'])}; "
                  f"{'a spec may name it' if r['deployable'] else 'audit only'}; "
                  f"firmware {'yes' if r['firmware'] else 'no'}; {r['cost_model']}")
            print(f"       {r['summary']}")
    _emit(rows, a.json, text)
    return 0


def cmd_audit(a) -> int:
    from codegen.pipeline import compile_spec
    from codegen.timing.audit import audit

    from .report import audit_lines
    res = audit(compile_spec(_spec(a.spec)), target=a.target)
    _emit(res, a.json, lambda r: print("\n".join(audit_lines(r, markdown=False))))
    return 1 if a.fail_over_budget and not res["fits"] else 0


def _windows(text: str) -> tuple[int, ...]:
    vals = tuple(int(v) for v in text.split(","))
    if not vals or any(v < 2 or v > 100_000 for v in vals):
        raise ValueError(text)
    return tuple(sorted(set(vals)))


windows = _typed(_windows, "a comma-separated list of window lengths in periods, 2..100000", lambda v: None,
                 "give e.g. --windows 16,64,256,1024")


def identifiability_lines(r: dict) -> list[str]:
    """The CRLB table for a person: per excitation and sampling, sigma/value at the longest
    window, and the window each parameter needs for 1 %."""
    from pinn.identifiability import format_crlb, format_window
    N = r["windows"][-1]
    lines = [f"Cramer-Rao lower bound, spec '{r['spec']}': sigma / value of an unbiased estimate from the ADC's "
             f"samples (i_L {1e3 * r['adc_sigma']['i_L']:.2f} mA, v_o {1e3 * r['adc_sigma']['v_o']:.2f} mV rms), "
             f"window {N} periods; below, the window for {100 * r['target']:g} %"]
    head = f"  {'excitation':<11} {'samples':>7}  " + "  ".join(f"{p:>10}" for p in r["parameters"])
    lines.append(head)
    for c in r["cases"]:
        last = c["rows"][-1]["crlb_rel"]
        cells = "  ".join(f"{format_crlb(last[p], 'unobserv.'):>10}" for p in r["parameters"])
        need = "  ".join(f"{format_window(c['window_for_target'][p], N):>10}" for p in r["parameters"])
        lines.append(f"  {c['excitation']:<11} {c['samples_per_period']:>4}/T  {cells}")
        lines.append(f"  {'':<11} {'1 % at':>7}  {need}")
    return lines


def cmd_identifiability(a) -> int:
    from pinn import identifiability
    spec = _spec(a.spec)
    plot = out_file(a.plot, "--plot")                  # checked before the work
    res = identifiability.analyse(spec, windows=a.windows)
    if plot is not None:
        identifiability.plot(res, plot)
        res["plot"] = str(plot)

    def show(r):
        print("\n".join(identifiability_lines(r)))
        print("  (* extrapolated: the information of a stationary excitation grows with N)")
        if r.get("plot"):
            print(f"plot: {r['plot']}")
    _emit(res, a.json, show)
    return 0


def cmd_build(a) -> int:
    from .report import build
    spec = _spec(a.spec)
    res = build(spec, vectors=a.vectors, outdir=out_dir(a.output), simulate=not a.no_simulate,
                gen_dir=out_dir(a.generated, "--generated"))
    _emit(res, a.json, lambda r: print("\n".join([f"report: {r['report']}", "PASS" if r["passed"] else "FAIL"]
                                                  + [f"  {k}: {w}" for k, w in r["reasons"].items()])))
    return 0 if res["passed"] else 1


def _scenario_plant(sc) -> str:
    """How a scenario's plant departs from the spec's: drift factors, ramps, a saturating L."""
    parts = [f"{k} x{v:g}" for k, v in sc.plant_scale]
    parts += [f"{k} x{pts[0][1]:g} -> x{pts[-1][1]:g} over {pts[0][0] * 1e3:g}-{pts[-1][0] * 1e3:g} ms"
              for k, pts in sc.plant_ramp]
    if sc.L_saturation:
        parts.append(f"L saturating to {sc.L_saturation[-1][1] * 1e6:g} uH at {sc.L_saturation[-1][0]:g} A")
    return ", ".join(parts)


def cmd_simulate(a) -> int:
    spec = _spec(a.spec)
    if a.list:
        rows = [{"name": sc.name, "load": sc.load, "value": sc.value, "steps": sc.steps, "vin_steps": sc.vin_steps,
                 "duration_s": sc.duration, "start": sc.start, "description": sc.description,
                 "plant": _scenario_plant(sc)} for sc in spec.scenarios]
        _emit({"scenarios": rows}, a.json, lambda r: print("\n".join(
            f"{x['name']:<22} {x['load']} {x['value']:g}{' steps ' + str(list(x['steps'])) if x['steps'] else ''}"
            f"{' V_in steps ' + str(list(x['vin_steps'])) if x['vin_steps'] else ''}  {x['duration_s'] * 1e3:g} ms"
            f"{'  plant: ' + x['plant'] if x['plant'] else ''}{'  (' + x['description'] + ')' if x['description'] else ''}"
            for x in r["scenarios"])))
        return 0
    if not a.scenario:
        raise ArgumentError("--scenario", "missing", "give --scenario NAME (`--list` names them)")
    spec.scenario(a.scenario)                      # an unknown name fails here, before any work
    plot = out_file(a.plot, "--plot")
    from sim.simulate import CONTROLLERS, simulate
    controllers = list(dict.fromkeys(a.controller.split(",")))     # each once, in the order given
    for c in controllers:
        if c not in CONTROLLERS:
            raise ArgumentError("--controller", f"unknown controller {c!r}", f"use one of {', '.join(CONTROLLERS)}")
    if a.duty is not None and "open-loop" not in controllers:
        raise ArgumentError("--duty", "applies to --controller open-loop only", "add open-loop to --controller, or drop --duty")
    if "open-loop" in controllers and a.duty is None:
        raise ArgumentError("--duty", "missing for --controller open-loop", "give --duty D with 0 <= D <= 1")
    if a.isr_timing != "none" and a.impl != "firmware":
        raise ArgumentError("--isr-timing", "applies to the firmware only", "add --impl firmware")
    factories = {}
    if "mpc-identified" in controllers:
        from pinn.online import factory
        factories["mpc-identified"] = factory
    if "mpc-monitored" in controllers:
        from pinn.health import factory as monitored
        factories["mpc-monitored"] = monitored
    sample = None
    if a.sample is not None:
        if a.impl == "firmware":
            raise ArgumentError("--sample", "runs the SIL as `pecgen sweep` does (not --impl firmware)",
                                "drop --impl firmware, or --sample")
        plan = _plan(spec, a)
        if a.sample >= len(plan):
            raise ArgumentError("--sample", f"{a.sample} is outside the plan's 0..{len(plan) - 1} ({plan.n_corners} "
                                "corners, then the drawn boards)", "give a sample the sweep lists (its 'sample' column)")
        sample = (plan, a.sample)
    else:
        given = [flag for flag, on in (("--sampler", a.sampler != "sobol"), ("--samples", a.samples is not None),
                                       ("--seed", a.seed is not None), ("--no-corners", a.no_corners)) if on]
        if given:
            raise ArgumentError(given[0], "applies with --sample only (a board of a sweep)", "add --sample K, or drop it")
    res = simulate(spec, a.scenario, controllers, impl=a.impl, duty=a.duty, plot=plot, isr_timing=a.isr_timing,
                   factories=factories, sample=sample)

    def show(r):
        for m in r["runs"]:
            st = "not settled" if not m["settled"] else f"{m['settling_time_s'] * 1e6:.1f} us"
            print(f"{r['scenario']} / {m['controller']}: settling {st} (band +-{m['settling_band_v'] * 1e3:.0f} mV), "
                  f"peak {m['peak_deviation_v'] * 1e3:.2f} mV, IAE {m['iae_v_s'] * 1e6:.3f} uV s, "
                  f"ripple {m['ripple_pp_v'] * 1e3:.1f} mV pp, error {m['steady_state_error_v'] * 1e3:.2f} mV, "
                  f"{m['periods_per_s']:.0f} periods/s")
            if "health" in m:
                h, last = m["health"], m["health"]["last"]
                est = (f"last C/C_0 {last['C_ratio']:.3f} +- {last['C_sigma']:.3f}, ESR/ESR_0 {last['ESR_ratio']:.3f} "
                       f"+- {last['ESR_sigma']:.3f}") if last else "no window closed"
                flags = [k for k in ("C_low", "ESR_high") if h[k]]
                print(f"  capacitor health: {h['windows']} windows, {est}; flags: {', '.join(flags) or 'none'}")
            ident = m.get("cpu2", {}).get("identifier")
            if ident:
                last = (f"last L {ident['last_L_H'] * 1e6:.3f} uH +- {100 * ident['last_sigma_L']:.2f} %"
                        if ident["windows"] else "no window closed")
                step = f"the step's L {ident['step_L_H'] * 1e6:.3f} uH" if ident["step_L_H"] else "not handed over"
                print(f"  CPU2's identifier: {ident['windows']} windows, {ident['handed_over']} handed to the step, "
                      f"{last}; {step}")
        if "plot" in r:
            print(f"plot: {r['plot']}")
    _emit(res, a.json, show)
    return 0


def _plan(spec, a):
    """The sweep's numbering of its boards (sim.tolerance.Plan), from --samples, --seed, --sampler."""
    from sim.tolerance import Plan
    n = a.samples if a.samples is not None else SWEEP_SAMPLES
    return Plan(spec.tolerances, n=n, seed=a.seed or 0, sampler=a.sampler, with_corners=not a.no_corners)


SWEEP_SAMPLES = 256


def cmd_sweep(a) -> int:
    """Every board the spec's tolerances allow, with the nominal spec's controller, on Dask."""
    spec = _spec(a.spec)
    from sim.sweep import SWEEP_CONTROLLERS, SweepSetup, default_scenarios, describe, run_sweep
    scenarios = list(dict.fromkeys(a.scenarios.split(","))) if a.scenarios else default_scenarios(spec)
    for name in scenarios:
        spec.scenario(name)
    controllers = list(dict.fromkeys(a.controller.split(",")))
    for c in controllers:
        if c not in SWEEP_CONTROLLERS:
            raise ArgumentError("--controller", f"{c!r} is not a controller a sweep runs",
                                f"use one of {', '.join(SWEEP_CONTROLLERS)}")
    if a.scheduler and a.workers:
        raise ArgumentError("--workers", "sizes the local cluster; a --scheduler brings its own workers",
                            "drop --workers (start as many `dask worker`s as you want), or --scheduler")
    outdir = out_dir(a.output) or Path("build") / spec.name / "sweep"
    setup = SweepSetup(spec, _plan(spec, a), tuple(scenarios), tuple(controllers), spec_path=a.spec)
    res = run_sweep(setup, outdir, scheduler=a.scheduler, workers=a.workers, progress=not (a.no_progress or a.json))
    _emit(res, a.json, lambda r: print(describe(r)))
    return 0


def cmd_explore(a) -> int:
    """A design-space sweep: each point built, audited and simulated (sim/explore.py)."""
    spec = _spec(a.spec)
    from sim.explore import describe, explore, parse_vary
    from sim.sweep import default_scenarios
    if not a.vary:
        raise ArgumentError("--vary", "missing", "give at least one --vary PARAM=LO:HI[:N], e.g. --vary f_s=200kHz:600kHz:3")
    axes = [parse_vary(v) for v in a.vary]
    scenarios = list(dict.fromkeys(a.scenarios.split(","))) if a.scenarios else default_scenarios(spec)
    for name in scenarios:
        spec.scenario(name)
    if a.scheduler and a.workers:
        raise ArgumentError("--workers", "sizes the local cluster; a --scheduler brings its own workers",
                            "drop --workers, or --scheduler")
    outdir = out_dir(a.output) or Path("build") / spec.name / "explore"
    res = explore(Path(a.spec), axes, scenarios, outdir, scheduler=a.scheduler, workers=a.workers,
                  progress=not (a.no_progress or a.json))
    _emit(res, a.json, lambda r: print(describe(r)))
    return 0


def cmd_netlist(a) -> int:
    from sim.netlist import netlist
    spec = _spec(a.spec)
    out = out_file(a.output)
    text = netlist(spec, a.duty, a.load_ohm if a.load_ohm is not None else spec.converter.R_load, periods=a.periods)
    if out is not None:
        out.write_text(text)
        _emit({"netlist": str(out)}, a.json, lambda r: print(f"wrote {r['netlist']}"))
    elif a.json:
        _emit({"netlist_text": text}, True, print)
    else:
        print(text, end="")
    return 0


def cmd_train(a) -> int:
    from codegen.emit.staging import staged_folder
    spec = _spec(a.spec)
    final = out_dir(a.output) or spec.pinn.model_path.parent
    if a.identifier:
        return _train_identifier(a, spec, final)
    if (final / spec.pinn.model).exists() and not a.force:
        raise ArgumentError("--force", f"{final / spec.pinn.model} exists and would be replaced",
                            "pass --force to retrain over it, or -o another folder")
    from pinn.train import train
    with staged_folder(final) as stage:                       # the model, its figures and plots, all or none
        res = train(spec, samples=a.samples, max_epochs=a.epochs, out=stage, progress=not a.no_progress,
                    final_dir=final)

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


def _train_identifier(a, spec, final: Path) -> int:
    """`pecgen train --identifier`: the windowed identifier (pinn/identifier.py), its ONNX and
    figures beside the spec (or in -o), all or none."""
    from codegen.emit.staging import staged_folder
    from pinn import identifier as ID
    cfg = ID.IdentifierConfig.of(spec, windows=a.samples, epochs=a.epochs)
    name = spec.pinn.identifier.model
    if (final / name).exists() and not a.force:
        raise ArgumentError("--force", f"{final / name} exists and would be replaced",
                            "pass --force to retrain over it, or -o another folder")
    ident = ID.train(spec, cfg, progress=not a.no_progress)
    with staged_folder(final) as stage:
        err = ID.export(spec, ident, stage / name)
        res = {"onnx": str(final / name), "onnx_max_abs_error_vs_torch": err, "seconds": ident.seconds,
               "windows": cfg.batches * cfg.per_batch, "epochs": cfg.epochs, "physics": cfg.physics, "val": ident.val}
        (stage / name).with_suffix(".json").write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")

    def show(r):
        print(f"identifier: {r['windows']} windows ({r['physics']} physics), {r['epochs']} epochs; "
              f"data {r['seconds']['data']} s, training {r['seconds']['training']} s")
        print("  held-out RMS error: " + ", ".join(f"{k} {r['val']['rms_pct'][k]:.3g} %" for k in ID.PARAMS))
        print("  median sigma:       " + ", ".join(f"{k} {r['val']['median_sigma_pct'][k]:.3g} %" for k in ID.PARAMS))
        print(f"  ONNX: {r['onnx']} (max |onnxruntime - torch| = {r['onnx_max_abs_error_vs_torch']:.2g})")
    _emit(res, a.json, show)
    return 0


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="pecgen", description="Compile a boost converter's FCS-MPC spec into "
                                "verified fixed-point C for the TI C2000 (C28x).")
    p.add_argument("--version", action="version", version=f"pecgen {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def add(name, fn, help_):
        """A command on one spec, with --json."""
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("spec", help="spec YAML, e.g. spec/pmlkboostevm.yaml")
        sp.add_argument("--json", action="store_true", help="print JSON (for CI pipelines)")
        sp.set_defaults(fn=fn)
        return sp

    _add_targets_and_new(sub)
    _add_code_commands(add)
    _add_simulation_commands(add)
    _add_analysis_commands(add)
    return p


def _add_targets_and_new(sub) -> None:
    """The two commands that take no spec: the target registry and a new spec."""
    tg = sub.add_parser("targets", help="list the targets: chip, clocks, number formats, firmware, cost model",
                        description="list the targets a spec (target: name:) or the audit (--target) can name")
    tg.add_argument("--json", action="store_true", help="print JSON (for CI pipelines)")
    tg.set_defaults(fn=cmd_targets)
    nw = sub.add_parser("new", help="write a complete starting spec from V_in, V_o, power and switching frequency",
                        description="write a complete starting spec from V_in, V_o, power and switching frequency "
                                    "(L, C, envelope, duty set, loop gains, ratings and scenarios derived; "
                                    "comments say how)")
    nw.add_argument("--vin", required=True, help="input voltage, e.g. 5V")
    nw.add_argument("--vout", required=True, help="output voltage, e.g. 12V")
    nw.add_argument("--power", required=True, help="rated output power, e.g. 10W")
    nw.add_argument("--fsw", required=True, help="switching frequency, e.g. 100kHz: the sampling frequency too up to "
                    "the target's single-rate limit (c28x: 70 kHz); above it the step decides once in "
                    "sampling.pwm_periods switching periods, at the target's control-rate limit at most (c28x: 50 kHz)")
    nw.add_argument("--pwm-periods", type=int, metavar="K",
                    help="switching periods per decision (default: 1 up to the single-rate limit, else fsw over the "
                         "control-rate limit, rounded up)")
    nw.add_argument("--target", default=targets.DEFAULT, metavar="NAME",
                    help="the target the design is for, and its rate limits: "
                         + "; ".join(f"{t.name} (one decision per period up to {t.design_rates[0] / 1e3:g} kHz, "
                                     f"{t.design_rates[1] / 1e3:g} kHz at most above)"
                                     for t in targets.REGISTRY.values() if t.design_rates))
    nw.add_argument("--name", help="spec name, a C identifier (default: the output file's stem)")
    nw.add_argument("-o", "--output", help="spec file to write (default: stdout)")
    nw.add_argument("--force", action="store_true", help="replace an existing file")
    nw.add_argument("--json", action="store_true", help="machine-readable output")
    nw.set_defaults(fn=cmd_new)


def _add_code_commands(add) -> None:
    """check, generate, verify, vectors: the C and its proof."""
    add("check", cmd_check, "validate the spec, run the design rules (exit 2 on an error), print derived figures")
    g = add("generate", cmd_generate, "write the fixed-point C (default generated/<spec name>/)")
    g.add_argument("-o", "--output", help="output folder")
    g.add_argument("--dump-ir", nargs="?", const="-", metavar="PATH",
                   help="the IR, every node with its interval, Q format and error bound: to PATH, beside the "
                        "C, or to stdout (no PATH, or -) instead of the C, writing nothing")
    v = add("verify", cmd_verify, "generated C (gcc, ctypes) vs bit-exact emulator vs CasADi float reference")
    v.add_argument("--vectors", type=vector_count, default=100_000, help="number of random vectors (default 100000)")
    v.add_argument("--seed", type=int, default=0)
    t = add("vectors", cmd_vectors, "write test vectors as CSV (SI units) and as a C header for an on-target self-test")
    t.add_argument("-n", type=vector_count, default=100, help="number of vectors (default 100)")
    t.add_argument("-o", "--output", required=True, help="CSV path; the header goes beside it as .h")
    t.add_argument("--seed", type=int, default=0)


def _add_simulation_commands(add) -> None:
    """simulate, netlist, train: the converter in the loop, in SPICE, and the PINN."""
    sm = add("simulate", cmd_simulate, "closed loop against the switching-level plant (sim/): metrics, plot")
    sm.add_argument("--scenario", help="scenario name from the spec (see --list)")
    sm.add_argument("--controller", default="mpc",
                    help="mpc (generated C in the loop, its parameters as the firmware moves them: the identifier's "
                         "L where CPU2 hands it over, else the PINN's), mpc-nominal, mpc-identified (its coefficients from the "
                         "windowed identifier: pecgen train --identifier), mpc-monitored (mpc-nominal with the "
                         "capacitor-health monitor: C/C_0, ESR/ESR_0 and flags, spec section health), pi, open-loop; "
                         "several: mpc,pi")
    sm.add_argument("--impl", choices=["c", "reference", "firmware"], default="c",
                    help="MPC implementation: the generated C (SIL), the CasADi float reference, or the generated "
                         "F28379D firmware (its ISR, board set-up and CPU2 task) built against a driverlib fake")
    sm.add_argument("--isr-timing", choices=["none", "audit"], default="none",
                    help="with --impl firmware: 'audit' runs the ISR as long as `pecgen audit` says it takes, so an "
                         "ISR longer than the period misses samples and applies its decision late, as on the chip; "
                         "'none' (default): the ISR takes no time")
    sm.add_argument("--duty", type=duty, help="duty in [0, 1] for --controller open-loop")
    sm.add_argument("--plot", help="write a PNG of v_o, i_L, duty and the switch node")
    sm.add_argument("--list", action="store_true", help="list the spec's scenarios")
    sm.add_argument("--sample", type=sample_index, metavar="K",
                    help="run on board K of `pecgen sweep`'s plan (its seed: --seed; an LHS plan: --sampler lhs "
                         "--samples N), judged as the sweep judges it")
    _plan_options(sm)
    sw = add("sweep", cmd_sweep, "tolerance sweep on Dask: the nominal spec's generated controller on every board the "
                                 "spec's tolerances allow (corners + Sobol points); yield, failures, sensitivities, "
                                 "Parquet table and plots")
    _plan_options(sw, samples_help=f"drawn boards after the corners (default {SWEEP_SAMPLES})")
    sw.add_argument("--scenarios", help="scenarios to run on each board, comma-separated (default: the spec's load "
                                        "steps that must regulate)")
    sw.add_argument("--controller", default="mpc", help="mpc (as it ships), mpc-nominal, pi; several: mpc,pi")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="a running `dask scheduler` (tcp://HOST:8786); default: "
                                                           "a local cluster")
    sw.add_argument("--workers", type=worker_count, help="local worker processes (default: one per core)")
    sw.add_argument("-o", "--output", help="results folder (default build/<spec name>/sweep); a rerun resumes it")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    ex = add("explore", cmd_explore, "design-space sweep on Dask: each point of --vary's grid checked, compiled, "
                                     "audited on its target and simulated (mpc-nominal); the Pareto front of ripple, "
                                     "IAE, cycles and memory, with a plot")
    ex.add_argument("--vary", action="append", metavar="PARAM=LO:HI[:N]",
                    help="a spec field (dotted path, or f_s, M, L, C, w_v, w_i, lambda_u, target) over N linear "
                         "points (default 3), or PARAM=a,b,c; repeat for a grid")
    ex.add_argument("--scenarios", help="scenarios per point, comma-separated (default: the load steps that must "
                                        "regulate)")
    ex.add_argument("--scheduler", metavar="ADDRESS", help="a running `dask scheduler`; default: a local cluster")
    ex.add_argument("--workers", type=worker_count, help="local worker processes (default: one per core)")
    ex.add_argument("-o", "--output", help="results folder (default build/<spec name>/explore); a rerun resumes it")
    ex.add_argument("--no-progress", action="store_true", help="no progress bar")
    nl = add("netlist", cmd_netlist, "write a SPICE netlist of the converter (open loop, fixed duty) for ngspice")
    nl.add_argument("--duty", type=duty, default=0.5, help="duty in [0, 1] (default 0.5)")
    nl.add_argument("--load-ohm", type=ohms, help="resistive load > 0 (default: the spec's R_load)")
    nl.add_argument("--periods", type=count, default=400, help="periods to simulate (default 400)")
    nl.add_argument("-o", "--output", help="netlist path (default: stdout)")
    tr = add("train", cmd_train, "train the PINN on sim/ data (PyTorch), export ONNX, plot the losses and estimates")
    tr.add_argument("--samples", type=count, help="number of samples (default: the spec's pinn.samples)")
    tr.add_argument("--epochs", type=count, help="maximum epochs (default: the spec's pinn.max_epochs)")
    tr.add_argument("-o", "--output", help="folder for the ONNX model and plots (default: beside the spec)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.add_argument("--force", action="store_true", help="replace an existing model (it is not overwritten otherwise)")
    tr.add_argument("--identifier", action="store_true",
                    help="train the windowed identifier (pinn.identifier: four samples per period) instead of the "
                         "PINN; --samples then counts windows")


def _plan_options(sp, samples_help: str = "the plan's drawn boards (needed for --sampler lhs)") -> None:
    sp.add_argument("--samples", type=count, help=samples_help)
    sp.add_argument("--seed", type=int, default=None, help="the sampler's seed (default 0)")
    sp.add_argument("--sampler", choices=["sobol", "lhs"], default="sobol",
                    help="scrambled Sobol points (default: sample K is the same board whatever N) or a Latin hypercube")
    sp.add_argument("--no-corners", action="store_true", help="the drawn boards only (no tolerance corners first)")


def _add_analysis_commands(add) -> None:
    """audit, identifiability, build."""
    au = add("audit", cmd_audit, "static timing and memory audit of the generated functions on the target "
                                 "(cycles per function against its period, CPU load per core, code/data/stack)")
    au.add_argument("--target", default=None, metavar="NAME",
                    help="the target whose cost model prices the code (default: the spec's target.name): "
                         + "; ".join(f"{t.name} ({t.summary})" for t in targets.REGISTRY.values())
                         + " (`pecgen targets` lists them); a target that computes in another number format "
                           "gets the spec compiled in it first (c28x_fpu and cla: float32)")
    au.add_argument("--fail-over-budget", action="store_true", help="exit 1 when anything does not fit (for CI gates)")
    idf = add("identifiability", cmd_identifiability,
              "Cramer-Rao lower bound on L, C, R, R_L, R_C from the ADC's samples, per excitation (steady state, "
              "a load step, the MPC's dither), samples per period (1 or 4) and window length")
    idf.add_argument("--windows", type=windows, default=(16, 64, 256, 1024, 4096),
                     help="window lengths in periods (default 16,64,256,1024,4096)")
    idf.add_argument("--plot", help="write a PNG of the CRLB against the window length")
    b = add("build", cmd_build, "the main job: check, generate, verify, simulate every scenario (MPC and PI); "
                                "report in build/<spec name>/")
    b.add_argument("--vectors", type=vector_count, default=100_000, help="verification vectors (default 100000)")
    b.add_argument("-o", "--output", help="build folder (default build/<spec name>)")
    b.add_argument("--generated", help="where the generated C goes (default generated/<spec name>/)")
    b.add_argument("--no-simulate", action="store_true",
                   help="skip the closed-loop runs (the verdict is then FAIL: closed_loop not run)")


def _fail(exc: Exception, as_json: bool) -> int:
    """One line on stderr (or one JSON object on stdout with --json), exit 2."""
    field = getattr(exc, "field", None)
    problem = getattr(exc, "problem", None) or str(exc).split("; fix:")[0]
    fix = getattr(exc, "fix", None) or (str(exc).split("; fix: ", 1)[1] if "; fix: " in str(exc) else None)
    if as_json:
        print(json.dumps({"error": problem.splitlines()[0], "field": field, "fix": fix}, sort_keys=True))
    else:
        print(f"pecgen: error: {exc}".splitlines()[0], file=sys.stderr)
    return 2


def _interrupted(exc: BaseException) -> bool:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


_sigint = {"seen": False}       # set by the SIGINT handler of this run of main()


def _on_sigint(signum, frame):
    """Python's own Ctrl-C behaviour (KeyboardInterrupt), and a record that it happened: a C
    extension may turn the interrupt into another exception without chaining it (CasADi
    raises SystemError; a SWIG overload check fails with a type error)."""
    _sigint["seen"] = True
    raise KeyboardInterrupt


def _redeliver() -> None:
    import _thread
    import time
    time.sleep(0.01)                    # the main thread has left the hook by then
    _thread.interrupt_main()


def _on_unraisable(hook_args) -> None:
    """A Ctrl-C that lands in a callback Python cannot raise from (a weakref callback of the
    import machinery, a __del__) is printed as "Exception ignored in ...", with a traceback,
    and then lost. Deliver it again, from a helper thread, once the callback has returned (a
    signal made pending here would run its handler inside this hook; so would one that
    arrives while the hook waits for a thread to start, as threading's do). Lost again, it
    comes back here and is sent again. Any other such error is Python's to print."""
    if issubclass(hook_args.exc_type, KeyboardInterrupt):
        import _thread
        _thread.start_new_thread(_redeliver, ())
        return
    sys.__unraisablehook__(hook_args)


VALUE_OPTIONS = ("--vin", "--vout", "--power", "--fsw")     # pecgen new's quantities: a value may start with '-'


def _join_signed_values(argv: list[str]) -> list[str]:
    """``--power -150W`` as ``--power=-150W``: argparse takes a value that starts with '-' and
    is not a plain number for an option, and would say "expected one argument" instead of
    why the value is refused."""
    out, k = [], 0
    while k < len(argv):
        if argv[k] in VALUE_OPTIONS and k + 1 < len(argv) and re.match(r"-[.\d]", argv[k + 1]):
            out.append(f"{argv[k]}={argv[k + 1]}")
            k += 2
        else:
            out.append(argv[k])
            k += 1
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _join_signed_values(sys.argv[1:] if argv is None else list(argv))
    as_json = "--json" in argv
    _sigint["seen"] = False
    previous_hook = sys.unraisablehook
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_sigint)
        sys.unraisablehook = _on_unraisable
    try:
        args = parser().parse_args(argv)
        return args.fn(args)
    except KeyboardInterrupt:
        print("pecgen: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:             # e.g. `pecgen verify ... | head`
        sys.stderr.close()
        return 0
    except Exception as exc:
        if _sigint["seen"] or _interrupted(exc):    # Ctrl-C inside a C extension, surfacing as another exception
            print("pecgen: interrupted", file=sys.stderr)
            return 130
        if isinstance(exc, PecgenError):
            return _fail(exc, as_json)
        if isinstance(exc, OSError):    # a path the checks could not foresee (a full disk, a race)
            where = exc.filename or "output"
            return _fail(SpecError(str(where), exc.strerror or type(exc).__name__,
                                   "check the path and its permissions"), as_json)
        raise
    finally:
        sys.unraisablehook = previous_hook

def entry() -> None:
    """The console command: ``main()``, and after an interrupt an exit without interpreter
    finalization. A Ctrl-C that lands inside a C extension can leave a native thread that
    aborts the process while Python finalizes (SIGABRT, "PyThreadState_Get ... finalizing"),
    instead of the exit 130 the user was told. By then every output is closed or rolled back
    (the staged folders unwound with the interrupt); the exit handlers still run."""
    rc = main()
    if rc == 130:
        import atexit
        atexit._run_exitfuncs()            # temporary folders and the like, as a normal exit does
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(rc)


if __name__ == "__main__":
    entry()
