"""Range analysis: interval arithmetic over the envelope -> a Q format per node -> error bounds.

For every node: ``interval`` bounds its real value over the whole envelope (inputs are
saturated to it first), ``q`` is the most fractional bits with which that interval (plus
the fixed-point error) fits an int32, so no intermediate can overflow, and ``err`` bounds
|fixed - real| (the "proven error bound" verification uses to recognise near-ties).
"""
from __future__ import annotations

import math
from dataclasses import replace

from . import fixed as F
from .errors import RangeError
from .ir import Graph, Node, evolve


def _mag(iv) -> float:
    return max(abs(iv[0]), abs(iv[1]))


def _describe(n: Node, i: int) -> str:
    return f"node %{i} ({n.name or n.op})"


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
    and saves the shift."""
    roots = set(g.roots())
    need: dict[int, int] = {}
    blocked: set[int] = set()
    for n in g.nodes:
        for a in n.args:
            if n.op in ("add", "sub", "min", "max", "neg"):
                need[a] = max(need.get(a, -999), n.q)
            else:
                blocked.add(a)
    return {i: need[i] for i, n in enumerate(g.nodes)
            if n.op == "mul" and i in need and i not in blocked and i not in roots and need[i] < n.q}


def _analyse_once(g: Graph, leaf_q: dict[str, int], mul_q: dict[int, int]) -> Graph:
    nodes: list[Node] = []
    for i, n in enumerate(g.nodes):
        a = [nodes[j] for j in n.args]
        if n.op == "const":
            iv = (n.value, n.value)
            q = F.fitq(abs(n.value))
            err = abs(n.value - F.quantise(n.value, q) * 2.0 ** -q)
        elif n.op in ("input", "state", "param", "loopvar"):
            if n.name not in g.leaf_intervals:
                raise RangeError(f"no interval for {n.op} {n.name}")
            iv = g.leaf_intervals[n.name]
            q = leaf_q.get(n.name, F.fitq(_mag(iv))) if n.op == "state" else F.fitq(_mag(iv))
            if n.op == "loopvar":
                q = min(q, F.Q_RATIO)
                err = max(abs(dv - F.quantise(dv, q) * 2.0 ** -q) for dv in g.duty_set)
            else:
                err = 0.0
        else:
            iv, q, err = _rule(n, a, i, mul_q.get(i))
            # headroom for the error bound: where it does not fit, give up fractional bits
            while not _fits(n, iv, q, err) and q > -8 and n.op in ("add", "sub", "mul", "div"):
                iv, q, err = _rule(n, a, i, q - 1)
        fixed_mag = _fixed_mag(n, iv, err)
        if fixed_mag * 2.0 ** q > F.INT32_MAX:
            raise RangeError(f"{_describe(n, i)}: |value| <= {fixed_mag:.6g} does not fit IQ{q}")
        nodes.append(evolve(n, interval=(float(iv[0]), float(iv[1])), q=int(q), err=float(err)))
    return replace(g, nodes=tuple(nodes))


def _fixed_mag(n: Node, iv, err: float) -> float:
    """Bound on |fixed value|: the real interval widened by the error bound, except where
    the value is bounded by construction."""
    if n.op in ("ratio01", "tanh"):    # the guarded quotient and tanh lie in [-1, 1]
        return 1.0
    if n.op == "sat":              # a saturated value lies within its bounds
        return min(_mag(iv) + err, max(abs(n.lo), abs(n.hi)))
    return _mag(iv) + err


def _fits(n: Node, iv, q: int, err: float) -> bool:
    return _fixed_mag(n, iv, err) * 2.0 ** q <= F.INT32_MAX


def _rule(n: Node, a: list[Node], i: int, q_forced: int | None = None):
    op = n.op
    if op in ("add", "sub"):
        x, y = a
        if op == "add":
            iv = (x.interval[0] + y.interval[0], x.interval[1] + y.interval[1])
        else:
            iv = (x.interval[0] - y.interval[1], x.interval[1] - y.interval[0])
        q = min(F.fitq(_mag(iv) + x.err + y.err), F.fitq(_mag(x.interval) + x.err),
                F.fitq(_mag(y.interval) + y.err), max(x.q, y.q), 99 if q_forced is None else q_forced)
        err = x.err + y.err + F.shift_loss(x.q, q) + F.shift_loss(y.q, q)
        return iv, q, err
    if op == "neg":
        (x,) = a
        return (-x.interval[1], -x.interval[0]), x.q, x.err
    if op == "mul":
        x, y = a
        p = [x.interval[k] * y.interval[m] for k in (0, 1) for m in (0, 1)]
        iv = (min(p), max(p))
        if n.args[0] == n.args[1]:      # a square is never negative
            lo_abs = 0.0 if x.interval[0] <= 0 <= x.interval[1] else min(abs(v) for v in x.interval)
            iv = (lo_abs ** 2, _mag(x.interval) ** 2)
        ma, mb = _mag(x.interval) + x.err, _mag(y.interval) + y.err
        q = min(F.fitq(ma * mb), x.q + y.q)
        if q_forced is not None:
            q = min(q, q_forced)
        s = x.q + y.q - q
        if not 0 <= s <= 62:
            raise RangeError(f"{_describe(n, i)}: product shift {s} out of range")
        return iv, q, F.err_mul(ma, mb, x.err, y.err, q, s)
    if op == "div":
        x, y = a
        if y.interval[0] - y.err <= 0 <= y.interval[1] + y.err:
            raise RangeError(f"{_describe(n, i)}: cannot prove the denominator "
                             f"(in [{y.interval[0]:.6g}, {y.interval[1]:.6g}]) is never zero")
        qs = [x.interval[k] / y.interval[m] for k in (0, 1) for m in (0, 1)]
        iv = (min(qs), max(qs))
        den_min = min(abs(y.interval[0]), abs(y.interval[1]))
        mq = (_mag(x.interval) + x.err) / (den_min - y.err)
        q = min(F.fitq(mq), x.q - y.q + F.DIV_SHIFT_MAX, 99 if q_forced is None else q_forced)
        s = q + y.q - x.q
        en = x.err + (F.shift_loss(x.q, x.q + s) if s < 0 else 0.0)
        return iv, q, F.err_div(mq, den_min, en, y.err, q)
    if op == "ratio01":
        x, y = a
        if x.interval[0] < 0 or y.interval[0] - y.err <= 0:
            raise RangeError(f"{_describe(n, i)}: ratio01 needs a numerator >= 0 and a denominator > 0")
        qc = min(x.q, y.q)
        en, em = x.err + F.shift_loss(x.q, qc), y.err + F.shift_loss(y.q, qc)
        e = F.err_div(1.0, y.interval[0], en, em, F.Q_RATIO)
        return (0.0, 1.0), F.Q_RATIO, min(1.0, e)
    if op in ("min", "max"):
        x, y = a
        fn = min if op == "min" else max
        iv = (fn(x.interval[0], y.interval[0]), fn(x.interval[1], y.interval[1]))
        q = min(x.q, y.q)
        err = max(x.err + F.shift_loss(x.q, q), y.err + F.shift_loss(y.q, q))
        return iv, q, err
    if op == "tanh":
        (x,) = a
        if x.q < F.TANH_STEP_BITS:
            raise RangeError(f"{_describe(n, i)}: tanh input IQ{x.q} has fewer than {F.TANH_STEP_BITS} fraction bits")
        return (math.tanh(x.interval[0]), math.tanh(x.interval[1])), F.Q_TANH, x.err + F.TANH_ERR
    if op == "sat":
        (x,) = a
        lo, hi = max(x.interval[0], n.lo), min(x.interval[1], n.hi)
        if lo > hi:   # the operand lies wholly outside the bounds
            lo = hi = n.lo if x.interval[1] < n.lo else n.hi
        return (lo, hi), x.q, x.err + 2.0 ** -x.q
    raise RangeError(f"internal: no range rule for op {op}")


def payload_q(g: Graph, name: str) -> int:
    """The Q format of an arg-min payload: the coarsest of the candidates' formats."""
    return min(g.nodes[p[name]].q for p in g.candidate_out.values())


def payload_err(g: Graph, name: str) -> float:
    return max(g.nodes[p[name]].err + F.shift_loss(g.nodes[p[name]].q, payload_q(g, name))
               for p in g.candidate_out.values())
