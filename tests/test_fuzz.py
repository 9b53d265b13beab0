"""The generated C under attack (issue 11, item 3): sanitizers on, bit patterns far outside
the envelope, sensor faults, chained fault runs, init() with arbitrary first samples; and
the hardening pass that makes it so (codegen/fxp/harden.py). The full count is in
bench/bench_fuzz.py."""
import dataclasses

import numpy as np
import pytest

from codegen.check import fuzz
from codegen.check.verify import make_vectors
from codegen.core import emulator, ir, model
from codegen.errors import RangeError
from codegen.fxp import harden, qformat, ranges
from codegen.pipeline import compile_spec
from codegen.spec.parse import load_spec

SHIPPED = "spec/pmlkboostevm.yaml"
SMALL = "tests/data/boost_5v_12v.yaml"


@pytest.fixture(scope="module")
def shipped():
    return compile_spec(load_spec(SHIPPED))


@pytest.mark.parametrize("path,unroll", [(SHIPPED, True), (SHIPPED, False), (SMALL, True)])
def test_no_sanitizer_report_and_bit_exact_under_attack(path, unroll):
    spec = load_spec(path)
    spec = dataclasses.replace(spec, target=dataclasses.replace(spec.target, unroll=unroll))
    rep = fuzz.run(compile_spec(spec), n=20_000, chains=50, steps=40)
    assert rep.sanitizer_reports == 0, rep.sanitizer_text
    assert rep.mismatch_vs_emulator == 0
    assert rep.invalid_decisions == 0
    assert rep.init_mismatch == 0
    assert all(rep.by_category[c] > 0 for c in fuzz.CATEGORIES)


def test_the_fuzzer_catches_undefined_behaviour(monkeypatch):
    """Without the hardening pass the same fuzz finds a signed overflow: the test can fail."""
    monkeypatch.setattr(harden, "apply", lambda g: g)
    rep = fuzz.run(compile_spec(load_spec(SHIPPED)), n=5_000, chains=5, steps=5)
    assert rep.sanitizer_reports > 0
    assert "runtime error" in rep.sanitizer_text


def test_hardening_changes_no_valid_result(shipped):
    """On vectors inside the envelope the hardened step computes exactly what the proven one does."""
    spec = shipped.spec
    raw = ranges.analyse(ir.compile_graph(model.build_step(spec)))
    vec = make_vectors(shipped, 20_000, seed=5).ints
    a = emulator.run(raw, vec, with_errors=False)
    b = emulator.run(shipped.graph, vec, with_errors=False)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.d_index, b.d_index)
    assert np.array_equal(a.J_all, b.J_all)


def test_state_and_parameter_arithmetic_wraps_and_denominators_are_guarded(shipped):
    g = shipped.graph
    rep = harden.report(g)
    assert rep["wrapping"] > 0 and rep["guards"] > 0
    b = harden.guaranteed(g)
    for i, n in enumerate(g.nodes):
        if n.op == "div":               # every denominator sign-definite whatever RAM holds
            lo, hi = b[n.args[1]]
            assert lo > 0 or hi < 0, n
        if n.op in ("add", "sub", "neg") and not n.wraps:
            # the exact result over every operand value the RAM can hold stays in int32: no
            # overflow without the wrap (a sum may reach INT32_MIN or INT32_MAX exactly)
            p = qformat.plan(n, [g.nodes[a] for a in n.args])
            x = [harden._align(b[a], qf, qt) for a, (qf, qt) in zip(n.args, p["align"])]
            exact = {"add": (x[0][0] + x[1][0], x[0][1] + x[1][1]) if len(x) == 2 else None,
                     "sub": (x[0][0] - x[1][1], x[0][1] - x[1][0]) if len(x) == 2 else None,
                     "neg": (-x[0][1], -x[0][0])}[n.op]
            assert -(2 ** 31) <= exact[0] and exact[1] <= 2 ** 31 - 1, (i, n.op, n.binding, exact)


def test_a_guard_that_would_bind_on_a_valid_value_is_refused(shipped):
    g = shipped.graph
    i = next(k for k, n in enumerate(g.nodes) if n.op == "guard")
    gd, x = g.nodes[i], g.nodes[g.nodes[i].args[0]]
    tight = dataclasses.replace(gd, lo=x.interval[0] + 0.1 * (x.interval[1] - x.interval[0]))
    with pytest.raises(RangeError, match="must not bind"):
        qformat.lowering("guard").rule(tight, [x], i, None)


def test_init_saturates_a_bad_first_sample(shipped):
    v = np.array([-(2 ** 31), -1, 0, 2 ** 31 - 1], dtype=np.int64)
    st = fuzz.init_state_ints(shipped, v)["v_C_prev"]
    q = next(n.q for n in shipped.graph.nodes if n.op == "state" and n.name == "v_C_prev")
    lo, hi = shipped.spec.envelope.v_C
    assert st.min() >= round(lo * 2 ** q) and st.max() <= round(hi * 2 ** q)
