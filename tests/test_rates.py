"""The rate split (issue 9): rates.update_every = N splits <spec>_step() (the ISR) from
<spec>_update() (the slow task) by what each node depends on."""
from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

from codegen.check import verify
from codegen.core.ir import LEAF_OPS
from codegen.errors import SpecError
from codegen.fxp import qformat
from codegen.pipeline import compile_spec
from codegen.spec.parse import parse_spec
from codegen.timing import audit
from sim.controllers import GeneratedMPC, ReferenceMPC
from sim.loop import run
from sim.metrics import acceptance, metrics

from .conftest import SPEC


def spec_with(rates):
    data = yaml.safe_load(SPEC.read_text())
    if rates is not None:
        data["rates"] = rates
    return parse_spec(data, SPEC.stem, SPEC.read_bytes(), str(SPEC.parent))


@pytest.fixture(scope="module")
def split():
    return compile_spec(spec_with({"update_every": 10}))


def test_update_every_one_is_the_single_rate_step(comp):
    one = compile_spec(spec_with({"update_every": 1}))
    assert one.step_graph is None
    assert set(one.files) == set(comp.files)
    for name, text in comp.files.items():
        assert one.files[name] == text, name


@pytest.mark.parametrize("value", [0, 2.5, -3, 100000])
def test_bad_update_every_names_the_field(value):
    with pytest.raises(SpecError) as e:
        spec_with({"update_every": value})
    assert e.value.field == "rates.update_every"


def test_the_split_moves_nodes_without_duplicating_them(split):
    g, step, upd = split.graph, split.step_graph, split.step_graph.update
    work = lambda gr: [n for n in gr.nodes if n.op not in LEAF_OPS]           # noqa: E731
    copies = [n for n in work(step) if qformat.is_copy(n, [step.nodes[a] for a in n.args])]
    # every operation of the single graph runs in exactly one function (copies are free moves)
    assert len(work(step)) + len(work(upd)) - len(copies) <= len(work(g))
    assert len(work(upd)) > 20
    # a handed-over value keeps the interval and Q format the single graph proved for it
    proved = {n.name: (n.interval, n.q) for n in g.nodes if n.name}
    for leaf in (n for n in step.nodes if n.op == "param" and n.name in step.handover):
        binding = step.handover[leaf.name]
        if leaf.name == binding and binding in proved:
            assert (leaf.interval, leaf.q) == proved[binding]
    # the estimator's division and d_ss are the slow task's, the candidates the ISR's
    assert {"G_k", "k_R", "d_ss", "i_L_ff"} <= {n.binding for n in work(upd)}
    assert not {"G_k", "k_R", "d_ss", "i_L_ff"} & {n.binding for n in work(step)}
    assert any(n.variant for n in step.nodes) and not any(n.variant for n in upd.nodes)


def test_split_c_matches_the_emulator_bit_for_bit_and_the_float_reference(split):
    r = verify.verify(split, n=20_000, seed=3)
    assert r["mismatch_vs_emulator"] == 0, r["mismatch_vs_emulator_by_field"]
    assert r["mismatch_vs_float"] == 0 and r["bound_violations"] == 0
    assert r["near_tie_fraction"] <= 1e-3
    c = split.files["pmlkboostevm.c"]
    assert re.search(r"void pmlkboostevm_update\(const pmlkboostevm_state_t \*s, pmlkboostevm_params_t \*p\)", c)
    assert "pmlkboostevm_update(" in split.files["pmlkboostevm.h"]


def test_update_runs_once_per_window_and_the_loop_regulates(split):
    spec = split.spec
    ctl = GeneratedMPC(split)
    calls = []
    real = ctl._update
    ctl._update = lambda s, p: (calls.append(1), real(s, p))[1]
    steps = []
    step = ctl._step_iq                  # what step() (SI samples) and step_codes() (ADC codes) both call
    ctl._step_iq = lambda *x: (steps.append(1), step(*x))[1]
    r = run(spec, spec.scenario("steady_200ohm"), ctl)
    assert len(steps) >= len(r.t)
    # once after reset's init, once more after the first sample re-initialises the step (as the
    # firmware does; that period holds the switch off), then at every window end
    assert len(calls) == 2 + len(steps) // 10
    assert acceptance(spec, "steady_200ohm", metrics(spec, r)) == []


def test_float_reference_follows_the_split_in_closed_loop(split):
    """The CasADi reference of the windowed program, with the slow task's own state moved
    only at window ends, makes the generated C's decisions on a sampled trajectory."""
    spec = split.spec
    c, ref = GeneratedMPC(split, adaptive=False), ReferenceMPC(split)
    v0 = spec.converter.V_o_ref
    c.reset(v0)
    ref.reset(v0)
    same = 0
    for k in range(400):
        i_L, v = 1.0 + 0.1 * np.sin(k / 7), v0 + 0.05 * np.cos(k / 5)
        same += c.step(i_L, v, spec.converter.V_in).j == ref.step(i_L, v, spec.converter.V_in).j
    assert same >= 398, same


def test_audit_puts_the_update_on_cpu2_every_window(split, comp):
    a = audit.audit(split)
    f = a["functions"]["pmlkboostevm_update"]
    assert f["core"] == "CPU2" and f["budget_cycles"] == 10 * a["period_cycles"]
    assert f["rate_hz"] == pytest.approx(a["functions"]["pmlkboostevm_step"]["rate_hz"] / 10)
    single = audit.audit(comp)
    assert a["functions"]["pmlkboostevm_step"]["cycles"] < single["functions"]["pmlkboostevm_step"]["cycles"]
