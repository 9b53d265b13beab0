"""IR passes: folding, CSE, hoisting, range analysis."""
from dataclasses import replace

import pytest

from codegen.core import ir
from codegen.errors import RangeError
from codegen.fxp import qformat, ranges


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


def test_cse_merges_commutative_operands_and_keeps_the_roots_and_their_values():
    """(x*y + y*x) - (x*y): CSE makes one product (operands sorted), and the graph means the same."""
    nodes = (ir.Node("input", name="x"), ir.Node("input", name="y"),
             ir.Node("mul", (0, 1)), ir.Node("mul", (1, 0)), ir.Node("add", (2, 3)),
             ir.Node("mul", (0, 1)), ir.Node("sub", (4, 5)))
    g = ir.Graph(nodes, {"r": 6, "p": 5}, {}, (), {}, {"x": (-2.0, 3.0), "y": (0.5, 4.0)})
    m = ir.cse(g)
    assert [n.op for n in m.nodes] == ["input", "input", "mul", "add", "sub"]
    prod = m.nodes.index(next(n for n in m.nodes if n.op == "mul"))
    assert m.nodes[prod + 1].args == (prod, prod)            # x*y + y*x became p + p
    assert m.prologue_out == {"r": 4, "p": prod}              # the roots follow their nodes

    def real(graph, x, y):
        v = []
        for n in graph.nodes:
            v.append({"x": x, "y": y}.get(n.name) if n.op == "input" else
                     ir.ops.op(n.op).fold(n, [v[a] for a in n.args]))
        return {k: v[i] for k, i in graph.prologue_out.items()}
    for x, y in ((1.5, 2.0), (-2.0, 0.5), (3.0, 4.0)):
        assert real(m, x, y) == real(g, x, y)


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
        assert qformat.fixed_magnitude(n, n.interval, n.err) * 2 ** n.q <= 2 ** 31 - 1


def test_fixed_magnitude_uses_the_bounds_by_construction():
    """ratio01 and tanh lie in [0, 1] / [-1, 1]; sat within its bounds; others: |interval| + err."""
    assert qformat.fixed_magnitude(ir.Node("ratio01", (0, 1)), (0.0, 1.0), 0.5) == 1.0
    assert qformat.fixed_magnitude(ir.Node("tanh", (0,)), (-1.0, 1.0), 0.1) == 1.0
    assert qformat.fixed_magnitude(ir.Node("sat", (0,), lo=-2.0, hi=3.0), (-2.0, 3.0), 0.5) == 3.0
    assert qformat.fixed_magnitude(ir.Node("sat", (0,), lo=-20.0, hi=30.0), (-2.0, 3.0), 0.5) == 3.5
    assert qformat.fixed_magnitude(ir.Node("add", (0, 1)), (-4.0, 3.0), 0.25) == 4.25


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


def test_no_product_by_zero_survives_folding(comp):
    """A weight the spec sets to 0 (lambda_dd) leaves products by 0 in the sympy model: folded
    to 0 and dropped from the sums, they cost nothing in the C."""
    g = comp.graph
    zero = {i for i, n in enumerate(g.nodes) if n.op == "const" and n.value == 0.0}
    assert not [n for n in g.nodes if n.op == "mul" and set(n.args) & zero]
    assert not [n for n in g.nodes if n.op in ("add", "sub") and n.args[1] in zero]
    assert not [n for n in g.nodes if n.op == "add" and n.args[0] in zero]
    assert "mpy_hi(INT32_C(0)," not in comp.files["pmlkboostevm.c"]


def test_a_binding_a_zero_weight_leaves_unread_is_not_emitted(tmp_path):
    """w_v: 0 folds the voltage term out of the locator's slope: the diode-charge coefficients
    it alone read are named bindings no output reads. They are not emitted (they were, and
    gcc -Werror refused the unused variables), and the step still compiles and loads."""
    from codegen.check.hostbuild import build_host
    from codegen.pipeline import compile_spec
    from tests.conftest import edited_spec
    comp = compile_spec(edited_spec(controller__weights__w_v=0.0), with_pinn=False)
    src = comp.files["pmlkboostevm.c"]
    assert "loc0_u0_d1 =" not in src
    assert "loc0_u0_d1" in comp.graph.prologue_out          # still a binding of the IR
    build_host(comp, tmp_path)
