"""Designs at the ends of what `pecgen new` takes (found by a random grid of it). Hundreds of
amperes: the cost of Eq. 27 and the locator's slope of it grow as w_i (i_ref - i_L)^2 times
the DCM slope's s^2, beyond 32 bits, and a product far below its consumer's LSB needs a shift
beyond 64 bits; both compiled to an internal-looking RangeError ("does not fit IQ-8",
"product shift 63 out of range"). Milliwatts: a current limit rounded above its envelope."""
import numpy as np
import pytest
import yaml

from codegen.check.verify import emulate, make_vectors, verify
from codegen.core import ir, model
from codegen.design.new import baseline_candidates, derive, render
from codegen.fxp import harden, ranges
from codegen.pipeline import Compiled, analysed_step, compile_spec
from codegen.spec.parse import load_spec, parse_spec

from .conftest import SPEC


def _new(V_in, V_o, P, f_s):
    """What `pecgen new` writes, without sizing its solver window (K = 3, the default)."""
    d = derive("big", V_in, V_o, P, f_s)
    return parse_spec(yaml.safe_load(render(d, baseline_candidates(d)[0])), default_name="big")


def test_a_power_of_two_on_every_weight_leaves_the_step_bit_for_bit():
    """The claim analysed_step rests on: every weight times 2^-k moves each cost node k Q formats
    finer and changes no bit of it, so decisions, predictions and J (up to its Q) are equal."""
    spec = load_spec(SPEC)
    base = compile_spec(spec, with_pinn=False)
    prog = model.build_step(spec, 5)
    g = harden.apply(ranges.analyse(ir.compile_graph(prog)))
    vec = make_vectors(base, 20_000, seed=3)
    a, _, _ = emulate(base, vec)
    b, _, _ = emulate(Compiled(spec, prog, g, {}), vec)
    for k in ("u", "d_index", "i_L_pred", "v_C_pred", "d_ss", "i_L_ref"):
        assert np.array_equal(a[k], b[k]), k
    q_J = [min(n.q for n in gr.nodes if n.name == "J_u0") for gr in (base.graph, g)]
    assert q_J[1] == q_J[0] + 5
    assert np.array_equal(np.asarray(a["J"], dtype=np.int64), np.asarray(b["J"], dtype=np.int64))


@pytest.mark.parametrize("V_in, V_o, P, shift", [(12.0, 24.0, 3000.0, True), (3.3, 5.0, 300.0, False)])
def test_a_design_of_hundreds_of_amperes_compiles_and_is_bit_exact(V_in, V_o, P, shift):
    spec = _new(V_in, V_o, P, 50e3)
    prog, _ = analysed_step(spec)
    assert (prog.cost_shift > 0) == shift       # 12 V, 3 kW: 250 A in; 3.3 V, 300 W: the product shift alone
    comp = compile_spec(spec, with_pinn=False)
    assert ("times 2^-" in comp.files["big.h"]) == shift
    res = verify(comp, n=20_000, seed=1)
    assert res["passed"], res
    assert res["mismatch_vs_emulator"] == 0 and res["mismatch_vs_float"] == 0


def test_the_shipped_spec_needs_no_scaling():
    prog, _ = analysed_step(load_spec(SPEC))
    assert prog.cost_shift == 0


def test_a_milliwatt_design_loads_and_passes_the_rules():
    """The other end: 0.1 W at 400 V -> 1.6 kV. pecgen new rounded its 0.64 mA current limit to
    1 mA, above the envelope's 0.91 mA, and the spec it wrote failed to load."""
    from codegen.design import rules
    spec = _new(400.0, 1600.0, 0.1, 100e3)
    assert 0 < spec.controller.i_ref_max <= spec.envelope.i_L[1]
    assert rules.errors(rules.check(spec)) == []


def test_a_node_that_does_not_shrink_with_the_weights_fails_after_one_retry(monkeypatch):
    """The scaling retries only while it helps: a node as far out after the shift as before
    (its index moved) is not the cost's, and its error is raised, not retried up to the limit."""
    from codegen import pipeline
    from codegen.errors import RangeError
    calls = []

    def failing(g):
        calls.append(1)
        raise RangeError(f"node %{100 + len(calls)} (v_far): does not fit", node=f"node %{100 + len(calls)} (v_far)",
                         excess_bits=3)
    monkeypatch.setattr(pipeline.ranges, "analyse", failing)
    with pytest.raises(RangeError, match="v_far"):
        analysed_step(load_spec(SPEC))
    assert len(calls) == 2
