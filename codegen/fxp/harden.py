"""Hardening: no undefined behaviour in the generated C, whatever its RAM holds.

Range analysis (:mod:`codegen.fxp.ranges`) proves every value's interval *given* that the
inputs, the state and the parameters lie in theirs. The step saturates its measurements
first, but the state and parameter structs are read as they are: a RAM upset, a bad
first sample or a torn hand-over can put any bit pattern there. This pass, the last on
the analysed graph, makes the C defined for every bit pattern, without changing a single
result for values inside the envelope:

* it computes, for every node, the bounds of its int32 value that hold for *any* leaf
  bits (:func:`guaranteed`);
* an ``add``/``sub``/``neg`` whose exact result could leave int32 is marked ``wraps``:
  the C forms it through ``uint32_t`` (modulo 2^32, as the C28x's ADDL does, no extra
  cycle), and the emulator wraps the same way;
* an operand of ``div`` or ``ratio01`` that could be zero, of the wrong sign or large
  enough to overflow the quotient is clamped by a ``guard`` to its proven interval
  widened by its error bound: on every valid value the guard is the identity (its
  range rule refuses to bind), on a corrupted one it bounds the division;
* a ``tanh`` whose input could be INT32_MIN (``-x`` would overflow) is guarded likewise.

Multiplications need nothing: the product is formed in int64 and wrapped.
"""
from __future__ import annotations

from codegen.core import contract, ops
from codegen.core.ir import Graph, Node, evolve
from codegen.errors import PecgenError
from codegen.fxp import fixed as F
from codegen.fxp import qformat

Bounds = tuple[int, int]
FULL: Bounds = (F.INT32_MIN, F.INT32_MAX)


def _fits(b: Bounds) -> bool:
    return F.INT32_MIN <= b[0] and b[1] <= F.INT32_MAX


def _align(b: Bounds, qf: int, qt: int) -> Bounds:
    """Bounds of ``F.align``: a floor shift right, or a wrapping shift left."""
    if qf > qt:
        return b[0] >> (qf - qt), b[1] >> (qf - qt)
    if qf < qt:
        out = (b[0] << (qt - qf), b[1] << (qt - qf))
        return out if _fits(out) else FULL
    return b


def _clamp(b: Bounds, lo: int, hi: int) -> Bounds:
    return min(max(b[0], lo), hi), max(min(b[1], hi), lo)


def _trunc_div(a: int, b: int) -> int:
    q = abs(a) // abs(b)
    return -q if (a < 0) != (b < 0) else q


def _quotient(num: Bounds, den: Bounds) -> Bounds | None:
    """Bounds of trunc(num / den) for a sign-definite den, else None."""
    if den[0] <= 0 <= den[1]:
        return None
    qs = [_trunc_div(a, b) for a in num for b in den]
    return min(qs), max(qs)


def _leaf(n: Node) -> Bounds:
    return qformat.Q.value_range(contract.kind_of(n.name)) if n.op in ("state", "input", "param") else FULL


def _rule(n: Node, args: list[Node], b: list[Bounds]) -> tuple[Bounds, bool]:
    """(guaranteed bounds of n's int32 value, whether its C must wrap) for operand bounds b."""
    p = qformat.plan(n, args)
    if n.op in ("sat", "guard"):
        return _clamp(b[0], p["lo"], p["hi"]), False
    if n.op in ("add", "sub", "neg", "min", "max"):
        x = [_align(bi, qf, qt) for bi, (qf, qt) in zip(b, p["align"])]
        exact = {"add": lambda: (x[0][0] + x[1][0], x[0][1] + x[1][1]),
                 "sub": lambda: (x[0][0] - x[1][1], x[0][1] - x[1][0]),
                 "neg": lambda: (-x[0][1], -x[0][0]),
                 "min": lambda: (min(x[0][0], x[1][0]), min(x[0][1], x[1][1])),
                 "max": lambda: (max(x[0][0], x[1][0]), max(x[0][1], x[1][1]))}[n.op]()
        return (exact, False) if _fits(exact) else (FULL, True)
    if n.op == "mul":
        if "pow2" in p:
            k, e = p["pow2"]
            return _align(b[k], p["shift"], e), False
        corners = [x * y for x in b[0] for y in b[1]]
        out = (min(corners) >> p["shift"], max(corners) >> p["shift"])
        return (out if _fits(out) else FULL), False
    if n.op == "div":
        s = p["shift"]
        num = (b[0][0] << s, b[0][1] << s) if s >= 0 else (b[0][0] >> -s, b[0][1] >> -s)
        q = _quotient(num, b[1])
        return (q if q is not None and _fits(q) else FULL), False
    if n.op == "dot":                    # the C accumulates in uint32_t: it wraps, never overflows
        terms = [sorted((x * w >> 32) for x in bi) for w, bi in zip(p["w"], b)]
        out = (sum(t[0] for t in terms), sum(t[1] for t in terms))
        return (out if _fits(out) else FULL), False
    if n.op == "ratio01":
        return (0, 1 << F.Q_RATIO), False
    if n.op == "ge":
        return (0, qformat.ONE), False
    if n.op == "select":
        x = [_align(bi, qf, qt) for bi, (qf, qt) in zip(b, p["align"])]
        return (min(x[1][0], x[2][0]), max(x[1][1], x[2][1])), False
    if n.op == "tanh":
        return (-(1 << F.Q_TANH), 1 << F.Q_TANH), False
    raise PecgenError(f"internal: harden has no rule for operation {n.op!r}")


def _valid_bounds(n: Node) -> tuple[float, float]:
    """The real interval a valid fixed value of n lies in: proven interval widened by the error."""
    return n.interval[0] - n.err, n.interval[1] + n.err


def _needs_guard(n: Node, args: list[Node], b: list[Bounds]) -> list[int]:
    """Operand positions of n that must be guarded for n's C to be defined."""
    p = qformat.plan(n, args) if n.op in ("div", "ratio01") else None
    if n.op == "ratio01":
        x = [_align(bi, qf, qt) for bi, (qf, qt) in zip(b, p["align"])]
        return [k for k, ok in enumerate((x[0][0] >= 0, x[1][0] > 0)) if not ok]
    if n.op == "div":       # first a sign-definite denominator, then a quotient that fits
        if b[1][0] <= 0 <= b[1][1]:
            return [1]
        return [] if _div_ok(b[0], b[1], p["shift"]) else [1, 0]
    if n.op == "tanh":
        return [0] if b[0][0] == F.INT32_MIN else []
    return []


def _div_ok(num: Bounds, den: Bounds, s: int) -> bool:
    shifted = (num[0] << s, num[1] << s) if s >= 0 else (num[0] >> -s, num[1] >> -s)
    q = _quotient(shifted, den)
    return q is not None and F.INT32_MIN < q[0] and q[1] <= F.INT32_MAX


def _guard(x: Node, xi: int, consumer: Node) -> Node:
    """x clamped to its proven interval widened by its error bound (identity on valid values)."""
    lo, hi = _valid_bounds(x)
    return Node("guard", (xi,), lo=lo, hi=hi, binding=consumer.binding, variant=x.variant,
                interval=x.interval, q=x.q, err=x.err)


def guaranteed(g: Graph) -> list[Bounds]:
    """Bounds of every node's int32 value that hold for any bits in the leaves."""
    out: list[Bounds] = []
    for n in g.nodes:
        out.append(_node_bounds(g, n, out))
    return out


def _node_bounds(g: Graph, n: Node, b: list[Bounds]) -> Bounds:
    if n.op == "const":
        v = qformat.plan(n, [])["int"]
        return v, v
    if n.op == "loopvar":
        ints = [F.quantise(d, n.q) for d in g.duty_set]
        return min(ints), max(ints)
    if n.op in ("input", "state", "param"):
        return _leaf(n)
    return _rule(n, [g.nodes[a] for a in n.args], [b[a] for a in n.args])[0]


def apply(g: Graph) -> Graph:
    """Mark the wrapping additions and insert the guards (see the module docstring)."""
    new: list[Node] = []
    bounds: list[Bounds] = []
    mapping: dict[int, int] = {}

    def push(node: Node, bd: Bounds) -> int:
        new.append(node)
        bounds.append(bd)
        return len(new) - 1

    for i, n in enumerate(g.nodes):
        args = tuple(mapping[a] for a in n.args)
        n = evolve(n, args=args)
        if n.op in ("const", "loopvar", "input", "state", "param"):
            mapping[i] = push(n, _node_bounds(g, n, bounds))
            continue
        guarded: set[int] = set()
        while ks := _needs_guard(n, [new[a] for a in args], [bounds[a] for a in args]):
            free = [k for k in ks if k not in guarded and new[args[k]].op != "const"]
            if not free:
                raise PecgenError(f"internal: cannot make {ops.describe(n, i)} defined for every input")
            k = free[0]
            guarded.add(k)
            x = new[args[k]]
            gd = _guard(x, args[k], n)
            qformat.lowering("guard").rule(gd, [x], None, None)      # proves the guard never binds on a valid value
            args = args[:k] + (push(gd, _rule(gd, [x], [bounds[args[k]]])[0]),) + args[k + 1:]
            n = evolve(n, args=args)
        nargs = [new[a] for a in args]
        bd, wraps = _rule(n, nargs, [bounds[a] for a in args])
        mapping[i] = push(evolve(n, wraps=wraps) if wraps else n, bd)
    return g.remap(new, mapping)


def report(g: Graph) -> dict[str, int]:
    """How many operations wrap and how many guards the pass placed (for the build report)."""
    return {"wrapping": sum(1 for n in g.nodes if n.wraps),
            "guards": sum(1 for n in g.nodes if n.op == "guard")}

