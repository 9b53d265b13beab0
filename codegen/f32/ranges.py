"""Range analysis in float32: interval arithmetic over the envelope -> a proven round-off
bound per node, and the proof that nothing overflows, divides by a float that may be zero,
or turns NaN.

For every node ``interval`` bounds its real value over the whole envelope (the inputs are
saturated to it first) and ``err`` bounds |float32 - real|: each operation's rule (codegen.f32.float32)
adds its rounding, U = 2^-24 of the result's magnitude (round to nearest even) plus the flush
of a denormal (2^-126), to what its operands carry. A node whose interval widened by its
bound leaves half of FLT_MAX is refused: then no sum or product of two in-envelope values
can overflow. ``q`` stays None: float32 has no per-node format.
"""
from __future__ import annotations

from dataclasses import replace

from codegen.core.ir import Graph, Node, evolve
from codegen.core.ops import describe, magnitude
from codegen.errors import RangeError
from codegen.f32 import float32 as F

HEADROOM = F.FLT_MAX / 2


def analyse(g: Graph, fmt: F.F32Format) -> Graph:
    """Every node's interval and round-off bound, and the format stamped on the graph."""
    nodes: list[Node] = []
    for i, n in enumerate(g.nodes):
        if n.op in ("input", "state", "param", "loopvar"):
            iv, err = _leaf_rule(g, n)
        else:
            lo = F.lowering(n.op)
            a = [nodes[j] for j in n.args]
            iv, err = lo.rule(fmt, n, a, i, _floor(nodes, n.args[1])) if lo.divides else lo.rule(fmt, n, a, i)
        if not magnitude(iv) + err < HEADROOM:
            raise RangeError(f"{describe(n, i)}: |value| <= {magnitude(iv) + err:.6g} leaves float32's range",
                             node=describe(n, i))
        nodes.append(evolve(n, interval=(float(iv[0]), float(iv[1])), q=None, err=float(err)))
    return replace(g, nodes=tuple(nodes), number_format=fmt)


def _floor(nodes: list[Node], k: int) -> float | None:
    """max(c, x) with a constant c > 0: its float is >= f32(c) and its real value >= c."""
    n = nodes[k]
    if n.op != "max":
        return None
    cs = [nodes[a].value for a in n.args if nodes[a].op == "const" and nodes[a].value > 0]
    return min(min(cs), F.f32(min(cs))) if cs else None


def _leaf_rule(g: Graph, n: Node):
    """A leaf's interval is the spec's; it holds a float32 exactly (its error is the input's,
    0). The duty d is the float32 nearest each duty of D."""
    if n.name not in g.leaf_intervals:
        raise RangeError(f"no interval for {n.op} {n.name}")
    iv = g.leaf_intervals[n.name]
    if n.op != "loopvar":
        return iv, 0.0
    return iv, max(abs(d - F.f32(d)) for d in g.duty_set)
