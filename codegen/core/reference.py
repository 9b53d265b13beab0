"""Float reference: CasADi functions built from the same step program.

No equation is written here: the step program is lowered to the raw IR (:func:`ir.lower`,
real-valued: no folding, no Q formats) and each node is translated to CasADi SX by its
operation's ``casadi`` entry in the operation table (:mod:`codegen.core.ops`). The reference
evaluates every candidate in float64 and takes the arg-min with the same lowest-index tie
rule as the C. (tests/test_model.py checks it against sympy's own evaluation.)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from codegen.core import model as M
from codegen.core import ops
from codegen.core.ir import Graph, lower


def graph_to_casadi(g: Graph, leaves: dict[str, ca.SX]) -> list:
    """Every node of ``g`` as CasADi SX (or MX, if the leaves are MX), leaves from ``leaves``
    (name -> SX)."""
    kind = type(next(iter(leaves.values())))
    sx: list = []
    for n in g.nodes:
        if n.op in ("input", "state", "param", "loopvar"):
            sx.append(leaves[n.name])
        else:
            sx.append(ops.op(n.op).casadi(n, [sx[a] for a in n.args]))
    return [v if isinstance(v, kind) else kind(v) for v in sx]


VECTORISE_FROM = 2_000   # vectors from which evaluate() runs each function once on whole rows


class _Rows:
    """The reference's functions with every leaf a row of n values (MX): each operation runs
    once on the whole row, as numpy would, where ``Function.map`` runs the scalar SX
    function n times: about three times faster on 100,000 vectors. The same operations, the
    results equal to the scalar functions' to a few ulp (SX folds some constants as it builds
    an expression; tests/test_model.py)."""

    def __init__(self, g: Graph, leaf_names, n: int):
        leaves = {k: ca.MX.sym(k, 1, n) for k in leaf_names}
        leaves["d"] = ca.MX.sym("d", 1, n)
        mx = graph_to_casadi(g, leaves)
        ins = [leaves[k] for k in leaf_names]
        self.n = n
        self.prologue = ca.Function("prologue_rows", ins, [mx[i] for i in g.prologue_out.values()])
        self.candidate = {u_: ca.Function(f"candidate_rows_u{u_}", ins + [leaves["d"]],
                                          [mx[g.candidate_out[u_][k]] for k in M.PAYLOAD])
                          for u_ in sorted(g.candidate_out)}

    def row(self, v) -> np.ndarray:
        return np.broadcast_to(np.asarray(v, dtype=float).ravel(), (self.n,))


@dataclass
class Reference:
    """``prologue``: leaves -> named prologue values; ``candidate[u]``: (leaves, d) -> payload."""
    program: M.StepProgram
    leaf_names: tuple[str, ...]
    prologue: ca.Function
    candidate: dict[int, ca.Function]
    step: ca.Function            # leaves -> (k_opt, J_opt): the whole 2M enumeration, for codegen
    graph: Graph | None = None   # the raw IR the functions were lowered from (evaluate's row functions)
    _rows_cache: dict = field(default_factory=dict, repr=False)

    def evaluate(self, leaves: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Float64 evaluation on N vectors (SI units). Returns J_all (N, 2M), i_L/v_C/i_D
        predictions (N, 2M), prologue values and the decision k = u*M + j: ``k_opt`` the
        solver's (over the candidates it evaluates, ``evaluated``), ``k_opt_enumerate`` over
        all 2M."""
        n = len(next(iter(leaves.values())))
        X = np.vstack([np.asarray(leaves[k], dtype=float) for k in self.leaf_names])
        out: dict[str, np.ndarray] = {}
        Mn = len(self.program.duty_set)
        cols = {k: np.zeros((n, 2 * Mn)) for k in M.PAYLOAD}
        cols["J"][:] = np.inf                      # a pattern the spec leaves out (controller.patterns) is never chosen
        if n >= VECTORISE_FROM and self.graph is not None:
            rows = self._rows(n)
            X_rows = [X[i:i + 1, :] for i in range(X.shape[0])]
            pro = rows.prologue(*X_rows)
            pro = pro if isinstance(pro, (list, tuple)) else [pro]
            cand = {u_: (lambda dv, f=f: f(*X_rows, np.full((1, n), dv))) for u_, f in rows.candidate.items()}
            as_array = rows.row
        else:
            pro = self.prologue.map(n)(X)
            pro = pro if isinstance(pro, (list, tuple)) else [pro]
            fmap = {u_: f.map(n) for u_, f in self.candidate.items()}
            cand = {u_: (lambda dv, f=f: f(X, np.full((1, n), dv))) for u_, f in fmap.items()}

            def as_array(v):
                return np.asarray(v).ravel()
        for name, val in zip(self.prologue.name_out(), pro):
            out[name] = as_array(val)
        for u_ in sorted(self.candidate):
            for j, dv in enumerate(self.program.duty_set):
                for name, val in zip(M.PAYLOAD, cand[u_](dv)):
                    cols[name][:, u_ * Mn + j] = as_array(val)
        out.update({f"{k}_all": v for k, v in cols.items()})
        out["k_opt_enumerate"] = np.argmin(cols["J"], axis=1)       # first minimum: the lowest index wins
        out["evaluated"] = self.evaluated(out)
        out["k_opt"] = np.argmin(np.where(out["evaluated"], cols["J"], np.inf), axis=1)
        return out

    def _rows(self, n: int) -> _Rows:
        if n not in self._rows_cache:
            self._rows_cache.clear()               # one size at a time: each holds its own graph
            self._rows_cache[n] = _Rows(self.graph, self.leaf_names, n)
        return self._rows_cache[n]

    def evaluated(self, prologue: dict[str, np.ndarray]) -> np.ndarray:
        """(N, 2M) mask of the candidates the solver evaluates: all of D for 'enumerate'; for
        'structured' the window of K duties from j_lo_u (float)."""
        Mn = len(self.program.duty_set)
        n = len(prologue[next(iter(self.prologue.name_out()))])
        K = self.program.solver_window
        mask = np.zeros((n, 2 * Mn), dtype=bool)
        if not K:
            for u_ in self.candidate:
                mask[:, u_ * Mn:(u_ + 1) * Mn] = True
            return mask
        rows = np.arange(n)
        for u_ in sorted(self.candidate):
            j_lo = np.rint(prologue[M.window_start_name(u_)]).astype(int)
            for k in range(K):
                mask[rows, u_ * Mn + j_lo + k] = True
        return mask


def build_reference(prog: M.StepProgram) -> Reference:
    leaf_names = prog.inputs + prog.state + prog.model_params
    X = ca.SX.sym("x", len(leaf_names))
    dsym = ca.SX.sym("d")
    leaves = {n: X[i] for i, n in enumerate(leaf_names)}
    leaves["d"] = dsym
    g = lower(prog)
    sx = graph_to_casadi(g, leaves)
    prologue = ca.Function("prologue", [X], [sx[i] for i in g.prologue_out.values()], ["x"], list(g.prologue_out))
    cand = {u_: ca.Function(f"candidate_u{u_}", [X, dsym], [sx[g.candidate_out[u_][k]] for k in M.PAYLOAD],
                            ["x", "d"], list(M.PAYLOAD)) for u_ in sorted(g.candidate_out)}
    Mn = len(prog.duty_set)
    step_J = [(u_ * Mn + j, cand[u_](X, dv)[0]) for u_ in sorted(cand) for j, dv in enumerate(prog.duty_set)]
    # arg-min with lowest-index ties, as a branch-free chain (CasADi has no argmin)
    best_k, best_J = ca.SX(step_J[0][0]), step_J[0][1]
    for k, Jk in step_J[1:]:
        better = Jk < best_J
        best_k = ca.if_else(better, k, best_k)
        best_J = ca.if_else(better, Jk, best_J)
    step = ca.Function("mpc_step_float", [X], [best_k, best_J], ["x"], ["k_opt", "J_opt"])
    return Reference(prog, leaf_names, prologue, cand, step, g)
