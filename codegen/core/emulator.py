"""Bit-exact emulator: the IR interpreted in numpy, vectorised over test vectors.

It computes exactly what the generated C computes: the same node order, and each operation
as the graph's number format lowers it (``Graph.number_format``: Q-format integers in int64,
:mod:`codegen.fxp.qformat`, or float32, :mod:`codegen.f32.float32`); alongside each value, a
per-vector bound on its distance from the real-valued result (running error analysis).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.core.ir import Graph, loop_body, payload_q, prologue_nodes
from codegen.core.model import window_start_name


@dataclass
class StepResult:
    """Results for N vectors, as the C stores them (ints in the graph's Q formats, or float32)."""
    u: np.ndarray
    d_index: np.ndarray
    outputs: dict[str, np.ndarray]        # J, i_L_pred, v_C_pred, i_D_avg_pred at payload Q; prologue ones
    J_all: np.ndarray                     # (N, 2M) stored, candidate k = u*M + j, each at its node's Q
    J_all_q: tuple[int, ...]
    J_err: np.ndarray                     # (N, 2M) running error bounds (real units)
    pred_err: dict[str, np.ndarray]       # chosen candidate's bounds for the payloads
    evaluated: np.ndarray | None = None   # (N, 2M) bool: the candidates the solver evaluated


def duty_table(g: Graph) -> list:
    """D in the loop variable's format: the values the C's duty table holds."""
    q_d = next(n.q for n in g.nodes if n.op == "loopvar")
    return [g.number_format.quantise(dv, q_d) for dv in g.duty_set]


def table_values(g: Graph) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Compile-time tables: each table node evaluated for every duty in D (index j), with its
    running error bound; the C reads the same integers from a const array."""
    fmt = g.number_format
    loopvar = next(i for i, n in enumerate(g.nodes) if n.op == "loopvar")
    q_d = g.nodes[loopvar].q
    d_q = np.array(duty_table(g), dtype=fmt.dtype)
    vals = {loopvar: d_q}
    errs = {loopvar: np.abs(np.array(g.duty_set) - fmt.real(d_q, q_d))}
    out = {}
    M = len(d_q)
    for i, n in enumerate(g.nodes):
        if n.op == "const":
            vals[i] = np.full(M, fmt.stored(n), dtype=fmt.dtype)
            errs[i] = np.full(M, n.err)
        elif n.variant and n.op != "loopvar" and all(a in vals for a in n.args):
            args = [g.nodes[a] for a in n.args]
            ops = [vals[a] for a in n.args]
            vals[i] = np.broadcast_to(fmt.evaluate(n, args, ops), (M,)).astype(fmt.dtype)
            errs[i] = np.broadcast_to(fmt.running_error(n, args, ops, [errs[a] for a in n.args], vals[i]), (M,))
            if n.table:
                out[i] = (vals[i], errs[i])
    return out


def window_index(g: Graph, vals: dict[int, np.ndarray], u_: int) -> np.ndarray:
    """The structured solver's first duty index for u, per vector: the prologue's j_lo_u (an
    integer held as a value) as the C reads it: ``j_lo >> q`` in Q format, a cast in float."""
    i = g.prologue_out[window_start_name(u_)]
    return g.number_format.index(vals[i], g.nodes[i].q)


def run_straight(g: Graph, leaves: dict[str, np.ndarray]) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """A loop-free graph (e.g. the PINN) on N vectors: every node's value and running error bound."""
    fmt = g.number_format
    n_vec = len(next(iter(leaves.values())))
    vals: dict[int, np.ndarray] = {}
    errs: dict[int, np.ndarray] = {}
    for i, n in enumerate(g.nodes):
        if n.op in ("input", "state", "param"):
            vals[i] = np.asarray(leaves[n.name], dtype=fmt.dtype)
            errs[i] = np.zeros(n_vec)
        elif n.op == "const":
            vals[i] = np.full(n_vec, fmt.stored(n), dtype=fmt.dtype)
            errs[i] = np.full(n_vec, n.err)
        else:
            args = [g.nodes[a] for a in n.args]
            ops = [vals[a] for a in n.args]
            vals[i] = np.broadcast_to(fmt.evaluate(n, args, ops), (n_vec,)).astype(fmt.dtype)
            errs[i] = np.broadcast_to(fmt.running_error(n, args, ops, [errs[a] for a in n.args], vals[i]), (n_vec,))
    return vals, errs


class _Nodes:
    """Every node's value (per vector, as the C stores it) and running error bound, as the C
    evaluates them: leaves and constants first, then each node on request (a table node reads its row)."""

    def __init__(self, g: Graph, leaves: dict[str, np.ndarray], with_errors: bool, on_eval):
        self.g, self.with_errors, self.on_eval = g, with_errors, on_eval
        self.fmt = fmt = g.number_format
        self.n_vec = len(next(iter(leaves.values())))
        self.vals: dict[int, np.ndarray] = {}
        self.errs: dict[int, np.ndarray] = {}
        self.loopvar = None
        for i, n in enumerate(g.nodes):
            if n.op in ("input", "state", "param"):
                self.vals[i] = np.asarray(leaves[n.name], dtype=fmt.dtype)
                self.errs[i] = np.zeros(self.n_vec)
            elif n.op == "loopvar":
                self.loopvar = i
            elif n.op == "const":
                self.vals[i] = np.full(self.n_vec, fmt.stored(n), dtype=fmt.dtype)
                self.errs[i] = np.full(self.n_vec, n.err)
        self.tables = table_values(g)

    def ev(self, i: int, j=0) -> None:
        n, vals, errs, n_vec, fmt = self.g.nodes[i], self.vals, self.errs, self.n_vec, self.fmt
        if n.table:       # j: one index, or one per vector (the structured solver's window)
            vals[i] = np.broadcast_to(self.tables[i][0][j], (n_vec,)).astype(fmt.dtype)
            errs[i] = np.broadcast_to(self.tables[i][1][j], (n_vec,))
            return
        args = [self.g.nodes[a] for a in n.args]
        if self.on_eval is not None:
            self.on_eval(i, n, [vals[a] for a in n.args])
        ops = [vals[a] for a in n.args]
        vals[i] = np.broadcast_to(fmt.evaluate(n, args, ops), (n_vec,)).astype(fmt.dtype)
        if self.with_errors:
            errs[i] = np.broadcast_to(fmt.running_error(n, args, ops, [errs[a] for a in n.args], vals[i]), (n_vec,))


class _ArgMin:
    """Eq. 28 as the C's loop keeps it: the best candidate so far and its payloads (each at
    its payload Q), ties to the lowest index as the enumeration; every candidate's J kept."""

    def __init__(self, g: Graph, n_vec: int, with_errors: bool):
        M = len(g.duty_set)
        self.g, self.M, self.with_errors, self.fmt = g, M, with_errors, g.number_format
        dt = self.fmt.dtype
        self.names = list(next(iter(g.candidate_out.values())))
        self.best_q = {k: payload_q(g, k) for k in self.names}
        self.best = {k: np.zeros(n_vec, dtype=dt) for k in self.names}
        self.best_err = {k: np.zeros(n_vec) for k in self.names}
        self.best_J = np.full(n_vec, self.fmt.largest, dtype=dt)
        self.best_k = np.zeros(n_vec, dtype=np.int64)
        self.J_all = np.full((n_vec, 2 * M), self.fmt.largest, dtype=dt)   # a candidate not evaluated keeps the largest
        self.J_err = np.zeros((n_vec, 2 * M))
        self.J_q = [0, 0]                      # per u; a pattern the spec leaves out keeps 0 (its J stays INT32_MAX)
        self.rows = np.arange(n_vec)
        self.evaluated = np.zeros((n_vec, 2 * M), dtype=bool)

    def offer(self, u_: int, j, nodes: _Nodes) -> None:
        """Candidate k = u M + j, its payloads just evaluated."""
        g, rows, vals, errs = self.g, self.rows, nodes.vals, nodes.errs
        out = g.candidate_out[u_]
        jn = g.nodes[out["J"]]
        self.J_q[u_] = jn.q
        k = u_ * self.M + j
        self.evaluated[rows, k] = True
        self.J_all[rows, k] = vals[out["J"]]
        if self.with_errors:
            self.J_err[rows, k] = errs[out["J"]]
        fmt = self.fmt
        J_c = fmt.align(vals[out["J"]], jn.q, self.best_q["J"])
        better = (J_c < self.best_J) | ((J_c == self.best_J) & (k < self.best_k))   # ties: the lowest index
        self.best_J = np.where(better, J_c, self.best_J)
        self.best_k = np.where(better, k, self.best_k)
        for name in self.names:
            node = g.nodes[out[name]]
            self.best[name] = np.where(better, fmt.align(vals[out[name]], node.q, self.best_q[name]), self.best[name])
            if self.with_errors:
                e = errs[out[name]] + fmt.align_loss(node.q, self.best_q[name])
                self.best_err[name] = np.where(better, e, self.best_err[name])


def run(g: Graph, leaves: dict[str, np.ndarray], with_errors: bool = True, on_eval=None) -> StepResult:
    """Evaluate the step for every vector; ``leaves`` maps input/state names to stored values.
    ``on_eval(i, node, operand values)``, if given, sees every evaluation (e.g. which branch
    a ratio01 takes, for the timing check)."""
    nodes = _Nodes(g, leaves, with_errors, on_eval)
    n_vec = nodes.n_vec
    for i in prologue_nodes(g):
        nodes.ev(i)
    fmt = g.number_format
    q_d = g.nodes[nodes.loopvar].q
    d_table = np.array(duty_table(g), dtype=fmt.dtype)
    d_err = np.abs(np.array(g.duty_set) - fmt.real(d_table, q_d))
    best = _ArgMin(g, n_vec, with_errors)
    for u_ in sorted(g.candidate_out):
        body = loop_body(g, u_)
        for entry in g.candidate_indices(u_):
            j = window_index(g, nodes.vals, u_) + int(entry) if isinstance(entry, str) else np.full(n_vec, entry)
            nodes.vals[nodes.loopvar] = d_table[j]
            nodes.errs[nodes.loopvar] = d_err[j]
            for i in body:
                nodes.ev(i, j)
            best.offer(u_, j, nodes)
    outputs = dict(best.best)
    for name, idx in g.prologue_out.items():
        outputs[name] = nodes.vals[idx] if idx in nodes.vals else np.full(n_vec, fmt.stored(g.nodes[idx]), dtype=fmt.dtype)
    return StepResult(u=best.best_k // best.M, d_index=best.best_k % best.M, outputs=outputs, J_all=best.J_all,
                      J_all_q=tuple(best.J_q), J_err=best.J_err, pred_err=best.best_err, evaluated=best.evaluated)
