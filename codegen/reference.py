"""Float reference: CasADi functions built from the same sympy step program.

No equation is written here: each binding of :mod:`codegen.model` is translated node by
node to CasADi SX. The reference evaluates every candidate in float64 and takes the
arg-min with the same lowest-index tie rule as the C.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from . import model as M


def to_casadi(expr: sp.Expr, env: dict, params: dict):
    """Translate a sympy expression to CasADi SX (env: symbol -> SX, params: symbol -> value)."""
    memo: dict = {}

    def tr(e):
        if e in memo:
            return memo[e]
        if e in env:
            r = env[e]
        elif e in params:
            r = float(params[e])
        elif e.is_Number:
            r = float(e)
        elif isinstance(e, M.ratio01):
            r = ca.fmin(1.0, tr(e.args[0]) / tr(e.args[1]))
        elif isinstance(e, sp.Add):
            r = 0
            for a in e.args:
                r = r + tr(a)
        elif isinstance(e, sp.Mul):
            r = 1
            for a in e.args:
                r = r * tr(a)
        elif isinstance(e, sp.Pow) and e.exp.is_Integer:
            base = tr(e.base)
            k = int(e.exp)
            r = base ** k if k > 0 else 1 / (base ** (-k))
        elif isinstance(e, sp.Min):
            r = tr(e.args[0])
            for a in e.args[1:]:
                r = ca.fmin(r, tr(a))
        elif isinstance(e, sp.Max):
            r = tr(e.args[0])
            for a in e.args[1:]:
                r = ca.fmax(r, tr(a))
        else:
            raise TypeError(f"no CasADi translation for {type(e).__name__}: {e}")
        memo[e] = r
        return r

    return tr(expr)


@dataclass
class Reference:
    """``prologue``: leaves -> named prologue values; ``candidate[u]``: (leaves, d) -> payload."""
    program: M.StepProgram
    leaf_names: tuple[str, ...]
    prologue: ca.Function
    candidate: dict[int, ca.Function]
    step: ca.Function            # leaves -> (k_opt, J_all): the whole 2M enumeration, for codegen

    def evaluate(self, leaves: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Float64 evaluation on N vectors (SI units). Returns J_all (N, 2M), i_L/v_C/i_D
        predictions (N, 2M), prologue values and the decision k = u*M + j."""
        n = len(next(iter(leaves.values())))
        X = np.vstack([np.asarray(leaves[k], dtype=float) for k in self.leaf_names])
        out: dict[str, np.ndarray] = {}
        pro = self.prologue.map(n)(X)
        for name, val in zip(self.prologue.name_out(), pro if isinstance(pro, (list, tuple)) else [pro]):
            out[name] = np.asarray(val).ravel()
        Mn = len(self.program.duty_set)
        cols = {k: np.zeros((n, 2 * Mn)) for k in M.PAYLOAD}
        fmap = {u_: f.map(n) for u_, f in self.candidate.items()}
        for u_ in (0, 1):
            for j, dv in enumerate(self.program.duty_set):
                res = fmap[u_](X, np.full((1, n), dv))
                for name, val in zip(self.candidate[u_].name_out(), res):
                    cols[name][:, u_ * Mn + j] = np.asarray(val).ravel()
        out.update({f"{k}_all": v for k, v in cols.items()})
        out["k_opt"] = np.argmin(cols["J"], axis=1)       # first minimum: the lowest index wins
        return out


def build_reference(prog: M.StepProgram) -> Reference:
    leaf_names = prog.inputs + prog.state + prog.model_params
    X = ca.SX.sym("x", len(leaf_names))
    dsym = ca.SX.sym("d")
    env = {sp.Symbol(n, real=True): X[i] for i, n in enumerate(leaf_names)}
    env[M.d] = dsym
    names, exprs = [], []
    for b in prog.prologue:
        env[b.symbol] = to_casadi(b.expr, env, prog.params)
        names.append(b.name)
        exprs.append(env[b.symbol])
    prologue = ca.Function("prologue", [X], exprs, ["x"], names)
    cand = {}
    step_J = []
    for u_ in (0, 1):
        scope = dict(env)
        for b in prog.candidates[u_]:
            scope[b.symbol] = to_casadi(b.expr, scope, prog.params)
        cand[u_] = ca.Function(f"candidate_u{u_}", [X, dsym], [scope[sp.Symbol(k, real=True)] for k in M.PAYLOAD],
                               ["x", "d"], list(M.PAYLOAD))
    for u_ in (0, 1):
        for dv in prog.duty_set:
            step_J.append(cand[u_](X, dv)[0])
    # arg-min with lowest-index ties, as a branch-free chain (CasADi has no argmin)
    best_J, best_k = step_J[0], ca.SX(0)
    for k, Jk in enumerate(step_J[1:], start=1):
        better = Jk < best_J
        best_k = ca.if_else(better, k, best_k)
        best_J = ca.if_else(better, Jk, best_J)
    step = ca.Function("mpc_step_float", [X], [best_k, best_J], ["x"], ["k_opt", "J_opt"])
    return Reference(prog, leaf_names, prologue, cand, step)
