"""Training pictures: loss curves (train/validation, data/physics terms) and the parameter
estimates against the truth on the test split; the windowed identifier's estimates in a run."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from .data import PARAMS  # noqa: E402


def plot_training(res, net, test, path: Path) -> list[str]:
    fig, ax = plt.subplots(2, 3, figsize=(12, 7), constrained_layout=True)
    h = res.history
    ep = np.arange(1, len(h["train_data"]) + 1)
    a = ax[0, 0]
    for key, style in (("train_data", "-"), ("val_data", "--"), ("train_phys", "-"), ("val_phys", "--")):
        a.semilogy(ep, h[key], style, lw=1, label=key.replace("_", " "))
    a.axvline(res.best_epoch, color="k", lw=0.5, ls=":")
    a.set_xlabel("epoch")
    a.set_title("losses: L_data (Eq. 16), L_phys (Eq. 18)")
    a.legend(fontsize=8)
    with torch.no_grad():
        pred = net(torch.tensor(test.X, dtype=torch.float64)).numpy()[:, 3:]
    for j, name in enumerate(PARAMS):
        a = ax.flat[j + 1]
        truth = test.psi[:, j]
        a.plot(truth, pred[:, j], ".", ms=3)
        lo, hi = truth.min(), truth.max()
        a.plot([lo, hi], [lo, hi], "k", lw=0.5)
        a.set_title(f"{name}: test split; mean |error| on clean data {res.param_error_pct[name]:.2f} %", fontsize=9)
        a.set_xlabel("truth")
        a.set_ylabel("estimate")
        if name == "R":
            a.set_xscale("log")
            a.set_yscale("log")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [str(path)]


def plot_estimates(ctl, T: float, true: dict[str, float], path: Path, title: str = "") -> None:
    """An IdentifiedMPC's estimates of L and R per window (with +-2 sigma), what its gate
    holds, and the plant's true values."""
    t = np.array(ctl.at) * T * 1e3
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for ax, (j, name, unit, k) in zip(axes, ((0, "L", "uH", 1e6), (2, "R", "ohm", 1.0))):
        est = np.array([e[0][j] for e in ctl.estimates]) * k
        sig = np.array([e[1][j] for e in ctl.estimates])
        held = np.array([e[2][j] for e in ctl.estimates]) * k
        finite = np.isfinite(sig)
        ax.errorbar(t[finite], est[finite], yerr=2 * sig[finite] * est[finite], fmt=".", ms=3, lw=0.6,
                    label=f"{name} estimate, +-2 sigma")
        ax.plot(t[~finite], est[~finite], "x", ms=3, color="C1", label="incomplete window (not gated)")
        ax.step(t, held, where="post", color="C2", lw=1, label="taken by the gate")
        if name in true:
            ax.axhline(true[name] * k, color="k", lw=0.6, ls=":", label="plant")
        _axis(ax, "time from the run's start (warm-up included), ms", f"{name}, {unit}")
    _save(fig, path, title)


def _axis(ax, xlabel: str, ylabel: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)


def _save(fig, path: Path, title: str) -> None:
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_health(health, sc, T: float, n_warm: int, thresholds: dict[str, float], path: Path, title: str = "") -> None:
    """A HealthMonitor's C/C_0 and ESR/ESR_0 per window (+-2 sigma, at the window's close), the
    plant's own ratio over time (the scenario's plant_ramp), the end-of-life threshold, and
    where each flag tripped."""
    t = (np.array([e.period for e in health.estimates]) - n_warm) * T * 1e3
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    span = np.linspace(min(t.min(initial=0.0), 0.0), sc.duration * 1e3, 400)
    for ax, (name, key, est, sig, flag) in zip(axes, (
            ("ESR", "R_C", [e.ESR_ratio for e in health.estimates], [e.ESR_sigma for e in health.estimates],
             "ESR_high"),
            ("C", "C", [e.C_ratio for e in health.estimates], [e.C_sigma for e in health.estimates], "C_low"))):
        ax.errorbar(t, est, yerr=2 * np.array(sig), fmt=".", ms=4, lw=0.6, label=f"{name}/{name}_0 estimate, +-2 sigma")
        ax.plot(span, [sc.scale_at(x * 1e-3).get(key, 1.0) for x in span], "k", lw=0.8, label="plant")
        ax.axhline(thresholds[flag], color="C3", lw=0.8, ls="--", label="end of life")
        if flag in health.first_flag:
            ax.axvline((health.first_flag[flag] - n_warm) * T * 1e3, color="C3", lw=0.8, label="flag tripped")
        _axis(ax, "time, ms (before 0: the warm-up)", f"{name} / nominal")
    _save(fig, path, title)
