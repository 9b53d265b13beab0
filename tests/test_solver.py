"""The structured solver (issue 9, item 2): controller.solver = structured locates each u's
minimiser on D by a bisection and evaluates a window of duties around it plus D's two ends."""
from __future__ import annotations

import re

import pytest
import yaml

from codegen.check import verify
from codegen.errors import SpecError
from codegen.pipeline import compile_spec
from codegen.spec.parse import parse_spec
from codegen.timing import audit
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.metrics import metrics

from .conftest import SPEC


def spec_with(**controller):
    data = yaml.safe_load(SPEC.read_text())
    data["controller"].update(controller)
    return parse_spec(data, SPEC.stem, SPEC.read_bytes(), str(SPEC.parent))


@pytest.fixture(scope="module")
def structured():
    return compile_spec(spec_with(solver="structured"))


@pytest.fixture(scope="module")
def enumerating():
    return compile_spec(spec_with(solver="enumerate"))


def test_structured_is_the_default_where_it_applies(comp):
    assert comp.spec.controller.solver == "structured"
    assert spec_with(duty_set=[0.1, 0.2, 0.5, 0.6, 0.7]).controller.solver == "enumerate"   # not uniform
    assert spec_with(model="switched").controller.solver == "enumerate"
    assert spec_with(delay_compensation=False, observer_gain=1.0).controller.solver == "enumerate"


def test_structured_c_is_bit_exact_and_decides_as_the_enumeration(structured):
    r = verify.verify(structured, n=20_000, seed=5)
    assert r["mismatch_vs_emulator"] == 0
    assert r["mismatch_vs_float"] == 0 and r["bound_violations"] == 0
    e = r["vs_enumeration"]
    # every decision is the enumeration's, or costs at most 0.1 % more (a near-tie)
    assert e["mismatch"] == 0 and e["worst_excess"] <= verify.ENUMERATION_TIE
    assert e["equal"] >= 0.97 * e["vectors"]
    assert r["passed"]


def test_a_window_too_small_for_the_locator_is_caught_by_verify():
    # one duty and no neighbours: the check has teeth (the locator alone is not the arg-min)
    r = verify.verify(compile_spec(spec_with(solver="structured", solver_window=1)), n=20_000, seed=5)
    assert r["mismatch_vs_emulator"] == 0
    assert r["vs_enumeration"]["mismatch"] > 0 and not r["passed"]
    assert "raise it to 2 or more" in r["vs_enumeration"]["fix"] and "controller.solver_window" in r["vs_enumeration"]["fix"]


def test_an_even_window_is_placed_by_the_slope_at_the_located_duty():
    """solver_window: 2 tests dJ/dd once more, at the located duty, and evaluates it with the
    neighbour on the side the cost still falls to: a window inside K = 3's, on both sides
    (each occurs), that decides as the enumeration does."""
    import numpy as np

    from codegen.core import emulator
    even, odd = (compile_spec(spec_with(solver="structured", solver_window=K), with_pinn=False) for K in (2, 3))
    w2 = emulator.run(even.graph, verify.make_vectors(even, 20_000, seed=11).ints).evaluated
    w3 = emulator.run(odd.graph, verify.make_vectors(odd, 20_000, seed=11).ints).evaluated
    M = len(even.graph.duty_set)
    for u_ in (0, 1):
        a, b = w2[:, u_ * M:(u_ + 1) * M], w3[:, u_ * M:(u_ + 1) * M]
        assert np.all(a.sum(1) == 2) and np.all(b.sum(1) == 3)
        assert np.all(~a | b)                            # K = 2's duties are among K = 3's
        shift = a.argmax(1) - b.argmax(1)                # 0: the left pair, 1: the right pair
        assert set(np.unique(shift)) == {0, 1}
    r = verify.verify(even, n=20_000, seed=5)
    assert r["mismatch_vs_emulator"] == 0 and r["vs_enumeration"]["mismatch"] == 0 and r["passed"]
    assert "dJ_lo_u0" in even.files[f"{even.spec.name}.c"]


def test_structured_evaluates_fewer_candidates_and_costs_fewer_cycles(enumerating, structured):
    a_enum, a_str = audit.audit(enumerating), audit.audit(structured)
    K = structured.spec.controller.solver_window
    assert a_enum["candidates_per_step"] == 20
    assert a_str["candidates_per_step"] == 2 * K
    name = structured.spec.name
    assert a_str["functions"][f"{name}_step"]["cycles"] < a_enum["functions"][f"{name}_step"]["cycles"]


def test_the_window_is_a_bounded_loop_over_run_time_indices(structured):
    c = structured.files[f"{structured.spec.name}.c"]
    K = structured.spec.controller.solver_window
    assert len(re.findall(rf"for \(j = j_lo; j < \(j_lo \+ {K}\); \+\+j\)", c)) == 2
    assert "(j = 0; j <" not in c                     # no loop over all of D
    assert "j_lo_u0" in c and "j_lo_u1" in c


def test_the_cost_of_the_structured_step_grows_slowly_with_M():
    cycles = {}
    for solver in ("enumerate", "structured"):
        for M in (10, 40):
            D = [round(0.10 + 0.72 * k / (M - 1), 6) for k in range(M)]
            comp = compile_spec(spec_with(solver=solver, duty_set=D), with_pinn=False)
            cycles[solver, M] = audit.audit(comp)["functions"][f"{comp.spec.name}_step"]["cycles"]
    # 4x the duties: the enumeration evaluates 4x the candidates; structured, two more
    # bisection levels per u and the same window
    assert cycles["enumerate", 40] > 3 * cycles["enumerate", 10]
    assert cycles["structured", 40] < 1.25 * cycles["structured", 10]


@pytest.mark.parametrize("change, field", [
    ({"solver": "bisect"}, "controller.solver"),
    ({"solver": "structured", "model": "switched"}, "controller.solver"),
    ({"solver": "structured", "delay_compensation": False}, "controller.solver"),
    ({"solver": "structured", "duty_set": [0.1, 0.2, 0.5, 0.6, 0.7, 0.8, 0.9]}, "controller.duty_set"),
    ({"solver": "structured", "duty_set": [0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1]}, "controller.duty_set"),
    ({"solver": "structured", "solver_window": 10}, "controller.solver_window"),
    ({"solver": "structured", "solver_window": 2.5}, "controller.solver_window"),
])
def test_bad_solver_settings_name_the_field(change, field):
    with pytest.raises(SpecError) as e:
        spec_with(**change)
    assert e.value.field == field
    assert e.value.fix


def test_structured_c_runs_the_enumerations_closed_loop(enumerating, structured):
    """Same decisions, same trajectory: every closed-loop figure equals the enumeration's
    (steady_12ohm included, whose limit cycle at 12 ohm the two share: issue 10)."""
    spec = structured.spec
    for scenario in ("steady_200ohm", "steady_12ohm", "step_cr_200_to_500"):
        m_enum = metrics(spec, run(spec, spec.scenario(scenario), GeneratedMPC(enumerating)))
        m_str = metrics(spec, run(spec, spec.scenario(scenario), GeneratedMPC(structured)))
        for k in ("periods_per_s",):
            m_enum.pop(k), m_str.pop(k)
        assert m_str == m_enum, scenario


@pytest.mark.parametrize("solver", ["structured", "enumerate"])
def test_on_first_patterns_halve_the_candidates_and_verify(solver):
    """controller.patterns: on_first (trailing-edge PWM only) compiles the u = 1 program
    alone: the C is bit-exact with the emulator, its decisions are the float enumeration's
    over the same M candidates, every decision not held off is u = 1, and the audit counts
    half the candidates and at most 0.65x the solver's cycles (the candidates, the locator and
    the arg-min; measured 0.61 with the shipped window: u = 1's candidates carry the on
    interval and the DCM ratio, the dearer part; the prologue's other stages are shared)."""
    both = compile_spec(spec_with(solver=solver), with_pinn=False)
    on = compile_spec(spec_with(solver=solver, patterns="on_first"), with_pinn=False)
    assert sorted(on.graph.candidate_out) == [1] and sorted(both.graph.candidate_out) == [0, 1]
    assert "J_u0" not in on.files["pmlkboostevm.c"] and "J_u1" in on.files["pmlkboostevm.c"]
    v = verify.verify(on, n=20000, seed=3)
    assert v["mismatch_vs_emulator"] == 0 and v["passed"], v
    from codegen.core import emulator
    vec = verify.make_vectors(on, 2000, seed=4)
    r = emulator.run(on.graph, vec.ints, with_errors=False)
    held = r.outputs["protect"] != 0
    assert (r.u[~held] == 1).all() and (~held).sum() > 1000
    a = {k: audit.audit(c) for k, c in (("both", both), ("on", on))}
    assert 2 * a["on"]["candidates_per_step"] == a["both"]["candidates_per_step"]
    solver_ = {k: sum(r["cycles"] for r in x["functions"]["pmlkboostevm_step"]["stages"]
                      if r["stage"] in ("candidates", "locator", "arg-min")) for k, x in a.items()}
    assert 0 < solver_["on"] <= 0.65 * solver_["both"], solver_
    assert a["on"]["functions"]["pmlkboostevm_isr"]["cycles"] < a["both"]["functions"]["pmlkboostevm_isr"]["cycles"]


def test_an_unknown_pattern_is_a_spec_error():
    with pytest.raises(SpecError, match="controller.patterns"):
        spec_with(patterns="off_first")
