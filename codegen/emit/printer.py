"""Emission: the analysed IR -> C statements (a small C printer) -> Jinja2 templates.

The printer turns each node into one ``const <value type> name = expr;`` statement (the graph's number format gives the type and the literals: ``int32_t`` and ``INT32_C`` in Q format), with the C
expression of its operation from the operation table (:mod:`codegen.core.ops`); the templates
only lay the statements out. Names come from the model's bindings (``dv_C``, ``tau_u1``,
and ``dv_C_t1`` for an intermediate of ``dv_C``), so a small spec change gives a small diff.
Output is deterministic: no timestamps, no dict-order or hash-seed dependence.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources

import jinja2

from codegen import __version__
from codegen.core import branches, contract
from codegen.core.emulator import duty_table, table_values
from codegen.core.ir import LEAF_OPS, Graph, loop_body, numeric_label, payload_q, prologue_nodes
from codegen.core.model import nominal_model_params, window_start_name
from codegen.core.numformat import FLAG, INDEX, REGISTER, VALUE
from codegen.fxp import fixed as F
from codegen.fxp import qformat
from codegen.spec.schema import Spec

TEMPLATE_PACKAGE = "pecgen_templates"      # the top-level templates/ folder, shipped as package data
DIAGNOSTICS = contract.names(contract.DIAGNOSTICS)


@dataclass(frozen=True)
class Field:
    name: str
    ctype: str
    q: int | None
    doc: str

    def as_dict(self, width: int) -> dict:
        doc = self.doc + (f", IQ{self.q}" if self.q is not None else "")
        return {"name": self.name, "ctype": self.ctype, "doc": doc, "pad": max(1, width - len(self.name))}


def interface(g: Graph) -> tuple[list[Field], list[Field], list[Field]]:
    """The in/state/out struct fields, in order (the ctypes harness uses the same order)."""
    fmt = g.number_format
    leaf_q = {n.name: n.q for n in g.nodes if n.op in ("input", "state", "param", "loopvar")}
    ins = [Field(s.name, fmt.c_type(s.kind), leaf_q[s.name], s.doc) for s in contract.STEP_INPUTS]
    state = [Field(s.name, fmt.c_type(s.kind), None if s.kind != VALUE else leaf_q[s.name], s.doc)
             for s in contract.ALL_STATE
             if s.name in {n.name for n in g.nodes if n.op == "state"}]
    q_out = {"d": leaf_q["d"]}
    q_out.update({s.name: payload_q(g, s.name) for s in contract.PAYLOAD})
    q_out.update({s.name: g.nodes[g.prologue_out[s.name]].q for s in contract.DIAGNOSTICS})
    outs = [Field(s.name, fmt.c_type(s.kind), q_out.get(s.name), s.doc + (_J_note(g) if s.name == "J" else ""))
            for s in contract.STEP_OUTPUTS]
    if "protect" in g.prologue_out:
        outs += [Field(s.name, fmt.c_type(s.kind), None, s.doc) for s in contract.PROTECTION_OUTPUTS]
    if "update_due" in g.prologue_out:
        outs += [Field(s.name, fmt.c_type(s.kind), None, s.doc) for s in contract.RATE_OUTPUTS]
    return ins, state, outs


def _J_note(g: Graph) -> str:
    """What the J output holds beyond Eq. 27's cost: the same arg-min either way."""
    if g.number_format.relative_resolution:      # the delta form (codegen.core.model._candidate)
        return " less w_v (V_o - v_C)^2, the same for every candidate (the same arg-min; docs/float32.md)"
    if g.cost_shift:
        return f" times 2^-{g.cost_shift} (every weight scaled so that J fits 32 bits: the same arg-min)"
    return ""


def param_fields(g: Graph) -> list[Field]:
    """The params struct: the model coefficients the step reads (empty: compiled in), and
    with a rate split (``g.update``) what <spec>_update() hands the step and its own state."""
    docs = {s.name: s.doc for s in contract.MODEL_PARAMS + contract.STEP_STATE}
    value_t = g.number_format.c_type(VALUE)
    if g.update is None:
        return [Field(n.name, value_t, n.q, docs[n.name]) for n in g.nodes if n.op == "param"]
    q: dict[str, int] = {}                  # field -> Q, in declaration order: leaves, then what the update stores
    for gr in (g, g.update):
        for n in gr.nodes:
            if n.op == "param":
                q.setdefault(n.name, n.q)
    for name, i in g.update.prologue_out.items():
        q.setdefault(name, g.update.nodes[i].q)

    def doc(name: str) -> str:
        if name in docs:
            return docs[name]
        b = g.handover.get(name, "")
        return f"from {b}: " + g.docs.get(b, "computed by the update") if b else "computed by the update"
    return [Field(name, value_t, qf, doc(name)) for name, qf in q.items()]


def update_lines(g: Graph) -> list[str]:
    """C statements of ``<spec>_update(s, p)``: the slow task's nodes, then its stores into
    the params struct (all reads come before the first store, so it may run in place)."""
    u = g.update
    pr = CPrinter(u)
    lines = pr.block([i for i, n in enumerate(u.nodes) if n.op not in LEAF_OPS])
    q = {f.name: f.q for f in param_fields(g)}
    for name, i in u.prologue_out.items():
        lines.append(f"p->{name} = {pr.aligned(pr.ref(i), u.nodes[i].q, q[name])};")
    return lines


def _c_name(text: str) -> str:
    return re.sub(r"\W", "_", text)


def c_comment(text: str) -> str:
    """Text made safe inside a C block comment (``tau*/h`` must not close it)."""
    return text.replace("*/", "* /").replace("/*", "/ *")


class CPrinter:
    """Names nodes and prints each as a C expression (the operation table says how)."""

    def __init__(self, g: Graph, inputs: dict[str, str] | None = None):
        self.g = g
        self.fmt = fmt = g.number_format        # the C types and literals are the number format's
        self.lit = fmt.c_literal
        self.value_t, self.flag_t, self.index_t = fmt.c_type(VALUE), fmt.c_type(FLAG), fmt.c_type(INDEX)
        self.inputs = inputs or {}              # input leaf -> C expression (default in->name)
        self.j: int | None = None               # set while printing an unrolled candidate
        self.pre: list[str] = []                # declarations the next statement needs (dot tables, vectors)
        self._vectors: dict[tuple[int, ...], str] = {}
        loopvar = [n for n in g.nodes if n.op == "loopvar"]      # none in a straight-line function
        self.tables = table_values(g) if loopvar else {}
        self.d_ints = duty_table(g) if loopvar else []
        self.alias: dict[int, int] = {}         # a copy under a second name prints as its operand
        self.names: dict[int, str] = {}
        self._consts: list[int] = []            # constants the statement being printed uses
        self._assign_names()

    def _assign_names(self) -> None:
        used: set[str] = {"d", "j", "s", "p", "in", "out", "estimate", "window"}
        count: dict[str, int] = {}
        for i, n in enumerate(self.g.nodes):
            if n.op in LEAF_OPS:
                continue
            args = [self.g.nodes[a] for a in n.args]
            a = self.g.number_format.alias_of(n, args)     # e.g. x * 2^e at the Q that keeps x's integer
            if a is not None:
                self.alias[i] = a
                continue
            name = _c_name(n.name) if n.name else None
            if name is None or name in used:
                base = _c_name(n.name or n.binding or "t")
                while True:
                    count[base] = count.get(base, 0) + 1
                    name = f"{base}_t{count[base]}"
                    if name not in used:
                        break
            used.add(name)
            self.names[i] = name

    def _target(self, i: int) -> int:
        while i in self.alias:
            i = self.alias[i]
        return i

    def int_value(self, i: int):
        """The node's stored value where it is known at compile time (constants; the duty and
        the d-only tables inside an unrolled candidate)."""
        i = self._target(i)
        n = self.g.nodes[i]
        if n.op == "const":
            return self.fmt.stored(n)
        if self.j is not None and n.op == "loopvar":
            return self.d_ints[self.j]
        if self.j is not None and n.table:
            return self.tables[i][0][self.j].item()
        return None

    def ref(self, i: int) -> str:
        i = self._target(i)
        n = self.g.nodes[i]
        if n.op == "const":
            self._consts.append(i)
            return self.lit(self.fmt.stored(n))
        if n.op == "input":
            return self.inputs.get(n.name, f"in->{n.name}")
        if n.op == "state":
            return f"({self.value_t})s->{n.name}" if n.name == "u_prev" else f"s->{n.name}"
        if n.op == "param":
            return f"p->{n.name}"
        if n.op == "loopvar":
            return "d" if self.j is None else self.lit(self.d_ints[self.j])
        return self.names[i]

    def shifted(self, i: int, qf: int, qt: int) -> str:
        """Node i's integer taken from IQqf to IQqt; a compile-time integer is shifted here,
        not in the C."""
        v = self.int_value(i)
        if v is not None:
            if self.g.nodes[self._target(i)].op == "const":
                self._consts.append(self._target(i))
            return self.lit(self.fmt.align(v, qf, qt))
        return self.aligned(self.ref(i), qf, qt)

    def operand(self, i: int, qt: int) -> str:
        """Node i as an operand in IQqt."""
        return self.shifted(i, self.g.nodes[i].q, qt)

    def aligned(self, expr: str, qf, qt) -> str:
        """A value of format qf moved to format qt, as C (a shift in Q format; float: itself)."""
        return self.fmt.align_c(expr, qf, qt)

    def expr(self, i: int) -> str:
        n = self.g.nodes[i]
        return self.fmt.c_expr(self, i, n, [self.g.nodes[a] for a in n.args])

    def weight_table(self, i: int, ints: list[int]) -> str:
        """A dot's weights as a function-local constant table, declared before its statement."""
        name = f"w_{self.names[i]}"
        rows = [", ".join(self.lit(v) for v in ints[k:k + 6]) for k in range(0, len(ints), 6)]
        self.pre.append(f"static const PEC_TABLE {self.value_t} {name}[{len(ints)}] = {{\n        " + ",\n        ".join(rows) + " };")
        return name

    def vector(self, i: int, args: tuple[int, ...]) -> str:
        """Dot i's operands gathered into one array, once per operand list (a layer's input)."""
        if args not in self._vectors:
            stem = (self.g.nodes[i].binding or self.names[i]).rsplit("_", 1)[0]
            self._vectors[args] = f"in_{_c_name(stem)}"
            self.pre.append(f"const {self.value_t} {self._vectors[args]}[{len(args)}] = {{ "
                            + ", ".join(self.ref(a) for a in args) + " };")
        return self._vectors[args]

    def table_name(self, i: int) -> str:
        return f"tab_{self.names[i]}"

    def statement(self, i: int) -> str | None:
        """``const <value type> name = expr;`` with the proven interval, the Q format and the real
        value of every constant it uses; None for a copy (it prints as its operand)."""
        if i in self.alias:
            return None
        n = self.g.nodes[i]
        lo, hi = n.interval
        self._consts = []
        if n.table:
            rhs = f"{self.table_name(i)}[j]" if self.j is None else self.lit(self.tables[i][0][self.j].item())
        else:
            rhs = self.expr(i)
        notes = [f"[{lo:.6g}, {hi:.6g}] {self.fmt.note(n.q)}"]
        if n.op == "sat" and (n.lo, n.hi) != (lo, hi):
            notes.append(f"sat to [{n.lo:.6g}, {n.hi:.6g}]")
        if n.table and self.j is not None:
            notes.append(f"= {float(self.fmt.real(self.tables[i][0][self.j], n.q)):.6g}")
        seen = set()
        for c in self._consts:
            if c in seen:
                continue
            seen.add(c)
            notes.append(_const_note(self.g.nodes[c]))
        return f"const {self.value_t} {self.names[i]} = {rhs};   /* {c_comment('; '.join(notes))} */"

    def branched_block(self, indices) -> list[str]:
        """:meth:`block`, with an ``if``/``else`` where a flag's selects have whole subgraphs
        as arms (:mod:`codegen.core.branches`): only the arm the flag picks is computed."""
        order = list(indices)
        found = branches.find(self.g, order)
        lines: list[str] = []
        run: list[int] = []
        for item in branches.schedule(self.g, order, found) if found else order:
            if isinstance(item, int):
                run.append(item)
                continue
            lines += self.block(run)
            run = []
            lines += self._branch(item)
        return lines + self.block(run)

    def _branch(self, b: "branches.Branch") -> list[str]:
        lines = []
        for s in b.selects:
            n = self.g.nodes[s]
            lines.append(f"{self.value_t} {self.names[s]};   /* [{n.interval[0]:.6g}, {n.interval[1]:.6g}] {self.fmt.note(n.q)}: "
                         f"{c_comment(n.binding or '')}, assigned in both arms below */")
        lines.append(f"if ({self.ref(b.cond)} != {self.lit(0)}) {{   /* only the arm the flag picks is computed */")
        for arm, pos in ((b.then, 1), (b.other, 2)):
            if pos == 2:
                lines.append("} else {")
            body = self.block(arm)
            for s in b.selects:
                n = self.g.nodes[s]
                body.append(f"{self.names[s]} = {self.operand(n.args[pos], n.q)};")
            lines += [f"    {ln}" for ln in body]
        return lines + ["}"]

    def block(self, indices, header: bool = True) -> list[str]:
        """The statements of ``indices``, each run of one binding headed by its doc."""
        lines: list[str] = []
        current = None
        for i in indices:
            st = self.statement(i)
            if st is None:
                continue
            binding = self.g.nodes[i].binding
            if header and binding != current and binding in self.g.docs:
                lines.append(f"/* {binding}: {c_comment(self.g.docs[binding])} */")
            current = binding
            lines.extend(self.pre)
            self.pre.clear()
            lines.append(st)
        return lines


def _const_note(n) -> str:
    value = f"{n.value:.6g}"
    label = n.label
    if label is None or label == value or numeric_label(label):
        return value
    return f"{label} = {value}"


# ---------------------------------------------------------------------------------------
# Template contexts (the templates only lay these out)
# ---------------------------------------------------------------------------------------
def _candidate_loops(spec: Spec, g: Graph, pr: CPrinter, unroll: bool) -> list[dict]:
    """Per switch state: the loop body (or the M unrolled candidates) and the arg-min update."""
    M = len(g.duty_set)
    best_names = contract.names(contract.PAYLOAD)
    bq = {k: payload_q(g, k) for k in best_names}
    loops = []
    for u_ in sorted(g.candidate_out):
        out = g.candidate_out[u_]
        J = pr.aligned(pr.ref(out["J"]), g.nodes[out["J"]].q, bq["J"])

        def update(j_expr: str) -> list[str]:
            return ([f"best_J = {J};", f"best_u = {u_};", f"best_j = {j_expr};"]
                    + [f"best_{k} = {pr.aligned(pr.ref(out[k]), g.nodes[out[k]].q, bq[k])};"
                       for k in best_names if k != "J"])
        body = loop_body(g, u_)
        unrolled = []
        if unroll:
            for j in range(M):
                pr.j = j
                unrolled.append({"j": j, "d": f"{g.duty_set[j]:g}", "body": pr.block(body), "J": J,
                                 "on_better": update(str(j))})
            pr.j = None
        if spec.controller.model == "switched":
            doc = f"switch held {'on' if u_ else 'off'} for the whole period"
        else:
            doc = "on first, then off" if u_ == 1 else "off first, then on"
        lp = {"u": u_, "doc": doc, "body": pr.block(body), "J": J, "on_better": update("j"),
              "unrolled": unrolled, "window": None}
        if g.window:                     # the structured solver: the K duties from the locator's j_lo
            j_lo = g.prologue_out[window_start_name(u_)]
            lp["window"] = {"n": g.window, "j_lo": f"({pr.index_t}){pr.aligned(pr.ref(j_lo), g.nodes[j_lo].q, 0)}"}
        loops.append(lp)
    return loops


def unrolled(spec: Spec, g: Graph) -> bool:
    """Whether the candidates are emitted straight-line (target.unroll); the structured
    solver's window is a loop over run-time duty indices whatever the target says."""
    return spec.target.unroll and not g.window


def _epilogue(spec: Spec, g: Graph, pr: CPrinter, state: list[Field]) -> list[str]:
    """Outputs and the state update (the state is stored in its writer's Q: no rounding).
    With ratings, a tripped protection replaces the decision by the switch held off."""
    name = spec.c_prefix
    q_d = next(n.q for n in g.nodes if n.op == "loopvar")
    best_names = contract.names(contract.PAYLOAD)
    bq = {k: payload_q(g, k) for k in best_names}
    decision = ["out->u = best_u;", "out->d_index = best_j;", f"out->d = {name}_duty_table[best_j];",
                f"out->cmpa = {name}_cmpa_table[best_j];"]
    epi = ["out->J = best_J;"]
    epi += [f"out->{k} = best_{k};" for k in best_names if k != "J"]
    epi += [f"out->{k} = {pr.ref(g.prologue_out[k])};" for k in DIAGNOSTICS]
    state_q = {f.name: f.q for f in state}
    held = [f"out->{k} = {_held_literal(k, pr.lit)};" for k in contract.HELD_OFF]
    for st, src in g.state_update.items():
        if src == "u":
            decision.append(f"s->{st} = best_u;")
            held.append(f"s->{st} = 0;")
        elif src == "d":
            decision.append(f"s->{st} = {pr.aligned(f'{name}_duty_table[best_j]', q_d, state_q[st])};")
            held.append(f"s->{st} = {pr.lit(0)};")
        elif src in g.prologue_out:
            node = g.nodes[g.prologue_out[src]]
            epi.append(f"s->{st} = {pr.aligned(pr.ref(g.prologue_out[src]), node.q, state_q[st])};")
        else:
            epi.append(f"s->{st} = {pr.aligned('best_' + src, bq[src], state_q[st])};")
    if "update_due" in g.prologue_out:
        u = g.prologue_out["update_due"]
        epi.append(f"out->update_due = ({pr.flag_t})({pr.aligned(pr.ref(u), g.nodes[u].q, 0)});")
    if "protect" not in g.prologue_out:
        return decision + epi
    p = g.prologue_out["protect"]
    return ([f"if ({pr.ref(p)} != {pr.lit(0)}) {{   /* a rating tripped (docs/protection.md): the switch stays off */"]
            + [f"    {ln}" for ln in held] + ["} else {"] + [f"    {ln}" for ln in decision] + ["}"]
            + [f"out->protect = ({pr.flag_t})({pr.aligned(pr.ref(p), g.nodes[p].q, 0)});"] + epi)


def _held_literal(field: str, lit) -> str:
    v = contract.HELD_OFF[field]
    return {"d": lit(0), "cmpa": "0u"}.get(field, str(v))


def _init_lines(spec: Spec, state: list[Field], q_in: int, pr: "CPrinter") -> list[str]:
    """``<spec>_init``: the contract's initial state, quantised to each field's Q; the sample
    ``v_C_now`` (in the v_C input's IQ ``q_in``, as the ISR has it) saturated to the envelope
    first, as the step's own conditioning does, then moved to each field's Q (a field holds
    the envelope, so a left shift of the saturated sample fits)."""
    init = contract.initial_state(spec, v_C_now=0.0)
    fmt, lit = pr.fmt, pr.lit
    lo, hi = (fmt.quantise(v, q_in) for v in spec.envelope.v_C)
    sat = fmt.c_clamp("v_C_now", lit(lo), lit(hi))
    lines = []
    for f in state:
        if f.name in contract.V_C_NOW_STATE:
            note = "to the envelope" + (f", IQ{q_in} -> IQ{f.q}" if f.q != q_in else "")
            lines.append(f"s->{f.name} = {pr.aligned(sat, q_in, f.q)};   /* {note} */")
        elif f.ctype != pr.value_t:
            lines.append(f"s->{f.name} = {int(init[f.name])};")
        else:
            v = init[f.name]
            lines.append(f"s->{f.name} = {lit(fmt.quantise(v, f.q))};   /* {v:.6g} */")
    return lines


def _q_macros(NAME: str, groups) -> list[dict]:
    qmacros = [(f"{NAME}_Q_{f.name.upper()}", f.q, f"IQ format of {kind} {f.name}")
               for kind, fields in groups for f in fields if f.q is not None]
    if not qmacros:
        return []
    wq = max(len(m[0]) for m in qmacros) + 2
    return [{"name": n_, "value": v, "doc": d_, "pad": wq - len(n_) - len(str(v))} for n_, v, d_ in qmacros]


def _width(fields) -> int:
    return max(len(f.name) for f in fields) + 2


def context(spec: Spec, g: Graph, unroll: bool | None = None) -> dict:
    """Everything the controller templates need, computed here (templates stay thin)."""
    pr = CPrinter(g)
    unroll = unrolled(spec, g) if unroll is None else unroll and not g.window
    name, NAME = spec.c_prefix, spec.c_prefix.upper()
    ins, state, outs = interface(g)
    params = param_fields(g)
    M = len(g.duty_set)
    period = contract.pwm_period_ticks(spec)
    nominal = nominal_model_params(spec) if params else {}
    nominal.update({"G_hat": 1.0 / spec.converter.R_load} if g.update is not None else {})
    fmt = g.number_format
    tables = [{"name": pr.table_name(i), "entries": ", ".join(pr.lit(v.item()) for v in vals),
               "doc": f"{g.nodes[i].name or g.nodes[i].binding}: [{g.nodes[i].interval[0]:.6g}, "
                      f"{g.nodes[i].interval[1]:.6g}] {fmt.note(g.nodes[i].q)}"}
              for i, (vals, _) in sorted(pr.tables.items()) if i not in pr.alias]
    n_u = len(g.candidate_out)                 # controller.patterns: both (2M candidates) or on-first only (M)
    count = f"{'2M' if n_u == 2 else 'M'} = {n_u * M}"
    if g.window:
        structure = (f"Structured solver: per u, a bisection of D (log2 M levels, in the prologue) locates the "
                     f"minimiser; a loop evaluates the {g.window} duties around it (constant trip count).")
    elif unroll:
        structure = f"The {count} candidate evaluations are unrolled: straight-line code, no loops."
    else:
        structure = (f"The {count} candidate evaluations run in {('one loop', 'two loops')[n_u - 1]} "
                     f"of M = {M} iterations (constant trip count).")
    return {
        "value_t": pr.value_t, "index_t": pr.index_t, "register_t": g.number_format.c_type(REGISTER),
        "name": name, "NAME": NAME, "guard": f"{NAME}_H", "version": __version__,
        "spec_sha": spec.source_sha256[:16], "T_s_us": f"{spec.T_s * 1e6:.4g}", "M": M,
        "n_candidates": n_u * M, "tbprd": period - 1, "structure": structure,
        "pwm_note": f"{spec.target.pwm_clock_hz / 1e6:g} MHz / {period} = {contract.pwm_frequency_hz(spec) / 1e3:.2f} kHz",
        "qmacros": _q_macros(NAME, (("in", ins), ("state", state), ("out", outs), ("param", params))),
        "in_fields": [f.as_dict(_width(ins)) for f in ins],
        "state_fields": [f.as_dict(_width(state)) for f in state],
        "out_fields": [f.as_dict(_width(outs)) for f in outs],
        "q_v_C_now": next(f.q for f in ins if f.name == "v_C"),
        "q_d": next(n.q for n in g.nodes if n.op == "loopvar"),
        "duty_table": ", ".join(pr.lit(v) for v in pr.d_ints),
        "duty_values": ", ".join(f"{dv:g}" for dv in g.duty_set),
        "cmpa_table": ", ".join(f"{c}u" for c in contract.cmpa_table(spec, g.duty_set)),
        "init_lines": _init_lines(spec, state, next(f.q for f in ins if f.name == "v_C"), pr),
        "prologue": pr.branched_block(prologue_nodes(g, branches.outputs(g))),
        "best_decl": [f"{pr.value_t} best_J = {g.number_format.c_max(VALUE)};", f"{pr.flag_t} best_u = 0;",
                      f"{pr.index_t} best_j = 0;"]
                     + [f"{pr.value_t} best_{k} = 0;" for k in contract.names(contract.PAYLOAD) if k != "J"],
        "loops": _candidate_loops(spec, g, pr, unroll), "epilogue": _epilogue(spec, g, pr, state),
        "tables": [] if unroll else tables,
        "param_fields": [f.as_dict(_width(params)) for f in params] if params else [],
        "param_init": [f"p->{f.name} = {pr.lit(fmt.quantise(nominal[f.name], f.q))};   /* {nominal[f.name]:.6g} */"
                       if f.name in nominal else f"p->{f.name} = {pr.lit(0)};   /* computed by {name}_update() */"
                       for f in params],
        "update": update_lines(g) if g.update is not None else [],
        "update_every": spec.update_every,
        "step_args": (f"{name}_state_t *s, const {name}_params_t *p, const {name}_in_t *in, {name}_out_t *out"
                      if params else f"{name}_state_t *s, const {name}_in_t *in, {name}_out_t *out"),
        "unroll": unroll, "structured": bool(g.window),
        "preamble": list(fmt.preamble), "fmt_title": fmt.title, "fmt_value_doc": fmt.value_doc, "d_note": fmt.note(next(n.q for n in g.nodes if n.op == "loopvar")),
        "v_C_now_note": fmt.note(next(f.q for f in ins if f.name == "v_C")), "runtime_header": fmt.runtime_header,
    }


def template_env() -> jinja2.Environment:
    """The Jinja2 templates, loaded from the installed package data (works from a wheel)."""
    root = resources.files(TEMPLATE_PACKAGE)

    def load(name: str):
        path = root / name
        if not path.is_file():
            return None
        return path.read_text(encoding="utf-8"), None, lambda: True
    return jinja2.Environment(loader=jinja2.FunctionLoader(load), keep_trailing_newline=True,
                              undefined=jinja2.StrictUndefined, autoescape=False)


# ---------------------------------------------------------------------------------------
# The runtime header: only the helpers the generated functions call (as CasADi's auxiliaries)
# ---------------------------------------------------------------------------------------
RUNTIME_HELPERS = ("pec_from_u32", "pec_wrap32", "pec_add_w", "pec_sub_w", "pec_neg_w", "pec_dot", "pec_sat64",
                   "pec_mpy_c", "pec_mpy", "pec_mpy_hi", "pec_mpy32", "pec_rmpy", "pec_rsmpy", "pec_sat_c", "pec_sat",
                   "pec_min", "pec_max", "pec_shl", "pec_udiv", "pec_div_shl", "pec_div_shr", "pec_ratio01")
HELPER_NEEDS = {"pec_mpy": ("pec_mpy_c",), "pec_mpy_hi": ("pec_mpy_c",), "pec_mpy32": ("pec_mpy_c", "pec_from_u32"),
                "pec_mpy_c": ("pec_wrap32",), "pec_rmpy": ("pec_wrap32",), "pec_rsmpy": ("pec_sat64",),
                "pec_sat": ("pec_sat_c",), "pec_div_shl": ("pec_udiv",), "pec_div_shr": ("pec_udiv",),
                "pec_ratio01": ("pec_udiv",), "pec_udiv": ("pec_from_u32",), "pec_wrap32": ("pec_from_u32",),
                "pec_add_w": ("pec_from_u32",), "pec_sub_w": ("pec_from_u32",), "pec_neg_w": ("pec_from_u32",),
                "pec_shl": ("pec_from_u32",), "pec_dot": ("pec_from_u32",)}


def used_helpers(sources) -> tuple[str, ...]:
    """The runtime helpers the C sources call, closed under what each helper calls."""
    found = set()
    for text in sources:
        found.update(re.findall(r"\b(pec_[a-z0-9_]+)\s*\(", text))
    need = {h for h in found if h in RUNTIME_HELPERS}
    stack = list(need)
    while stack:
        for dep in HELPER_NEEDS.get(stack.pop(), ()):
            if dep not in need:
                need.add(dep)
                stack.append(dep)
    return tuple(h for h in RUNTIME_HELPERS if h in need)


def render_runtime(helpers=RUNTIME_HELPERS) -> str:
    """``pecgen_iq.h`` with ``helpers`` (default: all of them, e.g. for the primitive tests)."""
    return template_env().get_template("pecgen_iq.h.j2").render(version=__version__, used=set(helpers))


def render_tanh() -> str:
    """``pecgen_tanh.h``: the table kernel of the ``tanh`` operation, emitted where it is used."""
    lit = qformat.Q.c_literal                # the table kernel is the Q format's own (IQ30)
    table = [", ".join(lit(v) for v in F.TANH_TABLE[k:k + 6]) for k in range(0, len(F.TANH_TABLE), 6)]
    return template_env().get_template("pecgen_tanh.h.j2").render(
        version=__version__, n=F.TANH_N, rows=table, frac_bits=F.TANH_FRAC_BITS, tanh_err=f"{F.TANH_ERR:.3g}")


def render(spec: Spec, g: Graph) -> dict[str, str]:
    """File name -> contents of the step's sources (``pecgen_iq.h``: :func:`render_runtime`;
    a float32 step brings its own helpers, ``pecgen_f32.h``)."""
    env = template_env()
    ctx = context(spec, g)
    files = {
        f"{ctx['name']}.h": env.get_template("controller.h.j2").render(**ctx),
        f"{ctx['name']}.c": env.get_template("controller.c.j2").render(**ctx),
    }
    if ctx["runtime_header"] == F32_HEADER:
        files[F32_HEADER] = render_f32_runtime(g.number_format, [files[f"{ctx['name']}.c"]])
    return files


F32_HEADER = "pecgen_f32.h"
F32_HELPERS = ("pec_fmin", "pec_fmax", "pec_fsat", "pec_finv_est", "pec_fdiv", "pec_fratio01")
F32_NEEDS = {"pec_fratio01": ("pec_fdiv",), "pec_fdiv": ("pec_finv_est",)}


def render_f32_runtime(fmt, sources) -> str:
    """``pecgen_f32.h`` with the helpers the sources call (the division as the format's)."""
    found = set()
    for text in sources:
        found.update(h for h in re.findall(r"\b(pec_f[a-z0-9_]+)\s*\(", text) if h in F32_HELPERS)
    stack = list(found)
    while stack:
        for dep in F32_NEEDS.get(stack.pop(), ()):
            if dep == "pec_finv_est" and fmt.division.name != "newton":
                continue
            if dep not in found:
                found.add(dep)
                stack.append(dep)
    return template_env().get_template("pecgen_f32.h.j2").render(
        version=__version__, used=found, division=fmt.division.name, unit=fmt.unit)


def with_runtime(files: dict[str, str]) -> dict[str, str]:
    """Add ``pecgen_iq.h`` holding exactly the helpers the .c files use, where a file includes it
    (a float32 step alone does not)."""
    out = dict(files)
    used = used_helpers(t for n, t in files.items() if n.endswith(".c"))
    if used or any('#include "pecgen_iq.h"' in t for t in files.values()):
        out["pecgen_iq.h"] = render_runtime(used)
    return out


def render_host_batch(spec: Spec, g: Graph) -> str:
    return template_env().get_template("host_batch.c.j2").render(**context(spec, g))
