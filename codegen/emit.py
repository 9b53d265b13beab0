"""Emission: the analysed IR -> C statements (a small C printer) -> Jinja2 templates.

The printer turns each node into one ``const int32_t name = expr;`` statement using the
recipes of :func:`codegen.fixed.plan`; the templates only lay the statements out.
Output is deterministic: no timestamps, no dict-order or hash-seed dependence.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import jinja2

from . import __version__
from . import fixed as F
from .emulator import duty_table, table_values
from .ir import LEAF_OPS, Graph, loop_body, prologue_nodes
from .ranges import payload_q
from .model import nominal_model_params
from .spec import Spec

TEMPLATES = Path(__file__).resolve().parent.parent / "templates"

IN_DOCS = {"i_L": "inductor current, A", "v_C": "output (capacitor) voltage, V", "v_in": "input voltage, V"}
STATE_DOCS = {
    "u_prev": "switch state decided last period (0/1)",
    "d_prev": "duty decided last period",
    "G_hat": "filtered load conductance 1/R, S (Eq. 25)",
    "v_C_prev": "last period's v_C, V (Eq. 23)",
    "i_D_avg": "model's average diode current over the last period, A",
    "integ": "outer voltage-loop integrator, A",
}
OUT_DOCS = {
    "u": "optimal switch state u^{k,opt} (Eq. 28)",
    "d_index": "index of d^{k,opt} in D",
    "d": "optimal duty d^{k,opt}",
    "cmpa": "ePWM CMPA for d^{k,opt}",
    "J": "cost of the chosen candidate (Eq. 27)",
    "i_L_pred": "predicted i_L^{k+1}, A (Eq. 22)",
    "v_C_pred": "predicted v_C^{k+1}, V (Eq. 22)",
    "i_D_avg_pred": "predicted average diode current, A",
    "d_ss": "steady-state duty d_ss (Eq. 26)",
    "i_L_ref": "inductor-current reference, A",
    "G_f": "load conductance used this period, S",
}
DIAGNOSTICS = ("d_ss", "i_L_ref", "G_f")
PARAM_DOCS = {
    "TsL": "T_s / L, A per V per period", "TsC": "T_s / C, V per A per period", "CTs": "C / T_s, A per V",
    "R_L_hat": "inductor DCR R_L, ohm", "R_C_hat": "capacitor ESR R_C, ohm",
}


@dataclass(frozen=True)
class Field:
    name: str
    ctype: str
    q: int | None
    doc: str

    def as_dict(self, width: int) -> dict:
        doc = self.doc + (f", IQ{self.q}" if self.q is not None else "")
        return {"name": self.name, "ctype": self.ctype, "doc": doc, "pad": max(1, width - len(self.name))}


def cmpa_table(spec: Spec, duties) -> list[int]:
    """ePWM compare values round(d * (TBPRD + 1)) for the duties D."""
    period = tbprd(spec) + 1
    return [round(dv * period) for dv in duties]


def tbprd(spec: Spec) -> int:
    """ePWM up-count period register: f_pwm = EPWMCLK / (TBPRD + 1), nearest to f_s."""
    return max(1, round(spec.target.pwm_clock_hz / spec.f_s) - 1)


def interface(g: Graph) -> tuple[list[Field], list[Field], list[Field]]:
    """The in/state/out struct fields, in order (the ctypes harness uses the same order)."""
    leaf_q = {n.name: n.q for n in g.nodes if n.op in ("input", "state", "param", "loopvar")}
    ins = [Field(n, "int32_t", leaf_q[n], IN_DOCS[n]) for n in ("i_L", "v_C", "v_in")]
    state = [Field(n, "int16_t" if n == "u_prev" else "int32_t", None if n == "u_prev" else leaf_q[n],
                   STATE_DOCS[n]) for n in ("u_prev", "d_prev", "G_hat", "v_C_prev", "i_D_avg", "integ")]
    outs = [Field("u", "int16_t", None, OUT_DOCS["u"]), Field("d_index", "int16_t", None, OUT_DOCS["d_index"]),
            Field("d", "int32_t", leaf_q["d"], OUT_DOCS["d"]), Field("cmpa", "uint16_t", None, OUT_DOCS["cmpa"])]
    outs += [Field(k, "int32_t", payload_q(g, k), OUT_DOCS[k]) for k in ("J", "i_L_pred", "v_C_pred", "i_D_avg_pred")]
    outs += [Field(k, "int32_t", g.nodes[g.prologue_out[k]].q, OUT_DOCS[k]) for k in DIAGNOSTICS]
    return ins, state, outs


def param_fields(g: Graph) -> list[Field]:
    """The model coefficients the step reads from its params argument (empty: compiled in)."""
    return [Field(n.name, "int32_t", n.q, PARAM_DOCS[n.name]) for n in g.nodes if n.op == "param"]


class CPrinter:
    """Names nodes and prints each as a C expression."""

    def __init__(self, g: Graph, inputs: dict[str, str] | None = None):
        self.g = g
        self.inputs = inputs or {}              # input leaf -> C expression (default in->name)
        self.j: int | None = None             # set while printing an unrolled candidate
        loopvar = [n for n in g.nodes if n.op == "loopvar"]      # none in a straight-line function
        self.tables = table_values(g) if loopvar else {}
        self.d_ints = duty_table(g) if loopvar else []
        self.names: dict[int, str] = {}
        used: set[str] = {"d", "j", "s", "in", "out"}
        for i, n in enumerate(g.nodes):
            if n.op in LEAF_OPS:
                continue
            base = n.name or f"t{i}"
            name = base if base not in used else f"{base}_{i}"
            used.add(name)
            self.names[i] = name

    def ref(self, i: int) -> str:
        n = self.g.nodes[i]
        if n.op == "input":
            return self.inputs.get(n.name, f"in->{n.name}")
        if n.op == "state":
            return f"(int32_t)s->{n.name}" if n.name == "u_prev" else f"s->{n.name}"
        if n.op == "param":
            return f"p->{n.name}"
        if n.op == "loopvar":
            return "d" if self.j is None else f"INT32_C({self.d_ints[self.j]})"
        if n.op == "const":
            return f"INT32_C({F.plan(n, [])['int']})"
        return self.names[i]

    def operand(self, i: int, qt: int) -> str:
        """Node i as an operand in IQqt; a constant is shifted here, not in the C."""
        n = self.g.nodes[i]
        if n.op == "const":
            return f"INT32_C({int(F.align(F.plan(n, [])['int'], n.q, qt))})"
        return self.aligned(self.ref(i), n.q, qt)

    @staticmethod
    def aligned(expr: str, qf: int, qt: int) -> str:
        if qf > qt:
            return f"({expr} >> {qf - qt})"
        if qf < qt:
            return f"pec_shl({expr}, {qt - qf})"
        return expr

    def expr(self, i: int) -> str:
        n = self.g.nodes[i]
        args = [self.g.nodes[a] for a in n.args]
        refs = [self.ref(a) for a in n.args]
        p = F.plan(n, args)
        if n.op in ("add", "sub", "min", "max", "neg"):
            xs = [self.operand(a, qt) for a, (_, qt) in zip(n.args, p["align"])]
            if n.op == "add":
                return f"{xs[0]} + {xs[1]}"
            if n.op == "sub":
                return f"{xs[0]} - {xs[1]}"
            if n.op == "neg":
                return f"-{xs[0]}"
            return f"pec_{n.op}({xs[0]}, {xs[1]})"
        if n.op == "mul":
            if "pow2" in p:        # multiply by 2^e: a shift (x >> (s - e) or x * 2^(e - s))
                k, e = p["pow2"]
                return self.aligned(refs[k], p["shift"], e)
            return f"pec_mpy({refs[0]}, {refs[1]}, {p['shift']})"
        if n.op == "div":
            s = p["shift"]
            return f"pec_div_shl({refs[0]}, {refs[1]}, {s})" if s >= 0 else f"pec_div_shr({refs[0]}, {refs[1]}, {-s})"
        if n.op == "ratio01":
            xs = [self.operand(a, qt) for a, (_, qt) in zip(n.args, p["align"])]
            return f"pec_ratio01({xs[0]}, {xs[1]})"
        if n.op == "sat":
            return f"pec_sat({refs[0]}, INT32_C({p['lo']}), INT32_C({p['hi']}))"
        if n.op == "tanh":
            return f"pec_tanh({refs[0]}, {p['qx'] - F.TANH_STEP_BITS})"
        raise ValueError(n.op)

    def table_name(self, i: int) -> str:
        return f"tab_{self.names[i]}"

    def statement(self, i: int) -> str:
        n = self.g.nodes[i]
        lo, hi = n.interval
        if n.table:
            rhs = f"{self.table_name(i)}[j]" if self.j is None else f"INT32_C({int(self.tables[i][0][self.j])})"
        else:
            rhs = self.expr(i)
        return f"const int32_t {self.names[i]} = {rhs};   /* [{lo:.6g}, {hi:.6g}] IQ{n.q} */"


def context(spec: Spec, g: Graph, unroll: bool | None = None) -> dict:
    """Everything the templates need, computed here (templates stay thin)."""
    pr = CPrinter(g)
    unroll = spec.target.unroll if unroll is None else unroll
    name = spec.c_prefix
    NAME = name.upper()
    ins, state, outs = interface(g)
    M = len(g.duty_set)
    q_d = next(n.q for n in g.nodes if n.op == "loopvar")
    period = tbprd(spec) + 1
    f_pwm = spec.target.pwm_clock_hz / period
    best_names = list(next(iter(g.candidate_out.values())))
    bq = {k: payload_q(g, k) for k in best_names}

    tables = [{"name": pr.table_name(i), "entries": ", ".join(f"INT32_C({int(v)})" for v in vals),
               "doc": f"[{g.nodes[i].interval[0]:.6g}, {g.nodes[i].interval[1]:.6g}] IQ{g.nodes[i].q}"}
              for i, (vals, _) in sorted(pr.tables.items())]
    best_decl = ["int32_t best_J = INT32_MAX;", "int16_t best_u = 0;", "int16_t best_j = 0;"]
    best_decl += [f"int32_t best_{k} = 0;" for k in best_names if k != "J"]
    loops = []
    for u_ in sorted(g.candidate_out):
        out = g.candidate_out[u_]
        upd = [f"best_J = {pr.aligned(pr.ref(out['J']), g.nodes[out['J']].q, bq['J'])};",
               f"best_u = {u_};", "best_j = j;"]
        upd += [f"best_{k} = {pr.aligned(pr.ref(out[k]), g.nodes[out[k]].q, bq[k])};"
                for k in best_names if k != "J"]
        body = loop_body(g, u_)
        unrolled = []
        if unroll:
            for j in range(M):
                pr.j = j
                unrolled.append({"j": j, "d": f"{g.duty_set[j]:g}", "body": [pr.statement(i) for i in body],
                                 "J": pr.aligned(pr.ref(out["J"]), g.nodes[out["J"]].q, bq["J"]),
                                 "on_better": [ln.replace("best_j = j;", f"best_j = {j};") for ln in upd]})
            pr.j = None
        loops.append({
            "u": u_, "doc": "on first, then off" if u_ == 1 else "off first, then on",
            "body": [pr.statement(i) for i in body],
            "J": pr.aligned(pr.ref(out["J"]), g.nodes[out["J"]].q, bq["J"]),
            "on_better": upd, "unrolled": unrolled,
        })
    if spec.controller.model == "switched":
        for lp in loops:
            lp["doc"] = f"switch held {'on' if lp['u'] else 'off'} for the whole period"

    epi = ["out->u = best_u;", "out->d_index = best_j;", f"out->d = {name}_duty_table[best_j];",
           f"out->cmpa = {name}_cmpa_table[best_j];", "out->J = best_J;"]
    epi += [f"out->{k} = best_{k};" for k in best_names if k != "J"]
    epi += [f"out->{k} = {pr.ref(g.prologue_out[k])};" for k in DIAGNOSTICS]
    state_q = {f.name: f.q for f in state}
    for st, src in g.state_update.items():
        if src == "u":
            epi.append(f"s->{st} = best_u;")
        elif src == "d":
            epi.append(f"s->{st} = {pr.aligned(f'{name}_duty_table[best_j]', q_d, state_q[st])};")
        elif src in g.prologue_out:
            node = g.nodes[g.prologue_out[src]]
            epi.append(f"s->{st} = {pr.aligned(pr.ref(g.prologue_out[src]), node.q, state_q[st])};")
        else:
            epi.append(f"s->{st} = {pr.aligned('best_' + src, bq[src], state_q[st])};")

    init = {"u_prev": "0", "d_prev": f"{name}_duty_table[0]", "v_C_prev": "v_C_now", "i_D_avg": "0", "integ": "0",
            "G_hat": f"INT32_C({F.quantise(1.0 / spec.converter.R_load, state_q['G_hat'])})"}
    init_lines = [f"s->{f.name} = {init[f.name]};" for f in state]
    params = param_fields(g)
    nominal = nominal_model_params(spec) if params else {}
    param_init = [f"p->{f.name} = INT32_C({F.quantise(nominal[f.name], f.q)});   /* {nominal[f.name]:.6g} */"
                  for f in params]

    def width(fields):
        return max(len(f.name) for f in fields) + 2

    qmacros = [(f"{NAME}_Q_{f.name.upper()}", f.q, f"IQ format of {kind} {f.name}")
               for kind, fields in (("in", ins), ("state", state), ("out", outs), ("param", param_fields(g)))
               for f in fields if f.q is not None]
    wq = max(len(m[0]) for m in qmacros) + 2
    return {
        "name": name, "NAME": NAME, "guard": f"{NAME}_H", "version": __version__,
        "spec_sha": spec.source_sha256[:16], "T_s_us": f"{spec.T_s * 1e6:.4g}", "M": M,
        "n_candidates": 2 * M, "tbprd": tbprd(spec),
        "pwm_note": f"{spec.target.pwm_clock_hz / 1e6:g} MHz / {period} = {f_pwm / 1e3:.2f} kHz",
        "qmacros": [{"name": n_, "value": v, "doc": d_, "pad": wq - len(n_) - len(str(v))} for n_, v, d_ in qmacros],
        "in_fields": [f.as_dict(width(ins)) for f in ins],
        "state_fields": [f.as_dict(width(state)) for f in state],
        "out_fields": [f.as_dict(width(outs)) for f in outs],
        "q_v_C_prev": state_q["v_C_prev"], "q_d": q_d,
        "duty_table": ", ".join(f"INT32_C({v})" for v in pr.d_ints),
        "cmpa_table": ", ".join(f"{c}u" for c in cmpa_table(spec, g.duty_set)),
        "init_lines": init_lines,
        "prologue": [pr.statement(i) for i in prologue_nodes(g)],
        "best_decl": best_decl, "loops": loops, "epilogue": epi, "tables": [] if unroll else tables,
        "param_fields": [f.as_dict(width(params)) for f in params] if params else [], "param_init": param_init,
        "step_args": (f"{name}_state_t *s, const {name}_params_t *p, const {name}_in_t *in, {name}_out_t *out"
                      if params else f"{name}_state_t *s, const {name}_in_t *in, {name}_out_t *out"),
        "unroll": unroll,
    }


def template_env() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), keep_trailing_newline=True,
                              undefined=jinja2.StrictUndefined, autoescape=False)


def render(spec: Spec, g: Graph) -> dict[str, str]:
    """File name -> contents of the firmware sources for ``spec``."""
    env = template_env()
    ctx = context(spec, g)
    return {
        "pecgen_iq.h": env.get_template("pecgen_iq.h.j2").render(version=__version__),
        f"{ctx['name']}.h": env.get_template("controller.h.j2").render(**ctx),
        f"{ctx['name']}.c": env.get_template("controller.c.j2").render(**ctx),
    }


def render_host_batch(spec: Spec, g: Graph) -> str:
    return template_env().get_template("host_batch.c.j2").render(**context(spec, g))
