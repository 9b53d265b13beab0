"""``pecgen build``: the main job, and its report (Markdown)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from codegen.check.verify import verify
from codegen.core.figures import derived_figures
from codegen.core.ir import LEAF_OPS, dump
from codegen.design import rules
from codegen.emit.staging import staged_folder
from codegen.errors import PecgenError
from codegen.pipeline import compile_spec, default_outdir, identifier_runs, write_files
from codegen.spec.schema import Spec
from codegen.targets.backends import firmware_of, generated_files
from codegen.timing.audit import audit
from sim.metrics import acceptance
from sim.simulate import simulate
from sim.tuning import pi_margins, tune_pi


def q_table(graph) -> list[str]:
    """Each named value once (a candidate binding per switch state: ``J_u0``, ``J_u1``). An error
    bound wider than its value's interval proves nothing useful and is marked so."""
    rows = ["Raw measurements (`i_L`, `v_C`, `v_in`) have intervals wider than the envelope: the step "
            "accepts any sample its Q format holds and saturates it to the envelope first (`i_L_k`, ...), so "
            "a sensor fault cannot overflow what follows.", "",
            "| value | interval | Q | proven error bound |", "|---|---|---|---|"]
    seen = set()
    for n in graph.nodes:
        if (n.name and n.op not in LEAF_OPS or n.op in ("input", "state", "param", "loopvar")) and n.name not in seen:
            seen.add(n.name)
            width = n.interval[1] - n.interval[0]
            bound = f"{n.err:.3g}" if n.err <= max(width, abs(n.interval[1])) else f"{n.err:.3g} (uninformative)"
            rows.append(f"| `{n.name}` | [{n.interval[0]:.6g}, {n.interval[1]:.6g}] | {graph.number_format.note(n.q)} "
                        f"| {bound} |")
    return rows


def build(spec: Spec, vectors: int = 100_000, outdir: Path | None = None, simulate: bool = True,
          gen_dir: Path | None = None) -> dict:
    """The main job: check, generate, verify, audit, simulate; writes build/<spec>/report.md,
    all or nothing (an interrupted build leaves the previous report as it was). The C goes
    to ``gen_dir`` (default generated/<spec name>/)."""
    out = outdir or Path("build") / spec.name
    figs = derived_figures(spec)
    comp = compile_spec(spec)              # a spec or model error stops here, before anything is written
    with staged_folder(out) as stage:
        res = _build_into(spec, comp, figs, stage, vectors, simulate, gen_dir or default_outdir(spec))
    res["report"] = str(out / "report.md")
    return res


def _build_into(spec: Spec, comp, figs: dict, out: Path, vectors: int, simulate: bool, gen_dir: Path) -> dict:
    files, no_firmware = generated_files(comp)
    gen = write_files(files, gen_dir)
    (out / f"{spec.name}.ir.txt").write_text(dump(comp.graph))
    ver = verify(comp, n=vectors)
    (out / "verify.json").write_text(json.dumps(ver, indent=2, sort_keys=True))
    lines = [
        f"# pecgen build report: `{spec.name}`", "",
        f"{spec.description}", "",
        f"Spec sha256 `{spec.source_sha256[:16]}`; generated files: " + ", ".join(f"`{p}`" for p in gen), "",
        "## Derived figures", "", "| figure | value |", "|---|---|",
    ]
    lines += [f"| {k} | {v} |" for k, v in figs.items()]
    findings = rules.check(spec)
    lines += ["", "## Design rules", ""] + ([f"- {f.line()}" for f in findings] or ["All pass."])
    fmt_title = "Q formats" if comp.graph.number_format.hosts_estimators else "float32 round-off (docs/float32.md)"
    lines += ["", f"## {fmt_title} (range analysis over the envelope)", ""] + q_table(comp.graph)
    lines += ["", f"Full IR with every node: `{spec.name}.ir.txt`.", "",
              "## Verification", "",
              f"- vectors: {ver['vectors']} (seed {ver['seed']})",
              f"- generated C vs bit-exact emulator: **{ver['mismatch_vs_emulator']}** mismatching vectors",
              f"- generated C vs CasADi float reference: **{ver['mismatch_vs_float']}** decision mismatches, "
              f"{ver['near_ties_vs_float']} near-ties ({100 * ver['near_tie_fraction']:.3f} %, limit 0.1 %)",
              f"- violations of the proven error bound: {ver['bound_violations']}",
              *([f"- structured solver vs enumerating all 2M candidates (float): "
                 f"**{ver['vs_enumeration']['mismatch']}** decision mismatches, {ver['vs_enumeration']['near_ties']} "
                 f"near-ties within 0.1 % of the best cost"] if ver.get("solver") == "structured" else []),
              "", "| quantity | max abs error vs float | static bound | largest running bound |", "|---|---|---|---|"]
    for k, v in ver["max_abs_error"].items():
        sb = ver["error_bound_static"].get(k)
        rb = ver["error_bound_running_max"].get(k)
        lines.append(f"| {k} | {v:.3g} | {'' if sb is None else f'{sb:.3g}'} | {'' if rb is None else f'{rb:.3g}'} |")
    aud = audit(comp)
    (out / "audit.json").write_text(json.dumps(aud, indent=2, sort_keys=True))
    lines += ["", "## Timing and memory audit (TMS320F28379D, static)", ""] + audit_lines(aud)
    if not comp.graph.number_format.hosts_estimators and spec.pinn is not None and spec.pinn.enabled:
        lines += ["", "## Estimators", "", "The step is float32 (target " + spec.target.name + "): the PINN, the "
                  "identifier and the health monitor are not compiled for it yet (docs/float32.md); the step runs "
                  "on its nominal parameters."]
    elif spec.pinn is not None and spec.pinn.enabled:
        lines += pinn_section(spec, out)
        lines += identifiability_section(spec, out)
        if simulate:
            lines += identifier_section(spec, comp, out)
    if simulate and comp.graph.number_format.hosts_estimators:
        lines += health_section(spec, comp, out)
    sim_results = {}
    if simulate and spec.scenarios:
        sim_lines, sim_results = simulation_section(spec, out)
        lines += sim_lines
    fw_ok = None
    if simulate and spec.scenarios:
        fw_lines, fw_ok = firmware_section(comp, no_firmware)
        lines += fw_lines
    checks = {"verification": bool(ver["passed"]), "timing_audit": bool(aud["fits"])}
    why = {"verification": ver["vs_enumeration"].get("fix")
           or "; ".join(ver["failed_because"]) + " (## Verification)",
           "timing_audit": _over_budget(aud)}
    if fw_ok is not None:
        checks["firmware_in_loop"] = fw_ok
        why["firmware_in_loop"] = ("the firmware's decisions differ from the SIL's, an ISR went missing, the boot "
                                   "self-test failed, or CPU2's health monitor differs from the SIL's (## Firmware in the loop)")
    if sim_results:
        accept_lines, failing_scenarios = acceptance_section(spec, sim_results)
        lines += accept_lines
        checks["closed_loop"] = not failing_scenarios
        why["closed_loop"] = "missed their acceptance: " + ", ".join(failing_scenarios)
    else:       # a PASS says the C regulates this converter: without a closed-loop run nothing shows it
        checks["closed_loop"] = False
        why["closed_loop"] = ("not run (--no-simulate)" if not simulate else
                              "the spec has no scenarios, so no run shows that this C regulates the converter; "
                              "fix: add scenarios (pecgen new writes a set)")
    passed = all(checks.values())
    failing = [k for k, ok in checks.items() if not ok]
    reasons = {k: why[k] for k in failing}
    lines += ["", "## Verdict", "", "| check | result |", "|---|---|"]
    lines += [f"| {k} | {'pass' if ok else 'FAIL: ' + why[k]} |" for k, ok in checks.items()]
    lines += ["", f"**{'PASS' if passed else 'FAIL: ' + ', '.join(failing)}**", ""]
    report = out / "report.md"
    report.write_text("\n".join(lines))
    return {"report": str(report), "passed": passed, "checks": checks, "failing": failing, "reasons": reasons,
            "verify": ver, "audit": aud, "figures": figs, "simulation": sim_results}


def _over_budget(aud: dict) -> str:
    """The functions the audit finds over their budget, as 'name cycles / budget'; a function
    whose budget the ISR's own work has used up says so (a negative budget means nothing)."""
    def why(k: str, v: dict) -> str:
        if v["budget_cycles"] > 0:
            return f"{k} {v['cycles']:,.0f} / {v['budget_cycles']:,.0f} cycles"
        isr = next((f for f in aud["functions"].values() if "overhead_cycles" in f), None)
        left = (f": the ISR's own {isr['overhead_cycles']:,.0f} cycles leave no time for it in its "
                f"{isr['budget_cycles']:,.0f}") if isr is not None else ": no time is left for it"
        return f"{k} {v['cycles']:,.0f} cycles{left}"
    over = [why(k, v) for k, v in aud["functions"].items() if v["cycles"] > v["budget_cycles"]]
    return "over budget: " + ", ".join(over) if over else "memory does not fit (## Timing and memory audit)"


def audit_lines(a: dict, markdown: bool = True) -> list[str]:
    """The audit as a table (Markdown for the report, plain for the terminal)."""
    fn = a["functions"]
    head = (f"target {a['target']} ({a['chip']}, {a['clock_hz'] / 1e6:g} MHz): period {a['period_cycles']} cycles, "
            f"ADC sampling + conversion {a['adc_latency_cycles']:g}, ISR budget {a['isr_budget_cycles']:g} cycles")
    rows = [(k, f"{v['cycles']:,.0f}", f"{v['budget_cycles']:,.0f}", f"{v['rate_hz'] / 1e3:.3g} kHz", v["core"],
             "yes" if v["fits"] else (f"NO ({v['cycles'] / v['budget_cycles']:.1f}x)" if v["budget_cycles"] > 0
                                      else "NO (no budget left)")) for k, v in fn.items()]
    loads = ", ".join(f"{k} {100 * v:.1f} %" for k, v in a["cpu_load_fraction"].items())
    mem = a["memory"]

    def where(m) -> str:
        if m["capacity_words"] is None:
            return "(no RAM block in this target's model)"
        return f"in {m['block']} ({m['capacity_words']:,} words): {'fits' if m['fits'] else 'DOES NOT FIT'}"
    unit = next(v["core"] for k, v in fn.items() if k.endswith("_step"))      # CPU1, or the CLA
    tail = [f"CPU load: {loads}",
            f"{unit}: code {a['code_words']:,.0f} words {where(mem['code'])}; data {a['data_words']:,} + stack "
            f"{a['stack_words']:,} words {where(mem['data'])}"]
    for key, way in (("msg_to_task", "CPU1 to the task"), ("msg_from_task", "the task to CPU1")):
        if key in mem:
            tail += [f"message RAM, {way}: {mem[key]['words']:,.0f} words {where(mem[key])}"]
    if "pinn_code" in mem:
        tail += [f"CPU2 (slow tasks): code {mem['pinn_code']['words']:,.0f} words {where(mem['pinn_code'])}; data "
                 f"{mem['pinn_data']['words']:,} words {where(mem['pinn_data'])}"]
    if "ident_code" in mem:
        tail += [f"CPU2 (the identifier): code {mem['ident_code']['words']:,.0f} words {where(mem['ident_code'])}"]
    tail += [f"audit: {'FITS' if a['fits'] else 'DOES NOT FIT'}"]
    step = next(v for k, v in fn.items() if k.endswith("_step"))
    top = step["breakdown"][:8]
    if markdown:
        out = [head, "", "| function | cycles (worst path) | budget | rate | core | fits |", "|---|---|---|---|---|---|"]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        out += [""] + [f"- {t}" for t in tail]
        out += ["", "Where the step's cycles go:", "", "| operation class | count | cycles | basis |", "|---|---|---|---|"]
        out += [f"| {r['class']} | {r['count']:g} | {r['cycles']:,.0f} | {r['basis']} |" for r in step["breakdown"]]
        out += ["", "By stage of the step (DESIGN §3; 'candidates (once per u)': their terms that do not depend on d):",
                "", "| stage | cycles | share |", "|---|---|---|"]
        out += [f"| {r['stage']} | {r['cycles']:,.0f} | {100 * r['cycles'] / step['cycles']:.0f} % |"
                for r in step.get("stages", [])]
        out += ["", "`sourced`: a figure TI documents (IQmath cycle table, datasheet); `modelled`: composed from "
                "SPRU430's per-instruction cycles. No cycle-accurate C28x simulator exists: the figures are estimates; "
                "the composition is checked against simavr with the AVR cost model (`bench/bench_audit.py`). "
                "Full figures: `audit.json`."]
        return out
    out = [head] + [f"  {r[0]:<32} {r[1]:>9} cycles / {r[2]:>8}  {r[3]:>9} {r[4]}  fits: {r[5]}" for r in rows]
    out += [f"  {t}" for t in tail]
    out += ["  step, where the cycles go: " + ", ".join(f"{r['class']} {r['cycles']:,.0f}" for r in top)]
    if step.get("stages"):
        out += ["  step, by stage: " + ", ".join(f"{r['stage']} {r['cycles']:,.0f}" for r in step["stages"])]
    return out


PAPER_SCENARIOS = ("step_cc_1a_to_0a2", "step_cc_0a2_to_1a", "step_cr_200_to_500")


def firmware_section(comp, no_firmware: str | None) -> tuple[list[str], bool | None]:
    """The generated firmware (ISR, board set-up, CPU2 task) built for the host against the
    driverlib fake, every scenario in the loop, compared period by period with the SIL."""
    lines = ["", "## Firmware in the loop (generated/<spec>/firmware, host build against the driverlib fake)", ""]
    if no_firmware is not None:
        return lines + [f"Not generated: {no_firmware}"], None
    from sim.firmware import compare_with_sil
    rows = compare_with_sil(comp)
    lines += [f"Boot self-test: {rows[0]['selftest_failures']} failing vectors of the firmware's set.", "",
              "| scenario | periods compared | decisions differing from --impl c | first hardware trip (ms) | "
              "v_o peak firmware / SIL (V) |", "|---|---|---|---|---|"]
    for r in rows:
        trip = "" if r["hw_trip_s"] is None else f"{r['hw_trip_s'] * 1e3:.3f}"
        lines.append(f"| {r['scenario']} | {r['compared_periods']} of {r['periods']} | {r['mismatches']} | {trip} | "
                     f"{r['v_o_peak_v']:.2f} / {r['v_o_peak_sil_v']:.2f} |")
    lines += ["", "Periods after a hardware (CMPSS) trip are not compared: the SIL step has no comparator."]
    ok = all(r["mismatches"] == 0 and r["isr_missing"] == 0 and r["boot"] == 0 for r in rows)
    health_lines, health_ok = firmware_health_lines(comp)
    lines += health_lines + timed_firmware_lines(comp)
    return lines, ok and health_ok


def firmware_health_lines(comp) -> tuple[list[str], bool]:
    """On each scenario whose capacitor ages: CPU2's health monitor in the firmware against the
    SIL monitor beside the same (PINN-adapted) step, window by window, and the fake's check that
    every SOC fired at the plant's instant. (True, no lines) where the spec has no such scenario."""
    spec = comp.spec
    ageing = ageing_scenarios(spec)
    if comp.health is None or not ageing:
        return [], True
    from codegen.estimators.health import COut
    from pinn.health import firmware_twin
    from sim.firmware import FirmwareMPC
    from sim.loop import run
    keys = dict(COut._fields_)
    lines, ok = ["", "The capacitor health monitor, run by CPU2 on the periods the ISR hands it (SOC1-6 fired by ePWM2-5):", "",
                 "| scenario | windows (firmware / SIL) | equal, bit for bit | SOCs off their instant | ESR flag |",
                 "|---|---|---|---|---|"], True
    for sc in ageing:
        fw, sil = FirmwareMPC(comp), firmware_twin(comp)
        r = run(spec, sc, fw)
        run(spec, sc, sil)
        got = [{k: v for k, v in w.items() if k in keys} for w in fw.health_windows]
        same = got == sil.c_windows
        ok &= same and fw.instant_mismatches == 0
        flag = next(((w["period"] - r.n_warm) * r.T for w in fw.health_windows if w["ESR_high"]), None)
        lines.append(f"| {sc.name} | {len(got)} / {len(sil.c_windows)} | {'yes' if same else '**no**'} | "
                     f"{fw.instant_mismatches} | {'never' if flag is None else f'trips at {flag * 1e3:.2f} ms'} |")
    return lines, ok


def timed_firmware_lines(comp) -> list[str]:
    """The same firmware with the ISR running as long as the audit says (`--isr-timing
    audit`): what the chip would do with this code at this f_s. Informational: the timing
    audit is the check."""
    from codegen.timing.audit import audit
    from sim.firmware import FirmwareMPC
    from sim.loop import run
    from sim.metrics import metrics
    spec = comp.spec
    a = audit(comp)
    isr = a["functions"][f"{spec.c_prefix}_isr"]["cycles"]
    every = int(isr // a["period_cycles"]) + 1
    fw = FirmwareMPC(comp, isr_cycles=isr)
    lines = ["", f"With the ISR as long as the audit says ({isr:,.0f} cycles against a {a['period_cycles']}-cycle period: "
             f"one ISR per {every} period{'s' if every > 1 else ''}, each decision applied {every} period"
             f"{'s' if every > 1 else ''} late), `pecgen simulate --impl firmware --isr-timing audit`:", "",
             "| scenario | settled | steady-state error (mV) | v_o peak (V) | i_L peak (A) | hardware trips |",
             "|---|---|---|---|---|---|"]
    for sc in spec.scenarios:
        m = metrics(spec, run(spec, sc, fw))
        lines.append(f"| {sc.name} | {'yes' if m['settled'] else 'no'} | {m['steady_state_error_v'] * 1e3:.1f} | "
                     f"{m['v_o_peak_v']:.2f} | {m['i_L_peak_a']:.1f} | {len(fw.trips)} |")
    return lines


def simulation_section(spec: Spec, out: Path) -> tuple[list[str], dict]:
    """Closed-loop runs of every scenario, MPC (generated C) and PI overlaid; a table."""
    lines = ["", "## Closed loop (generated C in the loop vs the PI baseline)", "",
             "| scenario | controller | settling (us) | peak dev (mV) | IAE (uV s) | ripple pp (mV) | error (mV) |",
             "|---|---|---|---|---|---|---|"]
    results = {}
    pics = []
    controllers = ["mpc", "pi"]
    try:
        lines[2:2] = pi_lines(spec, tune_pi(spec))
    except PecgenError as exc:            # the baseline only: the verdict takes the MPC
        controllers = ["mpc"]
        lines[2:2] = ["", f"No PI baseline: {exc}"]
    for sc in spec.scenarios:
        png = out / f"sim_{sc.name}.png"
        res = simulate(spec, sc.name, controllers, plot=png)
        results[sc.name] = res["runs"]
        pics.append(f"![{sc.name}]({png.name})")
        for m in res["runs"]:
            ts = "not settled" if not m["settled"] else f"{m['settling_time_s'] * 1e6:.1f}"
            lines.append(f"| {sc.name} | {m['controller']} | {ts} | {m['peak_deviation_v'] * 1e3:.2f} | "
                         f"{m['iae_v_s'] * 1e6:.3f} | {m['ripple_pp_v'] * 1e3:.1f} | {m['steady_state_error_v'] * 1e3:.2f} |")
    lines += comparison_lines(spec, results)
    if spec.ratings is not None:
        lines += ratings_lines(spec, results)
    lines += [""] + pics
    return lines, results


def _ratio(a: float | None, b: float | None) -> str:
    """a / b for the comparison table; a dash where b is zero or missing (never nan)."""
    return f"{a / b:.2f}" if a is not None and b else "-"


def pi_lines(spec: Spec, t) -> list[str]:
    """The PI baseline's tuning and its loop at each load of the envelope (sim.tuning)."""
    how = ("the best PI over the envelope (baseline_pi.crossover: auto)" if spec.baseline_pi.crossover_hz is None
           else f"designed for {t.crossover_hz:g} Hz and {t.phase_margin_deg:.0f} deg at the nominal load")
    lines = ["", f"PI baseline: {how}: k_p = {t.k_p:.4g} /V, k_i = {t.k_i:.4g} /(V s); {t.operating_point}. "
             "Its loop on the period map linearised at each load:", "",
             "| R (ohm) | closed loop | crossover (Hz) | phase margin (deg) | gain margin (dB) |", "|---|---|---|---|---|"]
    for r in pi_margins(spec, t.k_p, t.k_i):
        gm = "-" if r["gain_margin_db"] == float("inf") else f"{r['gain_margin_db']:.1f}"
        lines.append(f"| {r['R_ohm']:.4g} | {'stable' if r['stable'] else '**unstable**'} | {r['crossover_hz']:.4g} | "
                     f"{r['phase_margin_deg']:.1f} | {gm} |")
    return lines + [""]


def comparison_lines(spec: Spec, results: dict) -> list[str]:
    """MPC / PI per scenario that is not a fault: IAE, ripple and settling time (a ratio below
    1: the MPC is better). The paper's three load steps first."""
    names = [n for n in PAPER_SCENARIOS if n in results]
    names += [sc.name for sc in spec.scenarios if sc.name not in names and not sc.name.startswith("fault_")]
    lines = ["", "MPC / PI (below 1: the MPC is better; the paper's load steps first; '-': the PI's figure is 0). "
             "For a steady resistive load, each one's ripple over the ripple floor of the ePWM's tick: the least that "
             "a controller holding the settling band with the ticks around it can have (sim.tuning.ripple_floor, "
             "docs/simulation.md); a controller outside the band can be below it:",
             "", "| scenario | IAE ratio | ripple ratio | settling ratio | ripple / floor: MPC, PI |", "|---|---|---|---|---|"]
    for name in names:
        if len(results[name]) < 2:
            return []                     # no PI baseline to compare with
        m, p = results[name]
        ts_m = m["settling_time_s"] if m["settled"] else None
        ts_p = p["settling_time_s"] if p["settled"] else None
        settle = "MPC not settled" if ts_m is None else ("PI not settled" if ts_p is None else _ratio(ts_m, ts_p))
        floor = _ripple_floor(spec, spec.scenario(name))
        over = "-" if floor is None else f"{_ratio(m['ripple_pp_v'], floor)}, {_ratio(p['ripple_pp_v'], floor)}"
        lines.append(f"| {name} | {_ratio(m['iae_v_s'], p['iae_v_s'])} | {_ratio(m['ripple_pp_v'], p['ripple_pp_v'])} "
                     f"| {settle} | {over} |")
    return lines


def _ripple_floor(spec: Spec, sc) -> float | None:
    """The tick's ripple floor (V) of a steady scenario on a resistive load; None elsewhere."""
    from sim.tuning import scenario_ripple_floor
    f = scenario_ripple_floor(spec, sc)
    return None if f is None else f.floor_v


def acceptance_section(spec: Spec, results: dict) -> tuple[list[str], list[str]]:
    """Each scenario's acceptance, per controller, and the scenarios the MPC (the generated C)
    fails: the verdict takes the MPC's."""
    lines = ["", "## Scenario acceptance", "",
             "'regulate': settled, steady-state error within the band, no limit cycle, within the ratings; "
             "'protect': within the ratings (a fault that does not clear). The verdict takes the MPC "
             "(the generated C); the PI is the baseline.", "",
             "| scenario | accept | mpc | pi |", "|---|---|---|---|"]
    failing = []
    for name, runs in results.items():
        cells = {}
        for m in runs:
            why = acceptance(spec, name, m)
            cells[m["controller"]] = "pass" if not why else "**fail**: " + "; ".join(why)
            if m["controller"] == "mpc" and why:
                failing.append(name)
        lines.append(f"| {name} | {spec.scenario(name).accept} | {cells.get('mpc', '')} | {cells.get('pi', '')} |")
    return lines, failing


def ratings_lines(spec: Spec, results: dict) -> list[str]:
    """Every scenario's true peaks against the ratings (MPC, generated C), and the time a
    rating held the switch off (docs/protection.md)."""
    r = spec.ratings
    retry = "never (until init)" if r.retry_after is None else f"{r.retry_after * 1e3:g} ms"
    lines = ["", "### Ratings and faults (MPC)", "",
             f"Trips: i_L >= {r.i_L_peak:g} A, v_C >= {r.v_o_max:g} V (retry after {retry}); UVLO below "
             f"{r.uvlo[0]:g} V, on again above {r.uvlo[1]:g} V; capacitor rating {r.v_C_max:g} V. Peaks are the "
             "plant's true values over the whole run.", "",
             "| scenario | i_L peak (A) | v_o peak (V) | v_C peak (V) | held off (ms) | within ratings | settled at the end |",
             "|---|---|---|---|---|---|---|"]
    for name, runs in results.items():
        m = next(x for x in runs if x["controller"] == "mpc")
        lines.append(f"| {name} | {m['i_L_peak_a']:.2f} | {m['v_o_peak_v']:.2f} | {m['v_C_peak_v']:.2f} | "
                     f"{m['held_off_s'] * 1e3:.2f} | {'yes' if m['within_ratings'] else '**no**'} | "
                     f"{'yes' if m['settled'] else 'no'} |")
    return lines


REPORT_WINDOWS = (16, 64, 256, 1024)


def identifiability_section(spec: Spec, out: Path) -> list[str]:
    """The physical limit any estimator of L, C, R, R_L, R_C has (pinn/identifiability.py):
    the CRLB table per excitation and sampling, and its plot against the window length."""
    from pinn import identifiability as I
    res = I.analyse(spec, windows=REPORT_WINDOWS)
    (out / "identifiability.json").write_text(json.dumps(res, indent=2, sort_keys=True, default=float))
    I.plot(res, out / "identifiability.png")
    N = res["windows"][-1]
    lines = ["", "## Identifiability: the Cramér-Rao bound", "",
             f"sigma / value that any unbiased estimator can reach from the ADC's samples (i_L "
             f"{1e3 * res['adc_sigma']['i_L']:.2f} mA rms, v_o {1e3 * res['adc_sigma']['v_o']:.2f} mV rms), over "
             f"{N} periods, the window's start and (load step) the load before it unknown too; in brackets the "
             f"window that reaches {100 * res['target']:g} % (* extrapolated, a stationary excitation's CRLB "
             "falling as 1/sqrt(N)). `pecgen identifiability SPEC` gives the full table.", "",
             "| excitation | samples per period | " + " | ".join(res["parameters"]) + " |",
             "|---|---|" + "---|" * len(res["parameters"])]
    for c in res["cases"]:
        last = c["rows"][-1]["crlb_rel"]
        cells = [f"{I.format_crlb(last[p])} ({I.format_window(c['window_for_target'][p], N)})"
                 for p in res["parameters"]]
        lines.append(f"| {c['excitation'].replace('_', ' ')} | {c['samples_per_period']} | " + " | ".join(cells) + " |")
    lines += ["", "![CRLB against window length](identifiability.png)"]
    return lines


def identifier_section(spec: Spec, comp, out: Path) -> list[str]:
    """The windowed identifier (pinn.identifier): its training figures, and in SIL on each
    scenario whose plant drifts, its estimates against the plant's true L and C, what its
    gate took, and the IAE beside the nominal model's (not part of the verdict)."""
    s = spec.pinn.identifier
    if s is None or not s.enabled:
        return []
    lines = ["", "## Windowed identifier (SIL: its features and its network as generated C; in the firmware, CPU2 "
                 "runs them and hands L to the step)", ""]
    path = spec.pinn.identifier_path
    if not path.exists():
        return lines + [f"No model at `{path}`: `pecgen train SPEC --identifier` trains it."]
    from pinn import identifier as ID
    from pinn.online import IdentifiedMPC
    from pinn.plots import plot_estimates
    from sim.controllers import GeneratedMPC
    from sim.loop import run
    from sim.metrics import metrics
    figures = path.with_suffix(".json")
    if figures.exists():
        f = json.loads(figures.read_text())
        lines += [f"Model `{path}`: {f['windows']} training windows ({f['physics']} physics), {f['epochs']} epochs, "
                  f"data {f['seconds']['data']} s + training {f['seconds']['training']} s; "
                  f"{s.samples_per_period} samples per period, windows of {s.window_periods} reads, one period in "
                  f"{s.every} read. Held-out RMS error: "
                  + ", ".join(f"{k} {f['val']['rms_pct'][k]:.3g} %" for k in ID.PARAMS) + ".", ""]
    ident = ID.OnnxIdentifier(spec)
    drifting = [sc for sc in spec.scenarios if dict(sc.plant_scale) or sc.L_saturation]
    if not drifting:
        return lines + ["No scenario drifts the plant's parameters or saturates its inductor."]
    lines += ["| scenario | true L | last L estimate | windows (L taken) | outside the training range | C held / true | "
              "IAE identified / nominal | firmware's CPU2: windows (handed to the step), last L; IAE / nominal |",
              "|---|---|---|---|---|---|---|---|"]
    c = spec.converter
    fw = firmware_of(spec)
    on_chip = fw is not None and fw.supported(spec) is None and identifier_runs(comp)
    pictures = []
    for sc in drifting:
        scale = dict(sc.plant_scale)
        ctl = IdentifiedMPC(comp, ident, s.window_periods, compiled=True)   # what the C computes (pinn/online.py)
        r = run(spec, sc, ctl)
        m = metrics(spec, r)
        m0 = metrics(spec, run(spec, sc, GeneratedMPC(comp, adaptive=False)))
        true = {"L": _true_L(spec, sc, r), "C": c.C * scale.get("C", 1.0)}
        last = (f"{ctl.estimates[-1][0][0] * 1e6:.3f} uH ({100 * (ctl.estimates[-1][0][0] / true['L'] - 1):+.2f} %)"
                if ctl.estimates else "no window closed")
        lines.append(f"| {sc.name} | {true['L'] * 1e6:.3f} uH | {last}"
                     f" | {len(ctl.estimates)} ({int(ctl.gate.taken[0])}) | {sum(ctl.outside)} | {ctl.gate.value[1] * 1e6:.0f} / "
                     f"{true['C'] * 1e6:.0f} uF | {m['iae_v_s'] / m0['iae_v_s']:.3f} | "
                     f"{_firmware_identifier(comp, sc, true['L'], m0['iae_v_s']) if on_chip else 'not run'} |")
        png = f"identifier_{sc.name}.png"
        plot_estimates(ctl, spec.T_s, true, out / png, f"{spec.name}: {sc.name}, identifier in SIL")
        pictures.append(f"![identifier estimates, {sc.name}]({png})")
    lines += ["", "C needs a transient inside the window (the CRLB above); where it is not shown, the gate holds "
              "the prior. A window outside the training range (a feature beyond the padded range the network's inputs "
              "are saturated to, such as a load step's duty change) is an extrapolation; the gate still takes it on its "
              "sigma (docs/pinn.md). A saturating inductor's true L is the table's at the steady window's mean mid-ripple i_L (on-first periods: (start + peak) / 2).", ""] + pictures
    return lines


def _true_L(spec: Spec, sc, r) -> float:
    """The plant's L at the end of a run: the drift's scale, or for ``L_saturation`` the
    table's incremental L at the steady window's mean mid-ripple current
    (sim.metrics.mid_ripple_current: the on-first periods the identifier reads)."""
    if not sc.L_saturation:
        return spec.converter.L * dict(sc.plant_scale).get("L", 1.0)
    from sim.metrics import mid_ripple_current
    from sim.tuning import plant_params
    n = max(1, int(round(spec.metrics.steady_window / r.T)))
    i_mid = mid_ripple_current(r, len(r.i_L) - n, len(r.i_L))
    return plant_params(spec, dict(sc.plant_scale), saturation=sc.L_saturation).L_at(i_mid)


def _firmware_identifier(comp, sc, L_true: float, iae_nominal: float) -> str:
    """The generated firmware in the loop on ``sc``: CPU2's identifier's windows, how many it
    handed to the step (<spec>_ident_take), its last L, and the loop's IAE over the nominal
    model's."""
    from sim.firmware import FirmwareMPC
    from sim.loop import run
    from sim.metrics import metrics
    f = FirmwareMPC(comp)
    iae = metrics(comp.spec, run(comp.spec, sc, f))["iae_v_s"] / iae_nominal
    if not f.ident_windows:
        return f"0, no window closed; IAE / nominal {iae:.3f}"
    L = f.ident_windows[-1]["L"]
    taken = int(getattr(f._from_cpu2, "ident_taken", 0))
    return (f"{len(f.ident_windows)} ({taken} handed over), {L * 1e6:.3f} uH ({100 * (L / L_true - 1):+.2f} %); "
            f"IAE / nominal {iae:.3f}")


def ageing_scenarios(spec: Spec) -> list:
    """The scenarios whose capacitor ages during the run (a plant_ramp on C or R_C)."""
    return [sc for sc in spec.scenarios if {"C", "R_C"} & set(dict(sc.plant_ramp))]


def health_section(spec: Spec, comp, out: Path) -> list[str]:
    """Capacitor health (pinn/health.py, SIL): on each scenario whose capacitor ages (a
    plant_ramp on C or R_C), when each parameter crossed its end-of-life threshold, when the
    monitor's flag tripped, and its last estimates (not part of the verdict)."""
    ageing = ageing_scenarios(spec)
    if not ageing:
        return []
    from pinn.health import MonitoredMPC, flag_times
    from pinn.plots import plot_health
    from sim.loop import run
    h = spec.health
    lines = ["", "## Capacitor health (SIL; in the firmware, CPU2 runs the same C)", "",
             f"Flags at C < {h.C_min:g} C_0 and ESR > {h.ESR_max:g} ESR_0, each estimate over {h.window_periods} "
             f"read periods of four samples (one period in {h.every}, where the ADC can convert the four instants), on "
             "first or off first (pinn/health.py). `bench/bench_health.py` checks that no other scenario raises a flag; "
             "`tests/test_health.py` that the firmware's monitor on CPU2 closes the same windows, bit for bit.", "",
             "| scenario | criterion | plant crosses | flag trips | latency | last estimate |", "|---|---|---|---|---|---|"]
    pictures, compiled = [], []
    for sc in ageing:
        ctl = MonitoredMPC(comp)
        r = run(spec, sc, ctl)
        e = ctl.health.estimates[-1] if ctl.health.estimates else None
        times = flag_times(spec, sc, ctl.health, r)
        for flag, label in (("ESR_high", f"ESR > {h.ESR_max:g} ESR_0"), ("C_low", f"C < {h.C_min:g} C_0")):
            crossed, t_trip = times[flag]
            last = "" if e is None else (f"{e.ESR_ratio:.3f} +- {e.ESR_sigma:.3f}" if flag == "ESR_high"
                                         else f"{e.C_ratio:.3f} +- {e.C_sigma:.3f}")
            lines.append(f"| {sc.name} | {label} | {'never' if crossed is None else f'{crossed * 1e3:.2f} ms'} | "
                         f"{'never' if t_trip is None else f'{t_trip * 1e3:.2f} ms'} | "
                         f"{f'{(t_trip - crossed) * 1e3:.2f} ms' if None not in (t_trip, crossed) else ''} | {last} |")
        png = f"health_{sc.name}.png"
        plot_health(ctl.health, sc, r.T, r.n_warm, {"ESR_high": h.ESR_max, "C_low": h.C_min}, out / png,
                    f"{spec.name}: {sc.name}, capacitor health in SIL")
        pictures.append(f"![capacitor health, {sc.name}]({png})")
        if ctl.c_health is not None:
            agree = ctl.compiled_agreement()
            same = agree["same_flags"] and agree["same_windows"]
            compiled.append(f"{sc.name}: `{spec.c_prefix}_health.c` beside it closed {len(ctl.c_windows)} windows and "
                            f"raised {'the same flags in the same periods' if same else 'DIFFERENT flags or windows'}.")
    return lines + [""] + compiled + ["", "C needs a transient: on steady windows its sigma stays near its prior's, and its flag "
                    "cannot trip without a false alarm.", ""] + pictures


def pinn_section(spec: Spec, out: Path) -> list[str]:
    """The shipped PINN: its training figures (written by `pecgen train`) and pictures."""
    figures = spec.pinn.model_path.with_suffix(".json")
    lines = ["", "## PINN parameter estimator", "",
             f"Model `{spec.pinn.model_path}`, hidden layers {list(spec.pinn.hidden)}, updates the MPC's model "
             f"every {spec.pinn.update_every} periods."]
    if figures.exists():
        f = json.loads(figures.read_text())
        lines += ["", f"Trained {f['epochs']} epochs (best {f['best_epoch']}) in {f['train_seconds']} s; "
                  f"validation RMSE of the standardised next state {f['val_rmse_state']:.4g}; "
                  f"max |onnxruntime - torch| {f['onnx_max_abs_error_vs_torch']:.2g}.", "",
                  "| parameter | mean abs error, clean | with 10-LSB ADC noise |", "|---|---|---|"]
        for k, v in f["param_error_pct"].items():
            lines.append(f"| {k} | {v:.2f} % | {f['param_error_pct_noisy'].get(k, float('nan')):.2f} % |")
    png = spec.pinn.model_path.with_suffix(".png")
    if png.exists():
        shutil.copy(png, out / png.name)
        lines += ["", f"![training]({png.name})"]
    return lines
