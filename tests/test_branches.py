"""codegen.core.branches: a flag's selects whose arms are whole subgraphs become an if/else."""
from __future__ import annotations

import re

from codegen.core import branches
from codegen.core.ir import prologue_nodes
from codegen.timing import audit


def _uses(g):
    uses = {}
    for k, n in enumerate(g.nodes):
        for pos, a in enumerate(n.args):
            uses.setdefault(a, []).append((k, pos))
    return uses


def test_the_delay_compensation_branches_on_u_prev_and_its_arms_are_exclusive(comp):
    g = comp.graph
    found = branches.find(g, prologue_nodes(g))
    by_flag = {g.nodes[b.cond].name: b for b in found}
    b = by_flag["u_prev"]
    # (off_last_next: whether the period under way ends off, 1 for u_prev = 1; lambda_di_k reads
    # the current after the off interval of the period under way)
    assert [g.nodes[s].binding for s in b.selects] == ["off_last_next", "i_L_dc", "v_C_dc", "i_D_avg_dc",
                                                      "lambda_di_k"]
    assert len(b.then) >= 20 and len(b.other) >= 20 and not set(b.then) & set(b.other)
    outs = branches.outputs(g)
    uses = _uses(g)
    for arm, pos in ((b.then, 1), (b.other, 2)):
        assert not set(arm) & outs
        for i in arm:          # every use is the arm's own, or a select on the flag taking it in this position
            assert all(k in arm or (k in b.selects and p == pos) for k, p in uses[i]), g.nodes[i]
    assert len(found) >= 2          # the locator's levels branch on their CCM/DCM test too


def test_the_schedule_is_a_topological_order_with_each_branch_as_one_unit(comp):
    g = comp.graph
    order = prologue_nodes(g)
    found = branches.find(g, order)
    sched = branches.schedule(g, order, found)
    done: set[int] = set()
    inside = set(order)
    for item in sched:
        members = sorted(item.members()) if isinstance(item, branches.Branch) else [item]
        for m in members:
            for a in g.nodes[m].args:
                assert a not in inside or a in done or a in members, (m, a)
        done.update(members)
    assert done == inside


def test_an_arm_node_an_output_reads_stays_outside(comp, monkeypatch):
    g = comp.graph
    b = next(b for b in branches.find(g, prologue_nodes(g)) if g.nodes[b.cond].name == "u_prev")
    kept = b.then[-1]                              # make the then arm's last node an output
    real = branches.outputs
    monkeypatch.setattr(branches, "outputs", lambda gr: real(gr) | {kept})
    b2 = next(x for x in branches.find(g, prologue_nodes(g)) if g.nodes[x.cond].name == "u_prev")
    assert kept not in b2.then and len(b2.then) < len(b.then)


def test_the_c_computes_one_arm_and_the_audit_charges_the_longer(comp):
    c = comp.files["pmlkboostevm.c"]
    assert re.search(r"if \(\(int32_t\)s->u_prev != INT32_C\(0\)\) \{   /\* only the arm the flag picks", c)
    g = comp.graph
    found = branches.find(g, prologue_nodes(g))
    model = audit.load_target("c28x")
    consts = {i for i, n in enumerate(g.nodes) if n.op == "const"}
    saved = sum(min(audit.cycles_of(model, g, b.then, consts), audit.cycles_of(model, g, b.other, consts))
                for b in found)
    assert saved > 300                            # the shorter arms are off the worst path
