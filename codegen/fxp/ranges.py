"""Range analysis: interval arithmetic over the envelope -> a Q format per node -> error bounds.

For every node: ``interval`` bounds its real value over the whole envelope (inputs are
saturated to it first), ``q`` is the most fractional bits with which that interval (plus
the fixed-point error) fits an int32, so no intermediate can overflow, and ``err`` bounds
|fixed - real| (the "proven error bound" verification uses to recognise near-ties).
"""
from __future__ import annotations

import math
from dataclasses import replace

from codegen.core.ir import Graph, Node, evolve, payload_q  # noqa: F401  (payload_q: its home is core.ir)
from codegen.core.ops import describe as _describe
from codegen.core.ops import magnitude as _mag
from codegen.errors import RangeError
from codegen.fxp import fixed as F
from codegen.fxp import qformat


def state_writer_q(g: Graph, name: str) -> int | None:
    """Q format of the value a state variable is updated with (None: the decision u)."""
    src = g.state_update[name]
    if src == "d":
        return next(n.q for n in g.nodes if n.op == "loopvar")
    if src in g.prologue_out:
        return g.nodes[g.prologue_out[src]].q
    if src in next(iter(g.candidate_out.values())):
        return payload_q(g, src)
    return None


def analyse(g: Graph) -> Graph:
    """Range analysis to a fixed point: each state variable is stored in the Q format of the
    value that updates it, so that a store never rounds; each product whose every use
    shifts it right is formed directly in the coarser format (see :func:`mul_demotions`)."""
    leaf_q: dict[str, int] = {"u_prev": 0}
    mul_q: dict[int, int] = {}
    for _ in range(32):
        out = _analyse_once(g, leaf_q, mul_q)
        want = {k: state_writer_q(out, k) for k in g.state_update}
        want = {k: v for k, v in want.items() if v is not None}
        want["u_prev"] = 0
        demote = mul_demotions(out)
        if all(leaf_q.get(k) == v for k, v in want.items()) and not demote:
            return out
        leaf_q.update(want)
        mul_q.update(demote)
    raise RangeError("internal: Q formats did not settle")


def mul_demotions(g: Graph) -> dict[int, int]:
    """Products consumed only by additions/min/max that align them to a coarser Q: forming
    the product at that Q directly is bit-identical (floor(floor(x/2^a)/2^b) = floor(x/2^(a+b)))
    and saves the shift. No further than a 64-bit product's shift goes (F.MAX_PRODUCT_SHIFT):
    a product many orders below its consumer's LSB is formed finer and aligned there."""
    roots = set(g.roots())
    need: dict[int, int] = {}
    blocked: set[int] = set()
    for n in g.nodes:
        for a in n.args:
            if qformat.lowering(n.op).aligns_operands:
                need[a] = max(need.get(a, -999), n.q)
            else:
                blocked.add(a)
    out = {}
    for i, n in enumerate(g.nodes):
        if n.op == "mul" and i in need and i not in blocked and i not in roots:
            q = max(need[i], sum(g.nodes[a].q for a in n.args) - F.MAX_PRODUCT_SHIFT)   # _mul_rule's limit
            if q < n.q:
                out[i] = q
    return out


def _analyse_once(g: Graph, leaf_q: dict[str, int], mul_q: dict[int, int]) -> Graph:
    nodes: list[Node] = []
    for i, n in enumerate(g.nodes):
        if n.op in ("input", "state", "param", "loopvar"):
            iv, q, err = _leaf_rule(g, n, leaf_q)
        else:
            rule = qformat.lowering(n.op).rule
            a = [nodes[j] for j in n.args]
            iv, q, err = rule(n, a, i, mul_q.get(i))
            # headroom for the error bound: where it does not fit, give up fractional bits
            while not _fits(n, iv, q, err) and q > F.Q_MIN_SHED and qformat.lowering(n.op).sheds_bits:
                iv, q, err = rule(n, a, i, q - 1)
        fixed_mag = qformat.fixed_magnitude(n, iv, err)
        if fixed_mag * 2.0 ** q > F.INT32_MAX:
            q_lowest = F.Q_MIN_SHED if qformat.lowering(n.op).sheds_bits else q     # the coarsest it may shed to
            raise RangeError(f"{_describe(n, i)}: |value| <= {fixed_mag:.6g} does not fit IQ{q}", node=_describe(n, i),
                             excess_bits=max(1, math.ceil(math.log2(fixed_mag * 2.0 ** q_lowest / F.INT32_MAX))))
        nodes.append(evolve(n, interval=(float(iv[0]), float(iv[1])), q=int(q), err=float(err)))
    return replace(g, nodes=tuple(nodes), number_format=qformat.Q)


def _leaf_rule(g: Graph, n: Node, leaf_q: dict[str, int]):
    """A leaf's interval is the spec's; a state variable is stored at its writer's Q."""
    if n.name not in g.leaf_intervals:
        raise RangeError(f"no interval for {n.op} {n.name}")
    iv = g.leaf_intervals[n.name]
    q = leaf_q.get(n.name, F.fitq(_mag(iv))) if n.op == "state" else F.fitq(_mag(iv))
    if n.op != "loopvar":
        return iv, q, 0.0
    q = min(q, F.Q_RATIO)
    return iv, q, max(abs(dv - F.quantise(dv, q) * 2.0 ** -q) for dv in g.duty_set)


def _fits(n: Node, iv, q: int, err: float) -> bool:
    return qformat.fixed_magnitude(n, iv, err) * 2.0 ** q <= F.INT32_MAX


def payload_err(g: Graph, name: str) -> float:
    return max(g.nodes[p[name]].err + F.shift_loss(g.nodes[p[name]].q, payload_q(g, name))
               for p in g.candidate_out.values())
