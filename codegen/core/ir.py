"""The intermediate representation: one typed expression DAG per generated function.

A :class:`Graph` is a tuple of :class:`Node` s in topological order. Leaves are inputs,
state, constants and the loop variable ``d`` (the candidate duty). Each candidate program
(u = 0, 1) names the nodes it yields (``J``, ``i_L_pred``, ...). Passes are functions from
Graph to Graph:

``lower`` (sympy -> raw graph) -> ``fold_constants`` -> ``cse`` -> ``hoist`` -> ``tabulate``
-> ``ranges.analyse``

Node ops: the leaves ``input state param const loopvar`` and the operations of the table in
:mod:`codegen.core.ops` (``add sub neg mul div ratio01 min max sat ge select guard dot tanh``), which also says what
each one means in folding, range analysis, fixed point, C and CasADi.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import sympy as sp

from codegen.core import model as M
from codegen.core import ops
from codegen.errors import PecgenError

# the operations and their meaning: codegen/core/ops.py (one table)
LEAF_OPS = ops.LEAF_OPS
OPS = ops.ALL_OPS


@dataclass(frozen=True)
class Node:
    op: str
    args: tuple[int, ...] = ()
    value: float | None = None          # const value; sat bounds use lo/hi
    name: str | None = None             # leaf name or binding name
    lo: float | None = None             # sat lower bound (real value)
    hi: float | None = None             # sat upper bound
    binding: str | None = None          # the model binding whose lowering made the node (C names, comments)
    label: str | None = None            # a constant's symbolic origin, e.g. "1 - beta" (C comments)
    weights: tuple[float, ...] | None = None   # dot: the constant weights, one per operand
    # filled in by passes
    variant: bool = False               # depends on the loop variable d (stays in the loop)
    table: bool = False                 # depends on d alone: a compile-time table indexed by j
    interval: tuple[float, float] | None = None
    q: int | None = None                # fractional bits of the int32 value
    err: float | None = None            # proven bound on |fixed - real|
    wraps: bool = False                 # harden: the result may leave int32 on corrupted RAM; C wraps mod 2^32

    def key(self):
        return (self.op, self.args, self.value, self.lo, self.hi, self.weights,
                self.name if self.op in ("input", "state", "param", "loopvar") else None)


def evolve(n: Node, **changes) -> Node:
    """``dataclasses.replace`` for the hot loops of the passes (a graph has thousands of
    nodes; replace() re-runs __init__ and costs ten times more)."""
    new = object.__new__(Node)
    new.__dict__.update(n.__dict__)
    new.__dict__.update(changes)
    return new


@dataclass(frozen=True)
class Graph:
    nodes: tuple[Node, ...]
    prologue_out: dict[str, int]                  # named prologue results (d_ss, G_f, ...)
    candidate_out: dict[int, dict[str, int]]      # u -> payload name -> node
    duty_set: tuple[float, ...]
    state_update: dict[str, str]
    leaf_intervals: dict[str, tuple[float, float]] = field(default_factory=dict)
    docs: dict[str, str] = field(default_factory=dict)   # binding -> its doc (paper equation)
    update: "Graph | None" = None       # rates.update_every > 1: the slow task's graph (codegen.core.rates)
    handover: dict[str, str] = field(default_factory=dict)   # params field the update writes -> binding
    window: int = 0                     # controller.solver 'structured': K duties per u from prologue j_lo_u<u>
    cost_shift: int = 0                 # Eq. 27's weights times 2^-cost_shift (codegen.pipeline)
    number_format: object = None        # the NumberFormat range analysis lowered it to (codegen.core.numformat)

    def candidate_indices(self, u_: int) -> tuple[str | int, ...]:
        """The duty indices the loop for u evaluates, in order: '+k' entries are j_lo_u + k
        (the structured solver's run-time window), ints are fixed (enumeration: all of D)."""
        if not self.window:
            return tuple(range(len(self.duty_set)))
        return tuple(f"+{k}" for k in range(self.window))

    def roots(self) -> list[int]:
        out = list(self.prologue_out.values())
        for payload in self.candidate_out.values():
            out.extend(payload.values())
        return out

    def remap(self, nodes, mapping) -> "Graph":
        return replace(self, nodes=tuple(nodes),
                       prologue_out={k: mapping[v] for k, v in self.prologue_out.items()},
                       candidate_out={u: {k: mapping[v] for k, v in p.items()} for u, p in self.candidate_out.items()})


def payload_q(g: Graph, name: str) -> int | None:
    """The Q format of an arg-min payload: the coarsest of the candidates' formats (None in a
    format without one, float32)."""
    qs = [g.nodes[p[name]].q for p in g.candidate_out.values()]
    return None if None in qs else min(qs)


class _Builder:
    def __init__(self):
        self.nodes: list[Node] = []
        self.binding: str | None = None     # the binding being lowered: stamped on each new node

    def add(self, node: Node) -> int:
        if node.binding is None and self.binding is not None and node.op not in LEAF_OPS:
            node = evolve(node, binding=self.binding)
        self.nodes.append(node)
        return len(self.nodes) - 1


class _Lowering:
    """sympy expression -> nodes, one method per kind of expression. Constant factors (numbers
    and spec parameters, e.g. C/T_s) fold into one coefficient at lowering."""

    def __init__(self, prog: M.StepProgram, b: _Builder):
        self.prog, self.b = prog, b

    def const(self, v, label=None) -> int:
        return self.b.add(Node("const", value=float(v), label=None if label is None else sp.sstr(label)))

    def low(self, e, scope) -> int:
        if e in scope:
            return scope[e]
        cv = _const_value(e, self.prog)
        if cv is not None:
            return self.const(cv, e)
        if isinstance(e, sp.Symbol):
            raise PecgenError(f"internal: unbound symbol {e} in the step program")
        for kind, method in ((M.ratio01, self.ratio01), (M.ge, self.call), (M.select, self.call),
                             (sp.Min, self.min), (sp.Max, self.max),
                             (sp.Add, self.add), (sp.Mul, self.mul)):
            if isinstance(e, kind):
                return method(e, scope)
        if isinstance(e, sp.Pow) and e.exp.is_Integer:
            return self.pow(e, scope)
        raise PecgenError(f"internal: cannot lower {type(e).__name__} ({e}) to the IR")

    def ratio01(self, e, scope) -> int:
        return self.b.add(Node("ratio01", (self.low(e.args[0], scope), self.low(e.args[1], scope))))

    def call(self, e, scope) -> int:
        """A model function that is one operation of the table (ge, select)."""
        return self.b.add(Node(type(e).__name__, tuple(self.low(a, scope) for a in e.args)))

    def min(self, e, scope) -> int:
        """clamp(x, lo, hi) = Min(Max(x, lo), hi) with constant bounds -> one ``sat`` (_IQsat)."""
        prog = self.prog
        consts = [a for a in e.args if _const_value(a, prog) is not None]
        others = [a for a in e.args if _const_value(a, prog) is None]
        if len(consts) == 1 and len(others) == 1 and isinstance(others[0], sp.Max):
            inner = others[0]
            lo_c = [a for a in inner.args if _const_value(a, prog) is not None]
            lo_o = [a for a in inner.args if _const_value(a, prog) is None]
            if len(lo_c) == 1 and len(lo_o) == 1:
                lo, hi = _const_value(lo_c[0], prog), _const_value(consts[0], prog)
                return self.b.add(Node("sat", (self.low(lo_o[0], scope),), lo=lo, hi=hi))
        return _chain(self.b, "min", [self.low(a, scope) for a in e.args])

    def max(self, e, scope) -> int:
        return _chain(self.b, "max", [self.low(a, scope) for a in e.args])

    def add(self, e, scope) -> int:
        pos = [t for t in e.args if not _is_negated(t)]
        neg = [t for t in e.args if _is_negated(t)]
        if not pos:
            return self.b.add(Node("neg", (self.low(-e, scope),)))
        acc = _chain(self.b, "add", [self.low(t, scope) for t in pos])
        for t in neg:
            acc = self.b.add(Node("sub", (acc, self.low(-t, scope))))
        return acc

    def mul(self, e, scope) -> int:
        coeff, _ = e.as_coeff_Mul()
        if coeff < 0:
            return self.b.add(Node("neg", (self.low(-e, scope),)))
        # every constant factor (numbers, parameters and their powers) becomes one
        # coefficient; the rest is num / den
        k, k_factors, num, den = 1.0, [], [], []
        for f in sp.Mul.make_args(e):
            base, exp = (f.base, f.exp) if isinstance(f, sp.Pow) and f.exp.is_Integer else (f, 1)
            cv = _const_value(base, self.prog)
            if cv is not None:
                k *= cv ** int(exp)
                k_factors.append(f)
            elif exp < 0:
                den.append(base ** (-exp))
            else:
                num.append(f)
        factors = ([self.const(k, sp.Mul(*k_factors))] if k != 1.0 or not num else [])
        n = _chain(self.b, "mul", factors + [self.low(f, scope) for f in num])
        if den:
            return self.b.add(Node("div", (n, self.low(sp.Mul(*den), scope))))
        return n

    def pow(self, e, scope) -> int:
        if e.exp > 0:
            return _chain(self.b, "mul", [self.low(e.base, scope)] * int(e.exp))
        return self.b.add(Node("div", (self.const(1), self.low(e.base ** (-e.exp), scope))))


def lower(prog: M.StepProgram) -> Graph:
    """Lower the sympy step program to a raw DAG (spec parameters become constants). Each node
    is stamped with the binding it was lowered for; candidate bindings carry their switch
    state (``J_u1``), so every name is unique and stable across spec changes."""
    b = _Builder()
    env: dict[sp.Symbol, int] = {}
    for kind, names in (("input", prog.inputs), ("state", prog.state), ("param", prog.model_params)):
        for name in names:
            env[sp.Symbol(name, real=True)] = b.add(Node(kind, name=name))
    env[M.d] = b.add(Node("loopvar", name="d"))
    lw = _Lowering(prog, b)
    docs: dict[str, str] = {}
    named: list[tuple[str, int]] = []

    def bind(binding, label: str, scope) -> int:
        b.binding = label
        idx = lw.low(binding.expr, scope)
        b.binding = None
        scope[binding.symbol] = idx
        docs[label] = binding.doc
        named.append((label, idx))
        return idx

    prologue_out = {bd.name: bind(bd, bd.name, env) for bd in prog.prologue}
    candidate_out: dict[int, dict[str, int]] = {}
    for u_, binds in prog.candidates.items():
        scope = dict(env)
        names = {bd.name: bind(bd, f"{bd.name}_u{u_}", scope) for bd in binds}
        candidate_out[u_] = {k: names[k] for k in M.PAYLOAD}
    nodes = list(b.nodes)
    # name each binding's root node (tau_u1, i_L_on_u0, d_ss, ...): the first name wins
    for label, idx in named:
        if nodes[idx].name is None and nodes[idx].op not in LEAF_OPS:
            nodes[idx] = evolve(nodes[idx], name=label)
    return Graph(tuple(nodes), prologue_out, candidate_out, prog.duty_set, prog.state_update,
                 dict(prog.intervals), docs, window=prog.solver_window, cost_shift=prog.cost_shift)


def _const_value(e, prog):
    """The value of a constant expression (numbers and spec parameters only), else None."""
    if e.is_Number:
        return float(e)
    if e in prog.params:
        return float(prog.params[e])
    if isinstance(e, sp.Pow) and e.exp.is_Integer:
        base = _const_value(e.base, prog)
        return None if base is None else base ** int(e.exp)
    if isinstance(e, (sp.Mul, sp.Add)):
        vals = [_const_value(f, prog) for f in e.args]
        if any(v is None for v in vals):
            return None
        out = 1.0 if isinstance(e, sp.Mul) else 0.0
        for v in vals:
            out = out * v if isinstance(e, sp.Mul) else out + v
        return out
    return None


def _is_negated(t) -> bool:
    return isinstance(t, sp.Mul) and t.as_coeff_Mul()[0] < 0 or (t.is_Number and t < 0)


def _chain(b: _Builder, op: str, items: list[int]) -> int:
    acc = items[0]
    for x in items[1:]:
        acc = b.add(Node(op, (acc, x)))
    return acc


# ---------------------------------------------------------------------------------------
# Passes
# ---------------------------------------------------------------------------------------
def _rebuild(g: Graph, transform) -> Graph:
    """Walk nodes in order; ``transform(node, new_nodes, key_index)`` returns the new index."""
    new: list[Node] = []
    mapping: dict[int, int] = {}
    for i, n in enumerate(g.nodes):
        args = tuple(mapping[a] for a in n.args)
        mapping[i] = transform(n if args == n.args else evolve(n, args=args), new)
    return g.remap(new, mapping)


def fold_constants(g: Graph) -> Graph:
    """Evaluate operations whose operands are all constants; drop x*1, x+0 and 0+x; fold x*0
    to 0 (a weight the spec sets to 0, e.g. lambda_dd, leaves such products)."""
    def t(n: Node, new: list[Node]) -> int:
        if n.op not in LEAF_OPS and n.args and all(new[a].op == "const" for a in n.args):
            args = [new[a] for a in n.args]
            value = float(ops.op(n.op).fold(n, [a.value for a in args]))
            new.append(Node("const", value=value, name=n.name, label=_folded_label(n, args)))
            return len(new) - 1
        if n.op == "mul":
            a, b_ = (new[x] for x in n.args)
            if a.op == "const" and a.value == 1.0:
                return n.args[1]
            if b_.op == "const" and b_.value == 1.0:
                return n.args[0]
            if (a.op == "const" and a.value == 0.0) or (b_.op == "const" and b_.value == 0.0):
                new.append(Node("const", value=0.0, name=n.name, label="0"))
                return len(new) - 1
        if n.op in ("add", "sub") and new[n.args[1]].op == "const" and new[n.args[1]].value == 0.0:
            return n.args[0]
        if n.op == "add" and new[n.args[0]].op == "const" and new[n.args[0]].value == 0.0:
            return n.args[1]
        new.append(n)
        return len(new) - 1
    return dead_code(_rebuild(g, t))


def _folded_label(n: Node, args: list[Node]) -> str | None:
    """The symbolic origin of a folded constant, where its operands have one."""
    labels = [a.label or f"{a.value:.6g}" for a in args]
    if n.op == "sat":
        return f"sat({labels[0]})"
    sym = {"add": " + ", "sub": " - ", "mul": "*", "div": "/"}.get(n.op)
    if sym is not None:
        return sym.join(f"({x})" if " " in x else x for x in labels)
    return f"{n.op}({', '.join(labels)})"


def cse(g: Graph) -> Graph:
    """Common-subexpression elimination by hash-consing (commutative ops are normalised)."""
    seen: dict[tuple, int] = {}

    def t(n: Node, new: list[Node]) -> int:
        if n.op not in LEAF_OPS and ops.op(n.op).commutative and list(n.args) != sorted(n.args):
            n = evolve(n, args=tuple(sorted(n.args)))
        k = n.key()
        if k in seen:
            idx = seen[k]
            if new[idx].name is None and n.name is not None:
                new[idx] = evolve(new[idx], name=n.name)
            if n.op == "const" and new[idx].label != n.label:
                new[idx] = evolve(new[idx], label=_merged_label(new[idx].label, n.label))
            return idx
        new.append(n)
        seen[k] = len(new) - 1
        return len(new) - 1
    return dead_code(_rebuild(g, t))


def numeric_label(label: str | None) -> bool:
    """A constant's label that is only a number (it says nothing its value does not)."""
    try:
        float(label)
        return True
    except (TypeError, ValueError):
        return False


def _merged_label(a: str | None, b: str | None) -> str | None:
    """One constant node for two origins: keep the symbolic one where the other is a bare
    number; two different symbolic origins (V_uvlo_on and N - 3/2) give no label, so the C
    comment shows the value alone rather than the wrong name."""
    if numeric_label(a) and b is not None:
        return b
    if numeric_label(b) and a is not None:
        return a
    return None


def dead_code(g: Graph) -> Graph:
    """Drop nodes no root needs (leaves are kept: they are the function's interface)."""
    live = set()
    stack = g.roots() + [i for i, n in enumerate(g.nodes) if n.op in ("input", "state", "param", "loopvar")]
    while stack:
        i = stack.pop()
        if i not in live:
            live.add(i)
            stack.extend(g.nodes[i].args)
    new, mapping = [], {}
    for i, n in enumerate(g.nodes):
        if i in live:
            mapping[i] = len(new)
            args = tuple(mapping[a] for a in n.args)
            new.append(n if args == n.args else evolve(n, args=args))
    return g.remap(new, mapping)


def hoist(g: Graph) -> Graph:
    """Mark the nodes that depend on the candidate duty d; all others move before the loops."""
    variant: list[bool] = []
    nodes = []
    for n in g.nodes:
        v = n.op == "loopvar" or any(variant[a] for a in n.args)
        variant.append(v)
        nodes.append(evolve(n, variant=v))
    return replace(g, nodes=tuple(nodes))


def tabulate(g: Graph) -> Graph:
    """Mark the loop-variant nodes that depend on d and constants alone and are used by
    other work: they become compile-time tables (M entries) read with the loop index."""
    pure: list[bool] = []
    for n in g.nodes:
        pure.append(n.op in ("const", "loopvar") or (n.op not in LEAF_OPS and all(pure[a] for a in n.args)))
    used_by_impure = set()
    for i, n in enumerate(g.nodes):
        if not pure[i]:
            used_by_impure.update(n.args)
    used_by_impure.update(g.roots())
    nodes = [evolve(n, table=pure[i] and n.variant and n.op != "loopvar" and i in used_by_impure)
             for i, n in enumerate(g.nodes)]
    return replace(g, nodes=tuple(nodes))


def loop_body(g: Graph, u_: int) -> list[int]:
    """The loop-variant nodes the candidate program for u needs, in order (a table node
    stands for its whole d-only subgraph)."""
    need = set()
    stack = [i for i in g.candidate_out[u_].values()]
    while stack:
        i = stack.pop()
        if i in need or not g.nodes[i].variant:
            continue
        need.add(i)
        if not g.nodes[i].table:
            stack.extend(g.nodes[i].args)
    return sorted(i for i in need if g.nodes[i].op != "loopvar")


def prologue_nodes(g: Graph, outputs: set[int] | None = None) -> list[int]:
    """The prologue's statements in order; with ``outputs`` (codegen.core.branches.outputs), only
    those the outputs read. A named binding that a zero weight has folded out of every use
    (w_v: 0 leaves the locator's diode-charge coefficients unread) is then not emitted."""
    if outputs is None:
        return [i for i, n in enumerate(g.nodes) if not n.variant and n.op not in LEAF_OPS]
    read, stack = set(), list(outputs)
    while stack:
        i = stack.pop()
        if i not in read:
            read.add(i)
            stack.extend(g.nodes[i].args)
    return [i for i, n in enumerate(g.nodes) if not n.variant and n.op not in LEAF_OPS and i in read]


def compile_graph(prog: M.StepProgram) -> Graph:
    """The pass pipeline up to (not including) range analysis."""
    return tabulate(hoist(cse(fold_constants(lower(prog)))))


def dump(g: Graph) -> str:
    """Human-readable listing: every node with its interval, Q format and error bound."""
    where: dict[int, str] = {}
    for u_ in sorted(g.candidate_out):
        for i in loop_body(g, u_):
            where[i] = where.get(i, "") + f"loop u={u_} "
    lines = [f"; {len(g.nodes)} nodes; loop variable d over {len(g.duty_set)} duties; "
             f"{sum(1 for n in g.nodes if n.variant)} loop-variant"
             + (f"; Eq. 27's weights times 2^-{g.cost_shift} (J fits 32 bits)" if g.cost_shift else "")]
    for i, n in enumerate(g.nodes):
        if n.op == "const":
            rhs = f"const {n.value:.10g}"
        elif n.op in LEAF_OPS:
            rhs = f"{n.op} {n.name}"
        elif n.op in ("sat", "guard"):
            rhs = f"{n.op} %{n.args[0]}, [{n.lo:.6g}, {n.hi:.6g}]"
        else:
            rhs = f"{n.op} " + ", ".join(f"%{a}" for a in n.args)
        ann = []
        if n.name and n.op not in LEAF_OPS:
            ann.append(n.name)
        if n.interval is not None:
            ann.append(f"[{n.interval[0]:.6g}, {n.interval[1]:.6g}]")
        if n.q is not None:
            ann.append(f"Q{n.q}")
        if n.err is not None:
            ann.append(f"err<={n.err:.3g}")
        if n.table:
            ann.append("table[j]")
        if n.wraps:
            ann.append("wraps")
        ann.append(where.get(i, "prologue" if n.op not in LEAF_OPS else "leaf").strip())
        lines.append(f"%{i:<4} = {rhs:<34} ; " + "  ".join(ann))
    return "\n".join(lines) + "\n"
