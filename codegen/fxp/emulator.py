"""Bit-exact emulator: the IR interpreted in numpy int64, vectorised over test vectors.

It computes exactly what the generated C computes (same node order, same integer
recipes from the operation table, :mod:`codegen.core.ops`), and alongside each value a per-vector bound on
its distance from the real-valued result (running error analysis).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.core.ir import Graph, loop_body, prologue_nodes
from codegen.core.model import window_start_name
from codegen.fxp import fixed as F
from codegen.fxp import qformat
from codegen.fxp.ranges import payload_q


@dataclass
class StepResult:
    """Fixed-point results for N vectors (ints in the Q formats of the graph)."""
    u: np.ndarray
    d_index: np.ndarray
    outputs: dict[str, np.ndarray]        # J, i_L_pred, v_C_pred, i_D_avg_pred at payload Q; prologue ones
    J_all: np.ndarray                     # (N, 2M) int, candidate k = u*M + j, each at its node's Q
    J_all_q: tuple[int, ...]
    J_err: np.ndarray                     # (N, 2M) running error bounds (real units)
    pred_err: dict[str, np.ndarray]       # chosen candidate's bounds for the payloads
    evaluated: np.ndarray | None = None   # (N, 2M) bool: the candidates the solver evaluated


def duty_table(g: Graph) -> list[int]:
    """D in the loop variable's IQ format: the integers the C's duty table holds."""
    q_d = next(n.q for n in g.nodes if n.op == "loopvar")
    return [F.quantise(dv, q_d) for dv in g.duty_set]


def table_values(g: Graph) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Compile-time tables: each table node evaluated for every duty in D (index j), with its
    running error bound; the C reads the same integers from a const array."""
    loopvar = next(i for i, n in enumerate(g.nodes) if n.op == "loopvar")
    q_d = g.nodes[loopvar].q
    d_q = np.array(duty_table(g), dtype=np.int64)
    vals = {loopvar: d_q}
    errs = {loopvar: np.abs(np.array(g.duty_set) - d_q * 2.0 ** -q_d)}
    out = {}
    M = len(d_q)
    for i, n in enumerate(g.nodes):
        if n.op == "const":
            vals[i] = np.full(M, qformat.plan(n, [])["int"], dtype=np.int64)
            errs[i] = np.full(M, n.err)
        elif n.variant and n.op != "loopvar" and all(a in vals for a in n.args):
            args = [g.nodes[a] for a in n.args]
            vals[i] = np.broadcast_to(qformat.evaluate(n, args, [vals[a] for a in n.args]), (M,)).astype(np.int64)
            errs[i] = np.broadcast_to(qformat.running_error(n, args, [vals[a] for a in n.args], [errs[a] for a in n.args]), (M,))
            if n.table:
                out[i] = (vals[i], errs[i])
    return out


def window_index(g: Graph, vals: dict[int, np.ndarray], u_: int) -> np.ndarray:
    """The structured solver's first duty index for u, per vector: the prologue's j_lo_u (an
    integer held in IQq) as the C reads it, ``j_lo >> q``."""
    i = g.prologue_out[window_start_name(u_)]
    return vals[i] >> g.nodes[i].q


def run_straight(g: Graph, leaves: dict[str, np.ndarray]) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """A loop-free graph (e.g. the PINN) on N vectors: every node's value and running error bound."""
    n_vec = len(next(iter(leaves.values())))
    vals: dict[int, np.ndarray] = {}
    errs: dict[int, np.ndarray] = {}
    for i, n in enumerate(g.nodes):
        if n.op in ("input", "state", "param"):
            vals[i] = np.asarray(leaves[n.name], dtype=np.int64)
            errs[i] = np.zeros(n_vec)
        elif n.op == "const":
            vals[i] = np.full(n_vec, qformat.plan(n, [])["int"], dtype=np.int64)
            errs[i] = np.full(n_vec, n.err)
        else:
            args = [g.nodes[a] for a in n.args]
            vals[i] = np.broadcast_to(qformat.evaluate(n, args, [vals[a] for a in n.args]), (n_vec,)).astype(np.int64)
            errs[i] = np.broadcast_to(qformat.running_error(n, args, [vals[a] for a in n.args], [errs[a] for a in n.args]),
                                      (n_vec,))
    return vals, errs


def run(g: Graph, leaves: dict[str, np.ndarray], with_errors: bool = True, on_eval=None) -> StepResult:
    """Evaluate the step for every vector; ``leaves`` maps input/state names to int arrays.
    ``on_eval(i, node, operand values)``, if given, sees every evaluation (e.g. which branch
    a ratio01 takes, for the timing check)."""
    n_vec = len(next(iter(leaves.values())))
    vals: dict[int, np.ndarray] = {}
    errs: dict[int, np.ndarray] = {}
    loopvar = None
    for i, n in enumerate(g.nodes):
        if n.op in ("input", "state", "param"):
            vals[i] = np.asarray(leaves[n.name], dtype=np.int64)
            errs[i] = np.zeros(n_vec)
        elif n.op == "loopvar":
            loopvar = i
        elif n.op == "const":
            vals[i] = np.full(n_vec, qformat.plan(n, [])["int"], dtype=np.int64)
            errs[i] = np.full(n_vec, n.err)

    tables = table_values(g)

    def ev(i, j=0):
        n = g.nodes[i]
        if n.table:       # j: one index, or one per vector (the structured solver's window)
            vals[i] = np.broadcast_to(tables[i][0][j], (n_vec,)).astype(np.int64)
            errs[i] = np.broadcast_to(tables[i][1][j], (n_vec,))
            return
        args = [g.nodes[a] for a in n.args]
        if on_eval is not None:
            on_eval(i, n, [vals[a] for a in n.args])
        v = qformat.evaluate(n, args, [vals[a] for a in n.args])
        vals[i] = np.broadcast_to(v, (n_vec,)).astype(np.int64)
        if with_errors:
            errs[i] = np.broadcast_to(qformat.running_error(n, args, [vals[a] for a in n.args],
                                                       [errs[a] for a in n.args]), (n_vec,))

    for i in prologue_nodes(g):
        ev(i)

    M = len(g.duty_set)
    q_d = g.nodes[loopvar].q
    d_table = np.array(duty_table(g), dtype=np.int64)
    d_err = np.abs(np.array(g.duty_set) - d_table * 2.0 ** -q_d)
    names = list(next(iter(g.candidate_out.values())))
    best_q = {k: payload_q(g, k) for k in names}
    best = {k: np.zeros(n_vec, dtype=np.int64) for k in names}
    best_err = {k: np.zeros(n_vec) for k in names}
    best_J = np.full(n_vec, F.INT32_MAX, dtype=np.int64)
    best_k = np.zeros(n_vec, dtype=np.int64)
    J_all = np.full((n_vec, 2 * M), F.INT32_MAX, dtype=np.int64)     # a candidate not evaluated stays at INT32_MAX
    J_err = np.zeros((n_vec, 2 * M))
    J_q = [0, 0]                               # per u; a pattern the spec leaves out keeps 0 (its J stays INT32_MAX)
    rows = np.arange(n_vec)
    evaluated = np.zeros((n_vec, 2 * M), dtype=bool)
    for u_ in sorted(g.candidate_out):
        body = loop_body(g, u_)
        out = g.candidate_out[u_]
        jn = g.nodes[out["J"]]
        J_q[u_] = jn.q
        for entry in g.candidate_indices(u_):
            j = window_index(g, vals, u_) + int(entry) if isinstance(entry, str) else np.full(n_vec, entry)
            vals[loopvar] = d_table[j]
            errs[loopvar] = d_err[j]
            for i in body:
                ev(i, j)
            k = u_ * M + j
            evaluated[rows, k] = True
            J_all[rows, k] = vals[out["J"]]
            if with_errors:
                J_err[rows, k] = errs[out["J"]]
            J_c = F.align(vals[out["J"]], jn.q, best_q["J"])
            better = (J_c < best_J) | ((J_c == best_J) & (k < best_k))     # ties: the lowest index, as enumeration
            best_J = np.where(better, J_c, best_J)
            best_k = np.where(better, k, best_k)
            for name in names:
                node = g.nodes[out[name]]
                best[name] = np.where(better, F.align(vals[out[name]], node.q, best_q[name]), best[name])
                if with_errors:
                    e = errs[out[name]] + F.shift_loss(node.q, best_q[name])
                    best_err[name] = np.where(better, e, best_err[name])
    outputs = dict(best)
    for name, idx in g.prologue_out.items():
        outputs[name] = vals[idx] if idx in vals else np.full(n_vec, qformat.plan(g.nodes[idx], [])["int"])
    return StepResult(u=best_k // M, d_index=best_k % M, outputs=outputs, J_all=J_all,
                      J_all_q=tuple(J_q), J_err=J_err, pred_err=best_err, evaluated=evaluated)
