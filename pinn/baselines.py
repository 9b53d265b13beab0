"""Baselines for the PINN's identification (issue 12, item 4), on the same windows and data as
the Cramér-Rao bound (pinn/identifiability.py): a batch least-squares fit of the same
physics, and an extended Kalman filter on [i_L, v_C, L, C, R, R_L, R_C].

The fit is the maximum-likelihood estimate under the CRLB's noise model: Levenberg-Marquardt
on the whitened residuals of the exact window simulation, over theta and the nuisance
parameters (the window's start, a load step's prior load), from a prior that is off by the
PINN's drift ranges. An efficient estimator reaches the CRLB; its RMS error against the CRLB
says how much of the bound a real fit attains on one window.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.spec.schema import Spec

from . import identifiability as I


@dataclass
class Fit:
    p: np.ndarray            # the estimate (8 entries, as identifiability.nominal_parameters)
    cost: float              # whitened residual sum of squares
    iterations: int
    converged: bool


def _predict(spec: Spec, rows: np.ndarray, win: I.Window, instants: list[int]) -> np.ndarray:
    y, _ = I.simulate(rows, win, spec.converter.V_in, spec.T_s)
    return y[:, :, instants, :]


def least_squares(spec: Spec, win: I.Window, instants: list[int], y: np.ndarray, p0: np.ndarray,
                  free: list[int], max_iter: int = 30) -> Fit:
    """Levenberg-Marquardt on (y - model(p)) / sigma over the entries ``free`` of p, in units
    relative to p0 (the prior) for the positive parameters."""
    sigma = I.adc_sigma(spec)
    scale = np.where(np.abs(p0) > 0, np.abs(p0), 1.0)
    p = p0.copy()
    lam = 1e-3

    def residual(rows):
        return ((y[None] - _predict(spec, rows, win, instants)) / sigma).reshape(len(rows), -1)

    r = residual(p[None])[0]
    cost = float(r @ r)
    for it in range(1, max_iter + 1):
        h = I.REL_STEP * scale[free]
        rows = np.repeat(p[None], 2 * len(free), 0)
        for k, j in enumerate(free):
            rows[2 * k, j] += h[k]
            rows[2 * k + 1, j] -= h[k]
        res = residual(rows)
        J = ((res[0::2] - res[1::2]) / (2 * h[:, None])).T * scale[free]        # d r / d (p / scale)
        g, H = J.T @ r, J.T @ J
        while True:
            step = np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-30), -g)
            trial = p.copy()
            trial[free] += step * scale[free]
            if np.any(trial[[0, 1, 2, 3, 4]] <= 0) or (len(trial) > 7 and trial[7] <= 0):
                lam *= 10
                if lam > 1e12:
                    return Fit(p, cost, it, False)
                continue
            r_t = residual(trial[None])[0]
            c_t = float(r_t @ r_t)
            if c_t < cost:
                lam = max(lam / 10, 1e-12)
                p, r, old, cost = trial, r_t, cost, c_t
                break
            lam *= 10
            if lam > 1e12:
                return Fit(p, cost, it, False)
        if abs(old - cost) <= 1e-10 * max(cost, 1.0) and np.max(np.abs(step)) < 1e-8:
            return Fit(p, cost, it, True)
    return Fit(p, cost, max_iter, False)


def monte_carlo(spec: Spec, kind: str, periods: int, samples_per_period: int, trials: int, seed: int = 0,
                prior_error: float = 0.1, with_ekf: bool = True) -> dict:
    """RMS error of the least-squares fit over ``trials`` noise realisations, against the CRLB
    on the same window: per parameter, relative RMS error, CRLB and their ratio."""
    rng = np.random.default_rng(seed)
    win = I.window(spec, kind, periods)
    p_true = I.nominal_parameters(spec)
    p_true[5:7] = I.periodic_orbit(spec, p_true, win.d[0], bool(win.before[0]))
    instants = [I.INSTANTS.index(i) for i in I.SAMPLINGS[samples_per_period]]
    clean = _predict(spec, p_true[None], win, instants)[0]
    F, _ = I.fisher_per_period(spec, kind, periods)
    bound = I.crlb(F[:, instants].sum(axis=(0, 1)), p_true, kind)
    free = list(range(7)) + ([7] if kind == "load_step" else [])
    sigma = I.adc_sigma(spec)
    errs, errs_ekf, converged = [], [], 0
    for _ in range(trials):
        y = clean + rng.standard_normal(clean.shape) * sigma
        p0 = p_true.copy()
        p0[:5] *= 1 + prior_error * rng.choice([-1.0, 1.0], 5)        # the prior: off by the drift
        if kind == "load_step":
            p0[7] *= 1 + prior_error
        fit = least_squares(spec, win, instants, y, p0, free)
        converged += fit.converged
        errs.append((fit.p[:5] - p_true[:5]) / p_true[:5])
        if with_ekf:
            e = ekf(spec, win, instants, y, p0, prior_error)
            errs_ekf.append((e[:5] - p_true[:5]) / p_true[:5])
    errs = np.array(errs)
    rms = np.sqrt(np.mean(errs ** 2, axis=0))
    mean = np.mean(errs, axis=0)
    return {"excitation": kind, "periods": periods, "samples_per_period": samples_per_period, "trials": trials,
            "converged": int(converged), "prior_error": prior_error,
            "rms_rel": dict(zip(I.PARAMS, map(float, rms))), "mean_rel": dict(zip(I.PARAMS, map(float, mean))),
            "crlb_rel": dict(zip(I.PARAMS, map(float, bound))),
            "rms_over_crlb": dict(zip(I.PARAMS, map(float, rms / bound))),
            **({"ekf_rms_rel": dict(zip(I.PARAMS, map(float, np.sqrt(np.mean(np.array(errs_ekf) ** 2, axis=0))))),
                "ekf_rms_over_crlb": dict(zip(I.PARAMS, map(float, np.sqrt(np.mean(np.array(errs_ekf) ** 2, axis=0))
                                                             / bound)))} if with_ekf else {})}


def ekf(spec: Spec, win: I.Window, instants: list[int], y: np.ndarray, p0: np.ndarray,
        prior_error: float, prior_sigma: np.ndarray | None = None) -> np.ndarray:
    """An extended Kalman filter on s = [i_L, v_C, L, C, R, R_L, R_C], one step per period:
    the period's samples (at ``instants``) are the measurement h(s), the next period's start
    f(s), both from the exact simulation, their Jacobians by central differences. The
    parameters are constants (no process noise); at a load step (known, as for the batch fit)
    the load's variance is reset to the prior's. Returns the estimate at the window's end
    (8 entries, as identifiability.nominal_parameters; the nuisance entries as estimated).
    The parameters' prior sigma is twice ``prior_error`` of p0, or ``prior_sigma`` (absolute,
    5 entries) where given."""
    sigma = I.adc_sigma(spec)
    V_in, T_s = spec.converter.V_in, spec.T_s
    s = np.r_[p0[5:7], p0[:5]]
    scale = np.abs(s) + np.array([0.1, 0.1, 0, 0, 0, 0, 0])
    # the start within 0.1 A and 0.1 V; each parameter's prior sigma twice the prior's error
    sd = 2 * prior_error * np.abs(p0[:5]) if prior_sigma is None else np.asarray(prior_sigma, dtype=float)
    P = np.diag(np.r_[(0.1 ** 2, 0.1 ** 2), sd ** 2])
    Q = np.diag(np.r_[(1e-6, 1e-6), np.zeros(5)]) ** 2
    Rm = np.diag(np.tile(sigma ** 2, len(instants)))
    n = len(s)
    for k in range(len(win.d)):
        if k > 0 and win.before[k - 1] and not win.before[k]:
            P[4, :], P[:, 4] = 0.0, 0.0
            P[4, 4] = (prior_error * s[4]) ** 2 * 4                 # the load stepped: its prior again
        h = I.REL_STEP * scale
        rows = np.repeat(s[None], 2 * n + 1, 0)
        for j in range(n):
            rows[2 * j + 1, j] += h[j]
            rows[2 * j + 2, j] -= h[j]
        p_rows = np.column_stack([rows[:, 2:7], rows[:, 0:2], rows[:, 4]])   # the load after and before: one R
        samp, end = I.simulate(p_rows, I.Window(win.d[k:k + 1], np.array([False])), V_in, T_s)
        meas = samp[:, 0, instants, :].reshape(len(rows), -1)
        Hm = ((meas[1::2] - meas[2::2]) / (2 * h[:, None])).T
        nxt = np.column_stack([end, rows[:, 2:7]])
        F = ((nxt[1::2] - nxt[2::2]) / (2 * h[:, None])).T
        # update with this period's samples, then predict the next period's start
        S = Hm @ P @ Hm.T + Rm
        K = np.linalg.solve(S, Hm @ P).T
        innov = y[k].reshape(-1) - meas[0]
        s_upd = s + K @ innov
        P_upd = (np.eye(n) - K @ Hm) @ P
        P_upd = 0.5 * (P_upd + P_upd.T)
        # the filter's f is evaluated at the prior point: shift by F (s_upd - s) (first order)
        s = nxt[0] + F @ (s_upd - s)
        s[2:] = np.maximum(s[2:], 1e-12)
        P = F @ P_upd @ F.T + Q
    out = p0.copy()
    out[:5], out[5:7] = s[2:], s[:2]
    return out
