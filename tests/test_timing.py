"""The timing and memory audit (pecgen audit): its figures, their cross-check against the
generated C, and the CLI gate."""
import dataclasses
import json
import re

import numpy as np
import pytest

from codegen.errors import PecgenError
from codegen.pipeline import compile_spec
from codegen.spec.parse import load_spec
from codegen.timing.audit import audit, load_target, node_classes
from pecgen.cli import main

from .conftest import SPEC


@pytest.fixture(scope="module")
def c28x(comp):
    return audit(comp, "c28x")


def test_audit_reports_every_function_with_its_budget_rate_core_and_verdict(c28x):
    for key in ("target", "clock_hz", "functions", "cpu_load_fraction", "code_words", "data_words", "stack_words", "fits"):
        assert key in c28x
    assert c28x["target"] == "c28x" and c28x["clock_hz"] == 200e6 and c28x["period_cycles"] == 333
    fns = c28x["functions"]
    assert set(fns) == {"pmlkboostevm_isr", "pmlkboostevm_step", "pmlkboostevm_pinn", "pmlkboostevm_params_from_pinn",
                        "pmlkboostevm_identifier", "pmlkboostevm_ident_observe", "pmlkboostevm_ident_features",
                        "pmlkboostevm_ident_take", "pmlkboostevm_health_observe", "pmlkboostevm_health_estimate"}
    for v in fns.values():
        assert {"cycles", "budget_cycles", "rate_hz", "core", "fits"} <= set(v)
        assert v["fits"] == (v["cycles"] <= v["budget_cycles"])
    isr, step = fns["pmlkboostevm_isr"], fns["pmlkboostevm_step"]
    assert isr["budget_cycles"] == 333 - c28x["adc_latency_cycles"]
    assert isr["cycles"] == pytest.approx(step["cycles"] + isr["overhead_cycles"])
    assert fns["pmlkboostevm_pinn"]["core"] == "CPU2" and fns["pmlkboostevm_pinn"]["budget_cycles"] == 100 * 333
    ident = fns["pmlkboostevm_identifier"]       # once per window of 256 reads, one in 4 periods, on CPU2
    assert ident["core"] == "CPU2" and ident["budget_cycles"] == 4 * 256 * 333
    assert c28x["cpu_load_fraction"]["CPU2"] == pytest.approx(sum(v["cycles"] / v["budget_cycles"] for v in fns.values()
                                                         if v["core"] == "CPU2"))
    assert c28x["cpu_load_fraction"]["CPU1"] == pytest.approx(isr["cycles"] / 333)
    assert c28x["fits"] == (all(v["fits"] for v in fns.values()) and all(x <= 1 for x in c28x["cpu_load_fraction"].values())
                            and all(m["fits"] for m in c28x["memory"].values()))



def test_cpu2_code_goes_to_its_blocks_the_identifier_apart(c28x):
    """CPU2's LS0-LS5 holds the tasks cpu2_flash.cmd puts in .TI.ramfunc (the PINN, its
    hand-over, the health monitor); the identifier's network, features and gate (the objects
    cpu2_flash.cmd runs there) count against GS10-GS15. Each block's words are its functions'
    code words, no more and no fewer."""
    fns, mem = c28x["functions"], c28x["memory"]
    ident = {f"pmlkboostevm_{n}" for n in ("identifier", "ident_observe", "ident_features", "ident_take")}
    cpu2 = {n: v["code_words"] for n, v in fns.items() if v["core"] == "CPU2"}
    assert mem["ident_code"]["words"] == sum(w for n, w in cpu2.items() if n in ident)
    assert mem["pinn_code"]["words"] == sum(w for n, w in cpu2.items() if n not in ident)
    assert mem["ident_code"]["capacity_words"] == 6 * 4096 and mem["pinn_code"]["capacity_words"] == 6 * 2048

def test_the_step_by_stage_adds_up_to_its_cycles(c28x, spec):
    """The stages split the step's worst path: they add up to it, each is a stage of the model
    (or the candidates', the arg-min's, the call's), and the locator exists only where the
    structured solver runs."""
    from codegen.core.model import STAGES
    from codegen.timing.audit import HOISTED
    step = c28x["functions"]["pmlkboostevm_step"]
    rows = {r["stage"]: r["cycles"] for r in step["stages"]}
    assert sum(rows.values()) == pytest.approx(step["cycles"])
    assert set(rows) <= set(STAGES) | {"candidates", "arg-min", "call and stores", HOISTED}
    assert {"locator", "candidates", "delay compensation", "protection"} <= set(rows)
    K = spec.controller.solver_window
    assert rows["arg-min"] == 2 * K * load_target("c28x").ops["argmin"].cycles       # 2 windows of K
    enum = audit(compile_spec(_enumerating(spec)), "c28x")["functions"]["pmlkboostevm_step"]
    e_rows = {r["stage"]: r["cycles"] for r in enum["stages"]}
    assert "locator" not in e_rows and sum(e_rows.values()) == pytest.approx(enum["cycles"])
    assert e_rows["candidates"] > 2 * rows["candidates"]       # 20 candidates, not 6


def _enumerating(spec, **target):
    """The shipped spec with the enumerating solver (and target overrides)."""
    return dataclasses.replace(spec, controller=dataclasses.replace(spec.controller, solver="enumerate"),
                               target=dataclasses.replace(spec.target, **target))


def test_the_step_breakdown_counts_what_the_generated_c_contains(spec):
    """Enumerating and unrolled, every statement of the step is in the C once: the audit's
    operation counts in the code must be the generated C's call counts, and on the worst
    path only an if's shorter arm is left out (codegen.core.branches)."""
    comp = compile_spec(_enumerating(spec))
    c28x = audit(comp, "c28x")
    assert comp.spec.target.unroll
    c = comp.files["pmlkboostevm.c"]
    body = c[c.index("void pmlkboostevm_step("):]
    rows = c28x["functions"]["pmlkboostevm_step"]["breakdown"]
    counts = {r["class"]: r["in_code"] for r in rows}
    assert counts["branch"] == body.count("only the arm the flag picks") >= 1
    assert all(r["count"] <= r["in_code"] for r in rows)
    assert sum(r["count"] for r in rows) < sum(r["in_code"] for r in rows)     # a shorter arm is off the path
    assert counts["mul.iqmpy"] == body.count("pec_mpy(")
    assert counts["mul.wide"] == body.count("pec_mpy_hi(")
    assert counts.get("mul.int32", 0) == body.count("pec_mpy32(")
    assert counts["div"] == len(re.findall(r"pec_div_sh[lr]\(", body))
    assert counts["ratio01"] == body.count("pec_ratio01(")
    assert counts["sat"] == body.count("pec_sat(")
    assert counts["minmax"] == body.count("pec_min(") + body.count("pec_max(")
    assert counts["argmin"] == 20
    # four trips against constants plus the latch test, the frozen-sensor detector's three, and
    # with esr_compensation whether the period under way ends off
    assert comp.spec.controller.esr_compensation
    assert counts["compare"] == len(re.findall(r"\(\S+ >= \S+\) \?", body)) == 9
    # the step without ratings: 0.1.0's had 666 multiplies, 300 of them with shifts > 31, 3
    # divisions and 22 ratios (DESIGN §8); issue 9's period model (CCM/DCM by the sign of
    # Heun's end current, t* once per u off first) had 578, 285, 3 and 13; the delay
    # compensation's select on u_prev (it was a blend, u_prev p1 + (1 - u_prev) p0) has 571, 283;
    # the ESR correction of the sample adds 2 (R_C i_D_avg and R_C i_L) and lambda_di's term more,
    # so both are left out here
    ctl = dataclasses.replace(comp.spec.controller, esr_compensation=False, lambda_di=0.0)
    plain = audit(compile_spec(dataclasses.replace(comp.spec, ratings=None, controller=ctl)), "c28x")  # still enumerating
    counts = {r["class"]: r["in_code"] for r in plain["functions"]["pmlkboostevm_step"]["breakdown"]}
    assert counts["mul.iqmpy"] + counts["mul.wide"] + counts.get("mul.int32", 0) == 571
    assert counts["mul.wide"] == 283 and counts["div"] == 3 and counts["ratio01"] == 13


def test_loops_cost_their_iterations_and_the_unrolled_code_its_size(spec):
    looped = compile_spec(_enumerating(spec, unroll=False))
    a_loop = audit(looped, "c28x")["functions"]["pmlkboostevm_step"]
    a_unr = audit(compile_spec(_enumerating(spec, unroll=True)), "c28x")["functions"]["pmlkboostevm_step"]
    model = load_target("c28x")
    assert a_loop["cycles"] - a_unr["cycles"] >= 20 * model.ops["loop_iteration"].cycles
    assert a_loop["cycles"] <= 1.1 * a_unr["cycles"]
    assert a_unr["code_words"] > 3.5 * a_loop["code_words"]     # the spec's "~4x the code" (3.95x)


def test_every_cost_class_the_operations_use_is_priced(comp):
    for target in ("c28x", "avr"):
        model = load_target(target)
        for g in (comp.graph, comp.pinn.graph, comp.pinn.conversion):
            consts = {i for i, n in enumerate(g.nodes) if n.op == "const"}
            for i, n in enumerate(g.nodes):
                if n.op not in ("input", "state", "param", "const", "loopvar"):
                    for cls, _ in node_classes(g, i, consts):
                        assert cls in model.ops, (target, cls)


def test_unknown_target_is_one_line(capsys):
    assert main(["audit", str(SPEC), "--target", "arm"]) == 2
    with pytest.raises(PecgenError, match="use one of"):
        load_target("arm")


def test_cli_avr_target_prints_its_table(capsys):
    assert main(["audit", str(SPEC), "--target", "avr"]) == 0
    out = capsys.readouterr().out
    assert "target avr" in out and "pmlkboostevm_step" in out and "Traceback" not in out


def test_cli_json_and_the_ci_gate(capsys):
    assert main(["audit", str(SPEC), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rc = main(["audit", str(SPEC), "--fail-over-budget"])
    capsys.readouterr()
    assert rc == (0 if out["fits"] else 1)


# --- the method, checked on a machine whose cycles can be measured (simavr) ---------------
OTHER = SPEC.parent.parent / "tests" / "data" / "boost_5v_12v.yaml"


@pytest.mark.slow
@pytest.mark.parametrize("case", ["shipped", "enumerate_unrolled", "enumerate_loops", "other_design", "pinn"])
def test_audit_predicts_simavr_cycles_within_15_percent(case, spec, comp, tmp_path):
    from codegen.targets.avr import measure as avr_timing
    if not avr_timing.have_tools():
        pytest.skip("avr-gcc and simavr are installed by `make test`")
    if case.startswith("enumerate"):
        comp = compile_spec(_enumerating(spec, unroll=case == "enumerate_unrolled"))
    elif case == "other_design":
        comp = compile_spec(load_spec(OTHER))
    check = (avr_timing.measure_pinn(comp, 4, tmp_path) if case == "pinn"
             else avr_timing.measure_step(comp, 12, tmp_path))
    r = check.ratio
    assert np.all((r >= 0.85) & (r <= 1.15)), (case, r)
    # the audit's worst path against the heaviest call: the composition prices single calls
    # up to 5 % low (the 5 V -> 12 V design: 0.952..1.002 per call), so its worst path is an
    # estimate of the heaviest call, not a bound: 0.9986 of it there since the if/else of
    # codegen.core.branches stopped charging both arms (it had been 1.003 with both)
    assert check.worst_case >= 0.95 * check.measured.max()
