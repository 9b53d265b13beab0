"""The physical limit of identifying the converter (issue 12, item 1): the Cramér-Rao lower
bound (CRLB) on the standard deviation of L, C, R, R_L and R_C that any unbiased estimator
can reach from the ADC's samples.

* The model is the switched circuit of the sympy model (``codegen.core.model.modes``: the on,
  off and DCM modes with R_L and R_C, an ideal switch and diode), propagated exactly:
  matrix exponentials per interval, and the diode's turn-off by Newton on the exact current.
* The measurements are i_L and v_o = c x (the capacitor voltage plus the ESR drop while the
  diode conducts: what makes R_C observable) at the sampling instants, with the spec's ADC:
  white Gaussian noise of ``plant.adc.noise_lsb`` LSB rms plus the quantisation's LSB^2/12.
* The sensitivities dy/dp are central differences of the exact trajectory. p holds theta =
  (L, C, R, R_L, R_C) and what an estimator does not know either: the window's initial i_L
  and v_C and, for a load step, the load before it. The Fisher information is
  F = sum_k J_k^T Sigma^-1 J_k, and a parameter's CRLB is the square root of its diagonal
  entry of F^-1: the nuisance parameters are marginalised, not assumed known.
* Excitation: ``steady`` (d_ss held, from the periodic orbit), ``load_step`` (the load halves
  in the middle of the window, d_ss held), ``dither`` (the FCS-MPC's own: the two duties of D
  around d_ss, alternated by a first-order sigma-delta so that they average d_ss).
* Sampling: one sample per period (its start: what the controller reads) or four (the
  start, mid-on, the turn-off and mid-off: ePWM-triggered SOCs, which the F28379D's four
  ADCs can convert within a period).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from codegen.core import contract
from codegen.core import model as M
from codegen.spec import formulas as design
from codegen.spec.schema import Spec

PARAMS = contract.PINN_PARAMS             # L, C, R, R_L, R_C
NUISANCE = ("i_L0", "v_C0", "R_before")
EXCITATIONS = ("steady", "load_step", "dither")
INSTANTS = ("start", "mid_on", "turn_off", "mid_off")
SAMPLINGS = {1: ("start",), 4: INSTANTS}
WINDOWS = (16, 64, 256, 1024, 4096)
TARGET = 0.01                     # "how long a window each needs for 1 %"
REL_STEP = 1e-5                   # central differences, relative to each parameter
NEWTON_STEPS = 60                 # at most; Newton from the Euler start converges in a few

_MODES: dict | None = None


def _mode_functions() -> dict:
    """Each mode's A, b V_in and c_out entries as numeric functions of (L, C, R, R_L, R_C, V_in)."""
    syms = (M.L, M.C, M.R, M.R_L, M.R_C, M.V_in)
    out = {}
    for name, mode in M.modes().items():
        bv = mode.b * M.V_in
        out[name] = ([[sp.lambdify(syms, mode.A[i, j], "numpy") for j in range(2)] for i in range(2)],
                     [sp.lambdify(syms, bv[i], "numpy") for i in range(2)],
                     [sp.lambdify(syms, mode.c_out[0, j], "numpy") for j in range(2)])
    return out


class _Affine:
    """x' = A x + b for a batch of 2x2 systems (one per parameter set), exact propagation."""

    def __init__(self, A: np.ndarray, b: np.ndarray):
        self.A, self.b = A, b                                  # (n, 2, 2), (n, 2)
        det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
        self.coupled = det != 0
        self._all_coupled, self._none_coupled = bool(self.coupled.all()), not self.coupled.any()
        safe = np.where(self.coupled, det, 1.0)
        # x_ss = -A^-1 b where A is invertible (the on and off modes)
        self.x_ss = -np.stack([(A[:, 1, 1] * b[:, 0] - A[:, 0, 1] * b[:, 1]) / safe,
                               (-A[:, 1, 0] * b[:, 0] + A[:, 0, 0] * b[:, 1]) / safe], -1)
        self._cache: dict[float, np.ndarray] = {}

    def _expm_cached(self, t: np.ndarray | float) -> np.ndarray:
        """e^{At}; the intervals of a window take few lengths (one per duty), so those repeat
        (``t`` a float: the same interval for every parameter set)."""
        if np.ndim(t) == 0:
            key = float(t)
            if key not in self._cache:
                self._cache[key] = self._expm(t)
            return self._cache[key]
        return self._expm(t)

    def _expm(self, t: np.ndarray) -> np.ndarray:
        """e^{A t} by Putzer's formula: e^{s t} [f0 I + f1 (A - s I)], s = tr(A)/2."""
        A = self.A
        s = 0.5 * (A[:, 0, 0] + A[:, 1, 1])
        disc = s * s - (A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0])
        q = np.sqrt(np.abs(disc))
        qt = q * t
        small = qt < 1e-8
        q_safe = np.where(small, 1.0, q)
        f0 = np.where(disc >= 0, np.cosh(qt), np.cos(qt))
        f1 = np.where(small, t, np.where(disc >= 0, np.sinh(qt), np.sin(qt)) / q_safe)
        eye = np.eye(2)[None]
        return np.exp(s * t)[:, None, None] * (f0[:, None, None] * eye + f1[:, None, None] * (A - s[:, None, None] * eye))

    def propagate(self, x: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        # the on and off modes are coupled for every parameter set, the DCM mode for none:
        # compute only the form that is used (the same values as selecting between both)
        if self._all_coupled:
            return self._coupled(x, t)
        if self._none_coupled:
            return self._held(x, t)
        return np.where(self.coupled[:, None], self._coupled(x, t), self._held(x, t))

    def _coupled(self, x: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        E = self._expm_cached(t)
        r = x - self.x_ss
        return self.x_ss + np.stack([E[:, 0, 0] * r[:, 0] + E[:, 0, 1] * r[:, 1],
                                     E[:, 1, 0] * r[:, 0] + E[:, 1, 1] * r[:, 1]], -1)

    def _held(self, x: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        a = self.A[:, 1, 1]                        # the DCM mode: i_L held, v_C decays with a
        a_safe = np.where(a != 0, a, 1.0)
        v = np.where(a != 0, x[:, 1] * np.exp(a * t) + self.b[:, 1] * np.expm1(a * t) / a_safe, x[:, 1] + self.b[:, 1] * t)
        return np.stack([x[:, 0] + self.b[:, 0] * t, v], -1)

    def di_dt(self, x: np.ndarray) -> np.ndarray:
        return self.A[:, 0, 0] * x[:, 0] + self.A[:, 0, 1] * x[:, 1] + self.b[:, 0]


@dataclass(frozen=True)
class Losses:
    """The plant-only losses (spec ``plant``) the controller's model leaves out: the switch's
    R_on in the on mode, the diode's R_D and forward drop V_F in the off mode. None by default:
    the CRLB is of the controller's own model."""
    R_on: float = 0.0
    R_D: float = 0.0
    V_F: float = 0.0

    @staticmethod
    def of_plant(spec: Spec) -> "Losses":
        return Losses(spec.plant.R_on, spec.plant.R_D, spec.plant.V_F)


@dataclass(frozen=True)
class Window:
    """A window's known inputs, per period: the duty d (on first) and whether the load is the
    one before a load step (the nuisance parameter R_before) or the estimated R."""
    d: np.ndarray
    before: np.ndarray
    # per period, the mid-on and mid-off instants as fractions of the on and off times (None:
    # one half; the ePWM's tick grid rounds them)
    mid_on: np.ndarray | None = None
    mid_off: np.ndarray | None = None


def _modes_for(p: np.ndarray, R: np.ndarray, V_in: float, losses: Losses = Losses()) -> dict:
    """The three modes for every parameter set (rows of p: L, C, R, R_L, R_C, ...) at load R.
    ``losses`` enter as the model's own terms: R_on and R_D add to R_L in the on and off
    modes, V_F lowers the off mode's source (R_L and V_in appear there only additively)."""
    global _MODES
    if _MODES is None:
        _MODES = _mode_functions()
    n = len(p)
    L, C, R_L, R_C = p[:, 0], p[:, 1], p[:, 3], p[:, 4]

    extra = {"on": (losses.R_on, 0.0), "off": (losses.R_D, losses.V_F), "dcm": (0.0, 0.0)}
    out = {}
    for name, (A, bv, c) in _MODES.items():
        def ev(f, dR=extra[name][0], dV=extra[name][1]):
            return np.broadcast_to(np.asarray(f(L, C, R, R_L + dR, R_C, V_in - dV), dtype=float), (n,))
        Am = np.stack([np.stack([ev(A[i][j]) for j in range(2)], -1) for i in range(2)], 1)
        out[name] = (_Affine(Am, np.stack([ev(bv[0]), ev(bv[1])], -1)), np.stack([ev(c[0]), ev(c[1])], -1))
    return out


def _off_interval(off: _Affine, dcm: _Affine, x: np.ndarray, h: float, marks: dict, c: dict, t_mid: float):
    """The diode conducts from x for up to h; where i_L reaches zero it turns off (DCM).
    The mid-off sample is taken t_mid after the turn-off."""
    n = len(x)
    end = off.propagate(x, h)
    crossed = end[:, 0] <= 0
    t_z = np.full(n, h)
    if crossed.any():
        lo, hi = np.zeros(n), np.full(n, h)
        rate = off.di_dt(x)
        t_z = np.where(crossed, np.clip(x[:, 0] / np.where(rate < 0, -rate, np.inf), 0, h), h)
        for _ in range(NEWTON_STEPS):
            xt = off.propagate(x, t_z)
            pos = xt[:, 0] > 0
            lo, hi = np.where(pos, t_z, lo), np.where(pos, hi, t_z)
            di = off.di_dt(xt)
            nxt = t_z - xt[:, 0] / np.where(di != 0, di, -1.0)
            nxt = np.where(crossed, np.where((nxt >= lo) & (nxt <= hi), nxt, 0.5 * (lo + hi)), h)
            done = np.max(np.abs(nxt - t_z)) <= 1e-13 * h       # the sensitivities difference this instant
            t_z = nxt
            if done:
                break
    at_z = off.propagate(x, t_z)
    at_z[:, 0] = np.where(crossed, 0.0, at_z[:, 0])
    end = np.where(crossed[:, None], dcm.propagate(at_z, np.where(crossed, h - t_z, 0.0)), end)
    half = t_mid
    conducting = ~crossed | (t_z > t_mid)
    mid = np.where(conducting[:, None], off.propagate(x, half), dcm.propagate(at_z, np.maximum(half - t_z, 0.0)))
    marks["mid_off"] = (mid, np.where(conducting[:, None], c["off"], c["dcm"]))
    return end, np.where(crossed[:, None], c["dcm"], c["off"])


def simulate(p: np.ndarray, win: Window, V_in: float, T_s: float,
             losses: Losses = Losses()) -> tuple[np.ndarray, np.ndarray]:
    """Samples [i_L, v_o] at every instant of INSTANTS in every period of ``win`` for each
    parameter set (rows of p: L, C, R, R_L, R_C, i_L0, v_C0, R_before), and the end states
    (with ``losses``: the plant's R_on, R_D and V_F as well).
    Returns (samples (n, periods, 4, 2), x_end (n, 2)). An instant's v_o uses the topology
    conducting just before it."""
    n = len(p)
    x = p[:, 5:7].copy()
    modes = {False: _modes_for(p, p[:, 2], V_in, losses), True: _modes_for(p, p[:, 7], V_in, losses)}
    out = np.empty((n, len(win.d), len(INSTANTS), 2))
    c_last = None
    for k, (d, before) in enumerate(zip(win.d, win.before)):
        md = modes[bool(before)]
        (on, c_on), (off, c_off), (dcm, c_dcm) = md["on"], md["off"], md["dcm"]
        c = {"on": c_on, "off": c_off, "dcm": c_dcm}
        if c_last is None:
            c_last = np.where((x[:, 0] > 0)[:, None], c_off, c_dcm)
        marks = {"start": (x.copy(), c_last)}
        t_on, t_off = d * T_s, (1 - d) * T_s
        x = np.maximum(x, [0.0, -np.inf])
        if t_on > 0:
            frac = 0.5 if win.mid_on is None else float(win.mid_on[k])
            marks["mid_on"] = (on.propagate(x, frac * t_on), c_on)
            x = on.propagate(x, t_on)
            c_last = c_on
        marks["turn_off"] = (x.copy(), c_last)
        if t_off > 0:
            frac = 0.5 if win.mid_off is None else float(win.mid_off[k])
            x, c_last = _off_interval(off, dcm, x, t_off, marks, c, frac * t_off)
        for j, inst in enumerate(INSTANTS):
            xs, cs = marks.get(inst, marks["turn_off"])
            out[:, k, j, 0] = xs[:, 0]
            out[:, k, j, 1] = np.einsum("ni,ni->n", cs, xs)
    return out, x


def adc_sigma(spec: Spec) -> np.ndarray:
    """rms noise of an i_L and a v_o sample (codegen.core.contract.adc_sigma), as an array."""
    return np.array(contract.adc_sigma(spec))


def d_ss(spec: Spec) -> float:
    c = spec.converter
    return float(design.steady_state_duty(c.V_in, c.V_o_ref, c.R_load, c.R_L, c.R_C))


def window(spec: Spec, kind: str, periods: int) -> Window:
    """The known inputs of an excitation over ``periods`` periods."""
    d0 = d_ss(spec)
    before = np.zeros(periods, dtype=bool)
    if kind == "steady":
        d = np.full(periods, d0)
    elif kind == "load_step":
        d = np.full(periods, d0)
        before[:periods // 2] = True
    elif kind == "dither":
        d = dither(np.array(sorted(spec.controller.duty_set)), d0, periods)
    else:
        raise ValueError(f"unknown excitation {kind!r}")
    return Window(d, before)


def dither(duties: np.ndarray, d0: float, periods: int) -> np.ndarray:
    """The FCS-MPC's own excitation: a first-order sigma-delta between the two duties of D
    around d0, so that they average d0."""
    lo = duties[duties <= d0].max() if (duties <= d0).any() else duties[0]
    hi = duties[duties > d0].min() if (duties > d0).any() else duties[-1]
    acc, d = 0.0, np.empty(periods)
    for k in range(periods):
        pick = hi if acc + d0 - lo >= (hi - lo) / 2 else lo
        acc += d0 - pick
        d[k] = pick
    return d


def periodic_orbits(p: np.ndarray, d: float, V_in: float, T_s: float, x0: np.ndarray,
                    losses: Losses = Losses()) -> np.ndarray:
    """Per row of p (load R = p[:, 2]), the period-start state of the periodic orbit under a
    held duty d: Newton on the one-period map from x0 (n, 2), its Jacobian by differences,
    each row until its own step is below 1e-9 (relative for v_C)."""
    n = len(p)
    x = np.array(x0, dtype=float)
    one = Window(np.array([d]), np.array([False]))
    active = np.ones(n, dtype=bool)
    for _ in range(30):
        rows = p[active]
        xa = x[active]
        m = len(rows)
        eps = np.stack([np.maximum(1e-6, 1e-6 * np.abs(xa[:, 0])), 1e-6 * np.maximum(1.0, np.abs(xa[:, 1]))], -1)
        trial = np.concatenate([rows, rows, rows])
        trial[:m, 5:7], trial[m:2 * m, 5:7], trial[2 * m:, 5:7] = xa, xa + eps * [1, 0], xa + eps * [0, 1]
        _, end = simulate(trial, one, V_in, T_s, losses)
        e0, e1, e2 = end[:m], end[m:2 * m], end[2 * m:]
        J = np.stack([(e1 - e0) / eps[:, :1], (e2 - e0) / eps[:, 1:]], -1) - np.eye(2)
        step = np.linalg.solve(J, (xa - e0)[..., None])[..., 0]
        xa = xa + step
        xa[:, 0] = np.maximum(xa[:, 0], 0.0)
        x[active] = xa
        done = np.all(np.abs(step) <= np.stack([np.full(m, 1e-9), 1e-9 * np.maximum(1.0, np.abs(xa[:, 1]))], -1), 1)
        active[np.flatnonzero(active)[done]] = False
        if not active.any():
            break
    return x


def periodic_orbit(spec: Spec, p: np.ndarray, d: float, before: bool) -> np.ndarray:
    """The period-start state of the periodic orbit under a constant duty at the load R (or,
    ``before``, R_before), from the nominal operating point."""
    c = spec.converter
    q = p.copy()
    if before:
        q[2] = q[7]
    return periodic_orbits(q[None], d, c.V_in, spec.T_s, np.array([[c.V_o_ref ** 2 / (c.R_load * c.V_in), c.V_o_ref]]))[0]


def nominal_parameters(spec: Spec) -> np.ndarray:
    """p at the nominal design: theta, then the window's start on the d_ss orbit, then R_before
    (the load before a step: twice the nominal, so the step halves it)."""
    return np.array([*contract.nominal_theta(spec), 0.0, 0.0, 2 * spec.converter.R_load])


def sensitivities(spec: Spec, kind: str, periods: int) -> tuple[np.ndarray, np.ndarray]:
    """d y / d p of every sample of the window (``window``) on the nominal periodic orbit, by
    central differences: (J (8, periods, 4, 2), p). R_before's row is 0 except at a load step."""
    p = nominal_parameters(spec)
    win = window(spec, kind, periods)
    p[5:7] = periodic_orbit(spec, p, win.d[0], bool(win.before[0]))
    n_p = len(p)
    h = REL_STEP * np.maximum(np.abs(p), [0, 0, 0, 0, 0, 1e-2, 1e-2, 0]) + np.where(p == 0, 1e-6, 0)
    rows = np.repeat(p[None], 2 * n_p, 0)
    for j in range(n_p):
        rows[2 * j, j] += h[j]
        rows[2 * j + 1, j] -= h[j]
    y, _ = simulate(rows, win, spec.converter.V_in, spec.T_s)
    J = (y[0::2] - y[1::2]) / (2 * h[:, None, None, None])
    if kind != "load_step":
        J[7] = 0.0                                                  # R_before does not exist
    return J, p


def fisher_per_period(spec: Spec, kind: str, periods: int) -> tuple[np.ndarray, np.ndarray]:
    """Per period and instant, the Fisher information contribution J^T Sigma^-1 J for the
    parameter vector p (8 entries; R_before only counts for a load step). Returns
    (F (periods, 4, 8, 8), p)."""
    J, p = sensitivities(spec, kind, periods)
    w = 1.0 / adc_sigma(spec) ** 2
    return np.einsum("apjc,bpjc,c->pjab", J, J, w), p


def crlb(F: np.ndarray, p: np.ndarray, kind: str) -> np.ndarray:
    """Relative CRLB (sigma / value) of theta from a Fisher matrix over p."""
    keep = list(range(7)) + ([7] if kind == "load_step" else [])
    Fk = F[np.ix_(keep, keep)]
    scale = np.abs(p[keep])
    scale[scale == 0] = 1.0
    Fs = Fk * np.outer(scale, scale)                          # relative units keep F well conditioned
    try:
        cov = np.linalg.inv(Fs)
    except np.linalg.LinAlgError:
        return np.full(len(PARAMS), np.inf)
    var = np.diag(cov)[:len(PARAMS)]
    # a direction the data do not see: its variance is the inverse of round-off, or negative
    return np.where(var > 0, np.sqrt(np.abs(var)), np.inf)


def analyse(spec: Spec, windows: tuple[int, ...] = WINDOWS, excitations=EXCITATIONS) -> dict:
    """The CRLB table: per excitation, sampling (1 or 4 instants per period) and window
    length, each parameter's relative CRLB, and the window each needs for 1 %."""
    res = {"spec": spec.name, "parameters": list(PARAMS), "nominal": dict(zip(PARAMS, nominal_parameters(spec)[:5])),
           "adc_sigma": {"i_L": float(adc_sigma(spec)[0]), "v_o": float(adc_sigma(spec)[1])},
           "windows": list(windows), "target": TARGET, "cases": []}
    for kind in excitations:
        per_window = {}
        if kind == "load_step":                   # the step sits mid-window: one simulation per length
            for N in windows:
                F, p = fisher_per_period(spec, kind, N)
                per_window[N] = (F, p)
        else:
            F, p = fisher_per_period(spec, kind, max(windows))
            for N in windows:
                per_window[N] = (F[:N], p)
        for n_inst, insts in SAMPLINGS.items():
            idx = [INSTANTS.index(i) for i in insts]
            rows = []
            for N in windows:
                F, p = per_window[N]
                rel = crlb(F[:, idx].sum(axis=(0, 1)), p, kind)
                rows.append({"periods": N, "crlb_rel": dict(zip(PARAMS, map(float, rel)))})
            need = {}
            for j, name in enumerate(PARAMS):
                ok = [r["periods"] for r in rows if r["crlb_rel"][name] <= TARGET]
                last = rows[-1]["crlb_rel"][name]
                if ok:
                    need[name] = {"periods": ok[0], "from": "measured"}
                elif np.isfinite(last) and kind != "load_step":
                    # stationary excitation: the information grows linearly with N, the CRLB as 1/sqrt(N)
                    need[name] = {"periods": int(np.ceil(rows[-1]["periods"] * (last / TARGET) ** 2)),
                                  "from": "extrapolated as 1/sqrt(N)"}
                else:
                    need[name] = {"periods": None, "from": "not reached"}
            res["cases"].append({"excitation": kind, "samples_per_period": n_inst, "rows": rows,
                                 "window_for_target": need})
    return res


def format_crlb(v: float, unobservable: str = "unobservable") -> str:
    """A relative CRLB for a table: a percentage, "> 1000 %", or ``unobservable`` (infinite)."""
    if not np.isfinite(v):
        return unobservable
    return f"{100 * v:.3g} %" if v < 10 else "> 1000 %"


def format_window(w: dict, longest: int) -> str:
    """The window a parameter needs for the target: periods (* extrapolated), "> 1e7", or
    "> longest" where the computed windows did not reach it."""
    n = w["periods"]
    if n is None:
        return f"> {longest:,}"
    if n > 1e7:
        return "> 1e7"
    return f"{n:,}" + ("*" if w["from"] != "measured" else "")


MARKERS = ("o", "s", "^", "D", "v")          # one per parameter: lines that coincide stay apart


def plot(res: dict, path) -> None:
    """sigma / value against the window, a panel per excitation. Each parameter has its colour
    and marker, each sampling its line style; one legend below the panels, outside them,
    names both. Coinciding lines (L and R scale alike) stay visible: open markers of
    different shapes, the later parameters' drawn thinner on top."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    ex = sorted({c["excitation"] for c in res["cases"]}, key=EXCITATIONS.index)
    fig, axes = plt.subplots(1, len(ex), figsize=(5 * len(ex), 4.6), squeeze=False)
    samplings = sorted({c["samples_per_period"] for c in res["cases"]})
    styles = {n: ("-", "--", ":")[k % 3] for k, n in enumerate(samplings)}
    for ax, kind in zip(axes[0], ex):
        for case in (c for c in res["cases"] if c["excitation"] == kind):
            for j, name in enumerate(PARAMS):
                N = [r["periods"] for r in case["rows"]]
                y = [100 * r["crlb_rel"][name] for r in case["rows"]]
                ax.loglog(N, y, styles[case["samples_per_period"]], color=f"C{j}", marker=MARKERS[j % len(MARKERS)],
                          markersize=6 - j, markerfacecolor="none", lw=2.2 - 0.35 * j, zorder=2 + j)
        ax.axhline(100 * res["target"], color="k", lw=0.8, ls=":")
        ax.text(ax.get_xlim()[0], 100 * res["target"], f" {100 * res['target']:g} % target", fontsize=7, va="bottom")
        ax.set_title(f"CRLB, {kind.replace('_', ' ')}")
        ax.set_xlabel("window, periods")
        ax.set_ylabel("sigma / value, %")
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    handles = [Line2D([], [], color=f"C{j}", marker=MARKERS[j % len(MARKERS)], markerfacecolor="none", lw=1.5,
                      label=name) for j, name in enumerate(PARAMS)]
    handles += [Line2D([], [], color="0.3", ls=styles[n], lw=1.5, label=f"{n} sample{'s' if n > 1 else ''}/period")
                for n in samplings]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
