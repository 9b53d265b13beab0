"""Equivalence: generated C (gcc + ctypes) vs bit-exact emulator vs CasADi float reference.

* C vs emulator must agree bit for bit on every output and state field.
* C vs float: the same (u, d) decision, except at *near-ties*: vectors where the float
  costs of the two decisions differ by no more than the sum of their proven fixed-point
  error bounds (per-vector running error analysis, :func:`codegen.fxp.fixed.running_error`).
  Every candidate's |J_fixed - J_float| is also checked against its bound.
"""
from __future__ import annotations

import csv
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.check.hostbuild import build_host
from codegen.core import contract, emulator
from codegen.core.ir import payload_q
from codegen.core.model import model_param_intervals
from codegen.core.reference import build_reference
from codegen.emit import printer as emit
from codegen.pipeline import Compiled

FLOAT_SLACK = 1e-9   # float64 round-off of the reference itself, relative (far below any LSB here)


@dataclass
class Vectors:
    """N test vectors: integer leaves as the C reads them, and the same values in SI units."""
    ints: dict[str, np.ndarray]
    si: dict[str, np.ndarray]


def make_vectors(comp: Compiled, n: int, seed: int = 0) -> Vectors:
    """Seeded vectors: half near the operating point, half anywhere in the envelope, a few
    beyond it (the C saturates), and exact edge values (i_L = 0, envelope corners)."""
    spec = comp.spec
    env, ctl = spec.envelope, spec.controller
    rng = np.random.default_rng(seed)
    near = rng.random(n) < 0.5
    G_lo, G_hi = 1 / env.R_load[1], 1 / env.R_load[0]
    Vo = spec.converter.V_o_ref
    si = {
        "i_L": np.where(near, rng.uniform(-0.5, 8.0, n), rng.uniform(env.i_L[0] - 1, env.i_L[1] + 1, n)),
        "v_C": np.where(near, Vo + rng.normal(0, 0.5, n), rng.uniform(env.v_C[0] - 1, env.v_C[1] + 2, n)),
        "v_in": np.where(near, spec.converter.V_in + rng.normal(0, 0.3, n), rng.uniform(env.V_in[0] - 1, env.V_in[1] + 1, n)),
        "u_prev": rng.integers(0, 2, n).astype(float),
        **({"off_last": rng.integers(0, 2, n).astype(float)} if contract.esr_state(spec) else {}),
        "d_prev": rng.choice(np.array(ctl.duty_set), n),
        "G_hat": np.exp(rng.uniform(np.log(G_lo), np.log(G_hi), n)),
        "integ": rng.uniform(-ctl.integrator_limit, ctl.integrator_limit, n),
    }
    if spec.ratings is not None:       # mostly running; some vectors with a trip latched or UVLO engaged
        n_retry = float(contract.retry_periods(spec) or 1)
        si["trip"] = np.where(rng.random(n) < 0.9, 0.0, np.round(rng.uniform(0, n_retry, n)))
        si["uvlo"] = (rng.random(n) < 0.05).astype(float)
        si["d_prev"] = np.where(rng.random(n) < 0.03, 0.0, si["d_prev"])
        if spec.ratings.frozen_after:       # mostly counting from 0; some near and at the trip
            nf = float(spec.ratings.frozen_after)
            si["frozen"] = np.where(rng.random(n) < 0.8, 0.0, np.round(rng.uniform(nf - 3, nf, n)))
    for k, (lo, hi) in model_param_intervals(spec).items() if comp.program.model_params else ():
        si[k] = rng.uniform(lo, hi, n)
    si["v_C_prev"] = np.clip(np.where(rng.random(n) < 0.8, si["v_C"] + rng.normal(0, 0.02, n),
                                      rng.uniform(*env.v_C, n)), *env.v_C)
    if spec.ratings is not None and spec.ratings.frozen_after:      # some samples equal to the last (a frozen sensor)
        last = "v_C_seen" if contract.frozen_seen_state(spec) else "v_C_prev"
        si[last] = np.where(rng.random(n) < 0.15, np.clip(si["v_C"], *env.v_C), si["v_C_prev"])
    si["i_D_avg"] = rng.uniform(0, 1, n) * np.clip(si["i_L"], 0, env.i_L[1])
    if contract.observer_state(spec):        # mostly near the sample; some anywhere (a transient, a bad sample)
        si["v_C_prior"] = np.clip(np.where(rng.random(n) < 0.8, si["v_C"] + rng.normal(0, 0.05, n),
                                           rng.uniform(*env.v_C, n)), *env.v_C)
    N = spec.update_every
    if N > 1:                # the window: mostly mid-window, some at its end (the step hands a snapshot over)
        si["n_win"] = np.where(rng.random(n) < 0.3, float(N - 1), rng.integers(0, N, n).astype(float))
        i_mean = rng.uniform(0, 1, n) * np.clip(si["i_L"], 0, env.i_L[1])
        si["i_D_sum"] = i_mean * si["n_win"]
        si["i_D_win"] = rng.uniform(0, 1, n) * np.clip(si["i_L"], 0, env.i_L[1]) * N
        si["v_C_win"] = np.clip(si["v_C"] + rng.normal(0, 0.05, n), *env.v_C)
        si["v_C_prev"] = np.clip(np.where(rng.random(n) < 0.8, si["v_C_win"] + rng.normal(0, 0.05, n),
                                          rng.uniform(*env.v_C, n)), *env.v_C)
        si["v_in_win"] = np.clip(si["v_in"] + rng.normal(0, 0.05, n), *env.V_in)
    zero = rng.random(n) < 0.05                     # DCM: the period starts at i_L = 0
    si["i_L"][zero] = 0.0
    if n >= 8:                                      # envelope corners
        si["i_L"][:4] = [env.i_L[0], env.i_L[1], 0.0, env.i_L[1]]
        si["v_C"][:4] = [env.v_C[0], env.v_C[1], env.v_C[1], env.v_C[0]]
        si["v_in"][:4] = [env.V_in[0], env.V_in[1], env.V_in[0], env.V_in[1]]
    return quantised(comp, si)


def leaf_formats(comp: Compiled) -> dict[str, int]:
    """The Q format of each of the step's leaves (inputs, state, params), by name."""
    return {nd.name: nd.q for nd in comp.graph.nodes if nd.op in ("input", "state", "param")}


def quantised(comp: Compiled, si: dict[str, np.ndarray]) -> Vectors:
    """Vectors from SI values of the step's leaves: each rounded onto its Q format (saturated
    to int32), and the SI values the reference sees set to exactly what the C sees."""
    q = leaf_formats(comp)
    fmt = comp.graph.number_format
    flags = {s.name for s in contract.ALL_STATE if s.kind != contract.VALUE}
    ints = {k: np.round(np.asarray(v, dtype=float)).astype(np.int64) if k in flags and q[k] is None
            else fmt.store(v, q[k]) for k, v in si.items()}
    return Vectors(ints, {k: fmt.real(ints[k], q[k]) for k in ints})


def run_c(comp: Compiled, vec: Vectors, workdir: Path | None = None, extra_cflags: list[str] | None = None):
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="pecgen-verify-")
        workdir = Path(tmp.name)
    host = build_host(comp, workdir, extra_cflags)
    n = len(next(iter(vec.ints.values())))
    inputs = np.stack([vec.ints[k] for k in host.in_names], axis=1)
    state = np.stack([vec.ints[k] for k in host.state_names], axis=1)
    # the params <spec>_update() computes are not inputs: they start as 0 and it overwrites them
    params = np.stack([vec.ints.get(k, np.zeros(n, dtype=np.int64)) for k in host.param_names], axis=1) \
        if host.param_names else None
    out, st = host.batch(inputs, state, params)
    f_in, f_st, f_out, f_par = host.floats
    res = {k: _stored(out[:, i], k in f_out) for i, k in enumerate(host.out_names)}
    res.update({f"next_{k}": _stored(st[:, i], k in f_st) for i, k in enumerate(host.state_names)})
    for st_name in comp.program.update_owned:         # the slow task's own state lives in params
        res[f"next_{st_name}"] = _stored(host.params_out[:, host.param_names.index(st_name)], st_name in f_par)
    if tmp is not None:
        tmp.cleanup()
    return res


def _stored(col: np.ndarray, is_float: bool) -> np.ndarray:
    """A column as the C stored it: int64 for integers, float64 for a float32 field's values."""
    return col.astype(np.float64) if is_float else col.astype(np.int64)


def differs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per vector: not the same stored value (for floats, the sign of a zero counts too)."""
    a, b = np.asarray(a), np.asarray(b)
    out = a != b
    if a.dtype.kind == "f" or b.dtype.kind == "f":
        out |= np.signbit(a.astype(np.float64)) != np.signbit(b.astype(np.float64))
    return out


def emulate(comp: Compiled, vec: Vectors):
    r = emulator.run(comp.graph, vec.ints)
    M = len(comp.graph.duty_set)
    q_d = next(nd.q for nd in comp.graph.nodes if nd.op == "loopvar")
    d_tab = np.array(emulator.duty_table(comp.graph))
    cmpa = np.array(contract.cmpa_table(comp.spec, comp.graph.duty_set))
    out = {"u": r.u, "d_index": r.d_index, "d": d_tab[r.d_index], "cmpa": cmpa[r.d_index]}
    for k in ("J", "i_L_pred", "v_C_pred", "i_D_avg_pred") + emit.DIAGNOSTICS:
        out[k] = r.outputs[k]
    _, state_fields, _ = emit.interface(comp.graph)
    st_q = {f.name: f.q for f in state_fields}
    g = comp.graph
    align = g.number_format.align
    for st, src in g.state_update.items():
        if src == "u":
            out[f"next_{st}"] = r.u
        elif src == "d":
            out[f"next_{st}"] = align(d_tab[r.d_index], q_d, st_q[st])
        elif src in g.prologue_out:
            out[f"next_{st}"] = align(r.outputs[src], g.nodes[g.prologue_out[src]].q, st_q[st])
        else:
            out[f"next_{st}"] = align(r.outputs[src], payload_q(g, src), st_q[st])
    if "update_due" in g.prologue_out:
        out["update_due"] = align(r.outputs["update_due"], g.nodes[g.prologue_out["update_due"]].q, 0)
    if "protect" in g.prologue_out:       # a rating tripped: the switch held off (the C's epilogue)
        out["protect"] = align(r.outputs["protect"], g.nodes[g.prologue_out["protect"]].q, 0)
        held = out["protect"] != 0
        for k, v in contract.HELD_OFF.items():
            out[k] = np.where(held, int(v), out[k])
        for st, src in g.state_update.items():
            if src in ("u", "d"):
                out[f"next_{st}"] = np.where(held, 0, out[f"next_{st}"])
    return out, r, M


def verify(comp: Compiled, n: int = 100_000, seed: int = 0) -> dict:
    vec = make_vectors(comp, n, seed)
    c = run_c(comp, vec)
    e, r, M = emulate(comp, vec)
    fields = sorted(c)
    diff = {k: int(np.count_nonzero(differs(c[k], e[k]))) for k in fields}
    mismatch_rows = np.zeros(n, dtype=bool)
    for k in fields:
        mismatch_rows |= differs(c[k], e[k])

    ref = build_reference(comp.program).evaluate(vec.si)
    g = comp.graph
    fmt = g.number_format
    J_fix = np.hstack([fmt.real(r.J_all[:, :M], r.J_all_q[0]), fmt.real(r.J_all[:, M:], r.J_all_q[1])])
    J_f, J_bound, held, k_c = _decisions(c, r, M, ref)
    bound_violations = int(np.count_nonzero((np.abs(J_fix - J_f) > J_bound) & r.evaluated))
    # the float arg-min over the candidates the C evaluated (structured: its window)
    k_f = np.argmin(np.where(r.evaluated, J_f, np.inf), axis=1)
    rows = np.arange(n)
    differ = k_c != k_f
    gap = J_f[rows, k_c] - J_f[rows, k_f]
    near = differ & (gap <= J_bound[rows, k_c] + J_bound[rows, k_f])
    mismatch_float = differ & ~near

    errs = {}
    pred_bound_violations = 0
    same = ~differ
    for k in ("i_L_pred", "v_C_pred", "J"):
        fixed_val = fmt.real(c[k], payload_q(g, k))
        float_val = ref[f"{k}_all"][rows, k_f]
        d_abs = np.abs(fixed_val - float_val)[same]
        errs[k] = float(d_abs.max()) if d_abs.size else 0.0
        bound = r.pred_err[k][same] + FLOAT_SLACK * (1 + np.abs(float_val[same]))
        pred_bound_violations += int(np.count_nonzero(d_abs > bound))
    for k in emit.DIAGNOSTICS:
        fixed_val = fmt.real(c[k], g.nodes[g.prologue_out[k]].q)
        errs[k] = float(np.max(np.abs(fixed_val - ref[k])))
    static = {k: float(max(g.nodes[p[k]].err for p in g.candidate_out.values())) for k in ("J", "i_L_pred", "v_C_pred")}
    vs_enum = vs_enumeration(J_f, J_bound, k_c, ref["k_opt_enumerate"], held)
    ctl = comp.spec.controller
    if ctl.solver == "structured" and vs_enum["mismatch"]:     # the window missed the arg-min: say how to widen it
        vs_enum["fix"] = (f"controller.solver_window: {ctl.solver_window} duties missed the enumeration's arg-min; "
                          f"raise it to {ctl.solver_window + 1} or more, or use controller.solver: enumerate")
    return {
        "spec": comp.spec.name,
        "vectors": n,
        "seed": seed,
        "mismatch_vs_emulator": int(mismatch_rows.sum()),
        "mismatch_vs_emulator_by_field": diff,
        "mismatch_vs_float": int(mismatch_float.sum()),
        "near_ties_vs_float": int(near.sum()),
        "near_tie_fraction": float(near.sum() / n),
        "decision_agreement": float(np.mean(~differ)),
        "held_off_by_protection": int(held.sum()),
        "max_abs_error": errs,
        "error_bound_static": static,
        "error_bound_running_max": {"J": float(r.J_err.max()),
                                    "i_L_pred": float(r.pred_err["i_L_pred"].max()),
                                    "v_C_pred": float(r.pred_err["v_C_pred"].max())},
        "bound_violations": bound_violations + pred_bound_violations,
        "solver": comp.spec.controller.solver,
        "vs_enumeration": vs_enum,
        "passed": bool(mismatch_rows.sum() == 0 and mismatch_float.sum() == 0
                       and bound_violations + pred_bound_violations == 0 and near.sum() <= 0.001 * n
                       and vs_enum["mismatch"] == 0),
        "failed_because": [why for why, bad in (
            (f"{int(mismatch_rows.sum())} vectors differ between the C and the emulator", mismatch_rows.sum()),
            (f"{int(mismatch_float.sum())} decisions differ from exact arithmetic beyond the proven bounds",
             mismatch_float.sum()),
            (f"{bound_violations + pred_bound_violations} values outside their proven error bound",
             bound_violations + pred_bound_violations),
            (f"near-ties {100 * near.sum() / n:.3f} % of the vectors, above the 0.1 % limit", near.sum() > 0.001 * n),
            (f"{vs_enum['mismatch']} decisions differ from the enumeration's", vs_enum["mismatch"])) if bad],
    }


def _decisions(out: dict, r, M: int, ref: dict):
    """The float costs of every candidate, their fixed-point error bounds (plus the float's
    slack), the vectors held off by the protection and the decision k = u M + j of ``out``
    (the C's or the emulator's outputs, bit-exact with each other)."""
    J_f = ref["J_all"]
    J_bound = r.J_err + FLOAT_SLACK * (1 + np.abs(J_f))
    held = out["protect"] != 0 if "protect" in out else np.zeros(len(J_f), dtype=bool)
    # held off, the decision is the switch off; its arg-min (bit-exact: the emulator's) is still compared
    k = np.where(held, r.u * M + r.d_index, out["u"] * M + out["d_index"])
    return J_f, J_bound, held, k


def window_check(comp: Compiled, n: int = 100_000, seed: int = 0) -> dict:
    """The solver's decisions against the float enumeration on verify's vectors (the same n
    and seed give the same vectors), from the emulator alone: verify's ``vs_enumeration``
    without compiling the C, which is bit-exact with the emulator (verify checks that).
    ``pecgen new`` sizes controller.solver_window with it."""
    vec = make_vectors(comp, n, seed)
    e, r, M = emulate(comp, vec)
    ref = build_reference(comp.program).evaluate(vec.si)
    J_f, J_bound, held, k = _decisions(e, r, M, ref)
    return vs_enumeration(J_f, J_bound, k, ref["k_opt_enumerate"], held)


ENUMERATION_TIE = 1e-3   # structured vs enumerate: a different decision within 0.1 % of the best cost (issue 9)


def vs_enumeration(J_f: np.ndarray, J_bound: np.ndarray, k: np.ndarray, k_enum: np.ndarray,
                   held: np.ndarray) -> dict:
    """The solver's decisions ``k`` against the float enumeration of all 2M candidates: equal,
    or a near-tie (its float cost within 0.1 % of the minimum, or within the two candidates'
    proven fixed-point error bounds), else a mismatch. Vectors held
    off by the protection do not count (their decision is the switch off either way). For
    'enumerate' this compares the C's decision with the same float arg-min verify checks."""
    rows = np.arange(len(k))
    differ = (k != k_enum) & ~held
    J_min = J_f[rows, k_enum]
    slack = np.maximum(J_min * ENUMERATION_TIE, J_bound[rows, k] + J_bound[rows, k_enum])
    near = differ & (J_f[rows, k] - J_min <= slack)
    return {"vectors": int((~held).sum()), "equal": int((~differ & ~held).sum()), "near_ties": int(near.sum()),
            "mismatch": int((differ & ~near).sum()),
            "worst_excess": float(np.max((J_f[rows, k] - J_min) / np.maximum(J_min, 1e-300), initial=0.0, where=~held))}


def write_vectors_csv(comp: Compiled, n: int, path: Path, seed: int = 0) -> Path:
    """``pecgen vectors``: every input and state the step reads and every output it writes, SI units."""
    vec = make_vectors(comp, n, seed)
    e, _, _ = emulate(comp, vec)
    g = comp.graph
    ins, state, outs = emit.interface(g)
    cols: dict[str, np.ndarray] = {}
    for f in ins + state + emit.param_fields(g):
        cols[f.name] = vec.si[f.name]
    for f in outs:
        v = e[f.name]
        cols[f.name] = v * 2.0 ** -f.q if f.q is not None else v
    for f in state:
        v = e[f"next_{f.name}"]
        cols[f"next_{f.name}"] = v * 2.0 ** -f.q if f.q is not None else v
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for i in range(n):
            w.writerow([_fmt(cols[k][i]) for k in cols])
    return path


def _fmt(x) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 2 ** 31 else repr(float(x))
