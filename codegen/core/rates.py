"""Rate partitioning (issue 9, DESIGN §8): one analysed step graph -> the ISR's step and the
slow task's update.

With ``rates.update_every`` N > 1 the model states the load estimator over a window of N
periods: the ISR accumulates and, at the window's end, leaves a snapshot in the state
(:func:`codegen.core.model._window`). This pass then moves every node by what it depends on:

* a node is *slow* when each leaf under it is a parameter, a constant or a state field
  the slow task reads (the snapshot, ``G_hat``); everything else is *fast*;
* slow nodes go to ``<spec>_update()``; a slow node that a fast node (or a step output)
  uses is *handed over*: the update stores it in the params struct, and in the step it
  becomes a ``param`` leaf with the same interval, Q format and error bound, so the step
  computes bit for bit what the single graph computes from the same values;
* the state the slow task owns (``G_hat <- G_f``) moves to the params struct with it.

The pass runs after range analysis and hardening: it changes where values are computed,
never how. Nothing is duplicated; N = 1 is not split.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from codegen.core import contract
from codegen.core.ir import LEAF_OPS, Graph, Node, dead_code, evolve


@dataclass(frozen=True)
class Split:
    step: Graph                     # <spec>_step(): the fast nodes; handed-over values are param leaves
    update: Graph                   # <spec>_update(): prologue_out = params field -> node
                                    # (the params struct's fields: codegen.emit.printer.param_fields)
    handover: dict[str, str]        # params field -> the binding it holds (e.g. k_R, G_hat <- G_f)


def _slow_flags(g: Graph, slow_state: set[str]) -> list[bool]:
    slow: list[bool] = []
    for n in g.nodes:
        if n.op in ("const", "param"):
            slow.append(True)
        elif n.op == "state":
            slow.append(n.name in slow_state)
        elif n.op in LEAF_OPS:        # inputs, the loop variable
            slow.append(False)
        else:
            slow.append(all(slow[a] for a in n.args))
    return slow


def split(g: Graph, slow_state: tuple[str, ...], update_owned: tuple[str, ...]) -> Split:
    """Partition ``g`` (analysed, hardened) into the step and the update (module docstring)."""
    slow = _slow_flags(g, set(slow_state))
    owned = {st: g.state_update[st] for st in update_owned}
    step_state = {st: src for st, src in g.state_update.items() if st not in owned}
    outputs = [k for k, v in g.prologue_out.items() if slow[v]
               and (k in contract.names(contract.DIAGNOSTICS) or k in step_state.values())]
    cut, copies = _cut(g, slow, outputs)
    names = _handover_names(g, cut, owned)
    step = _step_graph(g, slow, owned, step_state, outputs, names, copies)
    update, handover = _update_graph(g, slow, owned, cut, names)
    return Split(replace(step, update=update, handover=handover), update, handover)


def _cut(g: Graph, slow: list[bool], outputs: list[str]) -> tuple[list[int], set[int]]:
    """The slow nodes the step reads (operands of fast nodes, and slow step outputs), each
    handed over; a copy (x * 2^e keeping x's integer, free in the number format) stays in
    the step over its operand's hand-over. Returns (the cut, the copies)."""
    needed: set[int] = set()
    for i, n in enumerate(g.nodes):
        if not slow[i]:
            needed.update(a for a in n.args if slow[a])
    needed.update(g.prologue_out[k] for k in outputs)
    copies: set[int] = set()
    todo = [i for i in needed if g.nodes[i].op not in LEAF_OPS]
    cut_set: set[int] = set()
    while todo:
        i = todo.pop()
        n = g.nodes[i]
        a = g.number_format.alias_of(n, [g.nodes[a] for a in n.args])
        if a is not None:
            copies.add(i)
            if g.nodes[a].op not in LEAF_OPS:
                todo.append(a)
        else:
            cut_set.add(i)
    return sorted(cut_set), copies


def _handover_names(g: Graph, cut: list[int], owned: dict[str, str]) -> dict[int, str]:
    """The handed-over values' names: the state the update owns where it is stored at that
    state's Q, else the binding a node is the root of, else binding_k."""
    root_of = {v: k for k, v in g.prologue_out.items()}
    leaf_q = {n.name: n.q for n in g.nodes if n.op in LEAF_OPS and n.name}
    alias = {g.prologue_out[src]: st for st, src in owned.items()
             if g.nodes[g.prologue_out[src]].q == leaf_q.get(st)}
    names: dict[int, str] = {}
    for k, i in enumerate(cut):
        n = g.nodes[i]
        names[i] = alias.get(i) or root_of.get(i) or f"{n.binding or 'slow'}_{k}"
    return names


def _step_graph(g: Graph, slow, owned, step_state, outputs, names, copies) -> Graph:
    """The step: the fast nodes; each cut node becomes a param leaf."""
    step_roots = {k: v for k, v in g.prologue_out.items() if not slow[v]}
    new: list[Node] = []
    mapping: dict[int, int] = {}
    for i, n in enumerate(g.nodes):
        if i in names:
            new.append(Node("param", name=names[i], interval=n.interval, q=n.q, err=n.err, binding=n.binding))
        elif i in copies:
            new.append(evolve(n, args=tuple(mapping[a] for a in n.args)))
        elif n.op == "state" and n.name in owned:
            continue                                  # the slow task's own state lives in params
        elif slow[i] and n.op not in LEAF_OPS:
            continue
        else:
            new.append(evolve(n, args=tuple(mapping[a] for a in n.args)))
        mapping[i] = len(new) - 1
    step = Graph(tuple(new), {k: mapping[v] for k, v in {**step_roots, **{k: g.prologue_out[k] for k in outputs}}.items()},
                 {u: {k: mapping[v] for k, v in p.items()} for u, p in g.candidate_out.items()},
                 g.duty_set, step_state, g.leaf_intervals, g.docs, window=g.window, cost_shift=g.cost_shift,
                 number_format=g.number_format)
    return dead_code(step)


def _update_graph(g: Graph, slow, owned, cut, names) -> tuple[Graph, dict[str, str]]:
    """The update: the slow nodes, storing the handed-over values and its own state. Returns
    (its graph, params field -> the binding it hands over)."""
    upd_nodes: list[Node] = []
    umap: dict[int, int] = {}
    for i, n in enumerate(g.nodes):
        if not slow[i]:
            continue
        if n.op == "state" and n.name in owned:
            n = evolve(n, op="param")                 # G_hat: read from and written to the params struct
        upd_nodes.append(evolve(n, args=tuple(umap[a] for a in n.args), variant=False, table=False))
        umap[i] = len(upd_nodes) - 1
    root_of = {v: k for k, v in g.prologue_out.items()}
    out = {names[i]: umap[i] for i in cut}
    handover = {names[i]: root_of.get(i, g.nodes[i].binding or "") for i in cut}
    for st, src in owned.items():
        if st not in out:
            out[st] = umap[g.prologue_out[src]]
            handover[st] = src
    update = dead_code(Graph(tuple(upd_nodes), out, {}, (), {}, g.leaf_intervals, g.docs, number_format=g.number_format))
    # dead_code keeps every leaf: the update's interface is the leaves it reads
    used = {a for n in update.nodes for a in n.args} | set(update.prologue_out.values())
    keep = [i for i, n in enumerate(update.nodes) if n.op not in LEAF_OPS or i in used]
    remap = {old: k for k, old in enumerate(keep)}
    update = update.remap([evolve(update.nodes[i], args=tuple(remap[a] for a in update.nodes[i].args)) for i in keep],
                          remap)
    return update, handover

