"""Conditional evaluation of straight-line code: which ``select`` s become an ``if``/``else``.

A ``select(c, x, y)`` in the IR is evaluated eagerly: both x and y are computed, then one is
kept. Where x and y are whole subgraphs that nothing else needs (the delay compensation's
two predictions, on-first and off-first, of which u_prev picks one), the C can compute only
the one the flag picks. This module finds those places; the emitter prints them as
``if (c != 0) { ...x...; r = x; } else { ...y...; r = y; }`` and the audit charges the
longer arm, not both. Values are the same bit for bit (each arm's nodes are the graph's own
statements), so the emulator and the range analysis need not know.

For a flag c, the *then* arm is every node whose every use is a select on c taking it as x,
or another node of the then arm, and which no output reads; the *else* arm likewise for y.
A node both arms need stays outside, computed before the branch. All selects on c form one
branch, emitted where its inputs are ready (a stable topological order of the statements
with the branch as one unit).
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

from codegen.core import contract
from codegen.core.ir import Graph
from codegen.core.model import window_start_name

MIN_ARM = 4             # a branch pays where its longer arm has at least this many statements


@dataclass(frozen=True)
class Branch:
    cond: int                       # the flag's node
    selects: tuple[int, ...]        # the selects on it, in graph order: each is assigned in both arms
    then: tuple[int, ...]           # nodes only the selects' x operands need, in graph order
    other: tuple[int, ...]          # ... only their y operands

    def members(self) -> set[int]:
        return set(self.selects) | set(self.then) | set(self.other)


def outputs(g: Graph) -> set[int]:
    """The prologue nodes the C reads after the statements: diagnostics, state updates, the
    structured solver's window starts, the protection and rate flags, the candidates'
    payloads. (``prologue_out`` names every binding, for the tests; most are not read.)"""
    names = set(contract.names(contract.DIAGNOSTICS)) | set(g.state_update.values()) | {"protect", "update_due"}
    names |= {window_start_name(u_) for u_ in g.candidate_out}
    out = {i for k, i in g.prologue_out.items() if k in names}
    for payload in g.candidate_out.values():
        out.update(payload.values())
    return out


def _uses(g: Graph, order: list[int]) -> dict[int, list[tuple[int, int]]]:
    """node -> (consumer, operand position) for every consumer in the graph; an output or a
    node read outside ``order`` (a candidate loop) gets the consumer -1: it stays outside."""
    inside = set(order)
    uses: dict[int, list[tuple[int, int]]] = {}
    for k, n in enumerate(g.nodes):
        for pos, a in enumerate(n.args):
            uses.setdefault(a, []).append((k if k in inside else -1, pos))
    for r in outputs(g):
        uses.setdefault(r, []).append((-1, -1))
    return uses


def _arm(g: Graph, order: list[int], uses, selects: set[int], pos: int) -> list[int]:
    arm: set[int] = set()
    for i in reversed(order):                 # consumers come after their operands
        if i in selects:
            continue
        us = uses.get(i, [])
        if us and all((k in selects and p == pos) or k in arm for k, p in us):
            arm.add(i)
    return sorted(arm)


def find(g: Graph, order: list[int]) -> list[Branch]:
    """The branches among the straight-line statements ``order`` (graph order)."""
    uses = _uses(g, order)
    by_cond: dict[int, list[int]] = {}
    for i in order:
        n = g.nodes[i]
        if n.op == "select":
            by_cond.setdefault(n.args[0], []).append(i)
    out: list[Branch] = []
    taken: set[int] = set()
    for c, sels in sorted(by_cond.items()):
        s = set(sels)
        then, other = _arm(g, order, uses, s, 1), _arm(g, order, uses, s, 2)
        b = Branch(c, tuple(sels), tuple(then), tuple(other))
        if max(len(then), len(other)) < MIN_ARM or b.members() & taken or c in b.members():
            continue
        if schedule(g, order, out + [b]) is None:      # the unit would close a cycle
            continue
        out.append(b)
        taken |= b.members()
    return out


def schedule(g: Graph, order: list[int], branches: list[Branch]) -> list[int | Branch] | None:
    """``order`` with each branch's members replaced by the branch, placed where all its
    inputs are ready: a stable topological sort (each item as early as its inputs allow, ties
    in graph order). None where a branch would depend on its own result."""
    unit: dict[int, int] = {}
    for k, b in enumerate(branches):
        for i in b.members():
            unit[i] = k
    plain = [i for i in order if i not in unit]
    key = {i: i for i in plain}                              # an item's key: its first node
    key.update({-1 - k: min(b.members()) for k, b in enumerate(branches)})
    deps: dict[int, set[int]] = {}
    for it in plain + [-1 - k for k in range(len(branches))]:
        members = [it] if it >= 0 else sorted(branches[-1 - it].members())
        d = set()
        for m in members:
            for a in g.nodes[m].args:
                if a in unit:
                    if it >= 0 or unit[a] != -1 - it:
                        d.add(key[-1 - unit[a]])
                elif a in key and a >= 0:
                    d.add(a)
        deps[key[it]] = d
    items = {key[i]: i for i in plain}
    items.update({key[-1 - k]: b for k, b in enumerate(branches)})
    by_key = items
    waiting = {k: set(v) for k, v in deps.items()}
    users: dict[int, list[int]] = {}
    for k, v in waiting.items():
        for x in v:
            users.setdefault(x, []).append(k)
    ready = [k for k, v in waiting.items() if not v]
    heapq.heapify(ready)
    out: list[int | Branch] = []
    while ready:
        k = heapq.heappop(ready)
        out.append(by_key[k])
        for u in users.get(k, []):
            waiting[u].discard(k)
            if not waiting[u]:
                heapq.heappush(ready, u)
    return out if len(out) == len(items) else None
