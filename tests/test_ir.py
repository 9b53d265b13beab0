"""IR passes: folding, CSE, hoisting, range analysis."""
from dataclasses import replace

import pytest

from codegen import ir, ranges
from codegen.errors import RangeError


@pytest.fixture(scope="module")
def raw(comp):
    return ir.lower(comp.program)


def test_constant_folding_leaves_no_constant_operation(raw):
    g = ir.fold_constants(raw)
    for n in g.nodes:
        if n.op not in ir.LEAF_OPS:
            assert not all(g.nodes[a].op == "const" for a in n.args), n


def test_cse_merges_duplicates(raw):
    folded = ir.fold_constants(raw)
    merged = ir.cse(folded)
    assert len(merged.nodes) < len(folded.nodes)
    keys = [n.key() for n in merged.nodes]
    assert len(keys) == len(set(keys))


def test_hoisting_keeps_only_candidate_dependent_work_in_the_loops(comp):
    g = comp.graph
    d = next(i for i, n in enumerate(g.nodes) if n.op == "loopvar")

    dep: list[bool] = []
    for k, n in enumerate(g.nodes):
        dep.append(k == d or any(dep[a] for a in n.args))

    def depends_on_d(i):
        return dep[i]
    for u_ in (0, 1):
        body = ir.loop_body(g, u_)
        assert body and all(depends_on_d(i) for i in body)
    assert all(not depends_on_d(i) for i in ir.prologue_nodes(g))
    # the d-independent parts of the cost (lambda_u term, i_L_ref, d_ss) are in the prologue
    names = {g.nodes[i].name for i in ir.prologue_nodes(g)}
    assert {"d_ss", "i_L_ref", "G_f", "b_v"} <= names


def test_every_node_has_an_interval_that_fits_its_q(comp):
    for n in comp.graph.nodes:
        assert n.q is not None and n.interval is not None and n.err is not None
        mag = max(abs(n.interval[0]), abs(n.interval[1])) + n.err
        if n.op == "ratio01":       # guarded quotient: in [0, 1] by construction
            mag = 1.0
        elif n.op == "sat":         # clamped: within its bounds by construction
            mag = min(mag, max(abs(n.lo), abs(n.hi)))
        assert mag * 2 ** n.q <= 2 ** 31 - 1


def test_range_analysis_refuses_a_possible_division_by_zero(comp):
    g = comp.graph
    i = next(k for k, n in enumerate(g.nodes) if n.op == "div")
    den = g.nodes[i].args[1]
    leaf = next(k for k, n in enumerate(g.nodes) if n.op == "input" and n.name == "v_C")
    nodes = list(g.nodes)
    nodes[i] = replace(nodes[i], args=(nodes[i].args[0], leaf))   # v_C's raw range includes 0
    bad = replace(g, nodes=tuple(nodes))
    with pytest.raises(RangeError, match="denominator"):
        ranges.analyse(bad)
    assert den != leaf


def test_dump_lists_every_node(comp):
    text = ir.dump(comp.graph)
    assert text.count("\n%") == len(comp.graph.nodes)
    assert all(f"Q{n.q}" in text for n in comp.graph.nodes)
    assert "loop u=0" in text and "loop u=1" in text and "prologue" in text
