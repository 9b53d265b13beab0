"""Scenario pictures: v_o, i_L, duty and the switch-node voltage zoomed at the step, with
several controllers overlaid."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .loop import RunResult  # noqa: E402

COLOURS = {"mpc": "tab:blue", "mpc-nominal": "tab:cyan", "mpc-reference": "tab:purple", "mpc-identified": "tab:green",
           "pi": "tab:orange", "open-loop": "tab:gray"}


def switch_node_trace(r: RunResult, p) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-constant v_sw from the recorded topology intervals."""
    ts, vs = [], []
    for t0, t1, name, i0, i1, v_o in r.trace:
        v = {"S": p.R_on * 0.5 * (i0 + i1), "D": v_o + p.V_F + p.R_D * 0.5 * (i0 + i1),
             "H": v_o + p.R_on * 0.5 * (i0 + i1), "Z": np.interp(t0, r.t, r.v_in), "B": -p.V_F}[name]
        ts += [t0, t1]
        vs += [v, v]
    return np.array(ts), np.array(vs)


def _ratings(ax, runs: list[RunResult], ratings) -> None:
    """The trips as lines, and the periods a rating held the switch off as shading."""
    ax[0].axhline(ratings.v_o_max, color="tab:red", lw=0.8, ls="--", label=f"v_o_max trip {ratings.v_o_max:g} V")
    ax[1].axhline(ratings.i_L_peak, color="tab:red", lw=0.8, ls="--", label=f"i_L_peak trip {ratings.i_L_peak:g} A")
    for r in runs:
        held = np.asarray(r.protect) != 0
        if not held.any():
            continue
        ms = r.t * 1e3
        edges = np.flatnonzero(np.diff(np.concatenate([[0], held.astype(int), [0]])))
        for a_ in ax[:3]:
            for start, stop in zip(edges[::2], edges[1::2]):
                a_.axvspan(ms[start], ms[min(stop, len(ms) - 1)], color="tab:red", alpha=0.12, lw=0)
        ax[1].plot([], [], color="tab:red", alpha=0.3, lw=6, label=f"{r.controller}: held off by a rating")


def plot_runs(runs: list[RunResult], plant_params, V_ref: float, t_step: float, path: Path, title: str,
              ratings=None) -> Path:
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), constrained_layout=True)
    for r in runs:
        c = COLOURS.get(r.controller, None)
        ms = r.t * 1e3
        ax[0].plot(ms, r.v_o_avg, color=c, lw=1, label=f"{r.controller}: period-average v_o")
        ax[1].plot(ms, r.i_L, color=c, lw=0.6, label=r.controller)
        ax[2].plot(ms, r.duty, color=c, lw=0.6, drawstyle="steps-post", label=r.controller)
        if r.trace:
            tt, vv = switch_node_trace(r, plant_params)
            ax[3].plot(tt * 1e6, vv, color=c, lw=0.8, label=r.controller)
    ax[0].axhline(V_ref, color="k", lw=0.5, ls="--")
    if ratings is not None and any(np.any(np.asarray(r.protect) != 0) or np.max(r.i_L_peak) > ratings.i_L_peak
                                   or np.max(r.v_o_max) > ratings.v_o_max for r in runs):
        _ratings(ax, runs, ratings)
        ax[1].legend(fontsize=8)
    ax[0].set_ylabel("v_o (V)")
    ax[1].set_ylabel("i_L at sample (A)")
    ax[2].set_ylabel("duty")
    ax[2].set_xlabel("t (ms)")
    ax[3].set_ylabel("v_sw (V)")
    ax[3].set_xlabel(f"t (us), around the step at {t_step * 1e3:g} ms")
    for a in ax:
        a.grid(True, lw=0.3)
        if t_step and a is not ax[3]:
            a.axvline(t_step * 1e3, color="k", lw=0.5, ls=":")
    ax[0].legend(fontsize=8)
    if any(r.trace for r in runs):
        ax[3].legend(fontsize=8)
    else:
        ax[3].text(0.5, 0.5, "no step in this scenario", ha="center", va="center", transform=ax[3].transAxes)
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


SWEEP_UNITS = {"iae_v_s": ("IAE (uV s, summed over the scenarios)", 1e6), "ripple_pp_v": ("worst ripple (mV pp)", 1e3),
               "i_L_peak_a": ("highest i_L peak (A)", 1.0)}


def plot_sweep(aggregates: dict[str, dict[str, np.ndarray]], sensitivities: dict, limits: dict, path: Path,
               title: str) -> Path:
    """A sweep on one page: per figure of merit, its histogram over the boards with the spec's
    limit (dashed), and beneath it the standardised regression coefficients of each quantity."""
    metrics = list(SWEEP_UNITS)
    fig, ax = plt.subplots(2, len(metrics), figsize=(5 * len(metrics), 8), constrained_layout=True)
    for j, m in enumerate(metrics):
        label, k = SWEEP_UNITS[m]
        for c, agg in aggregates.items():
            v = agg[m][np.isfinite(agg[m])] * k
            ax[0, j].hist(v, bins=min(30, max(5, len(v) // 4)), alpha=0.6, color=COLOURS.get(c), label=c)
        if limits.get(m) is not None:
            ax[0, j].axvline(limits[m] * k, color="tab:red", ls="--", lw=1, label=f"limit {limits[m] * k:g}")
        ax[0, j].set_xlabel(label)
        ax[0, j].set_ylabel("boards")
        ax[0, j].legend(fontsize=8)
        for i, (c, s) in enumerate(sensitivities.items()):
            src = s[m]["src"]
            if not src:
                continue
            names = list(src)
            y = np.arange(len(names)) + 0.8 * i / max(1, len(sensitivities))
            r2 = s[m]["r2"]
            ax[1, j].barh(y, [src[n] for n in names], height=0.8 / max(1, len(sensitivities)), color=COLOURS.get(c),
                          label=f"{c} (R^2 {r2:.2f})")
            ax[1, j].set_yticks(np.arange(len(names)) + 0.4 * (len(sensitivities) - 1) / max(1, len(sensitivities)))
            ax[1, j].set_yticklabels(names, fontsize=8)
        ax[1, j].axvline(0, color="k", lw=0.5)
        ax[1, j].set_xlabel("standardised regression coefficient")
        if ax[1, j].get_legend_handles_labels()[0]:
            ax[1, j].legend(fontsize=8)
        else:
            ax[1, j].text(0.5, 0.5, "too few boards for a regression", ha="center", va="center",
                          transform=ax[1, j].transAxes)
        ax[1, j].grid(True, lw=0.3, axis="x")
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_pareto(points: list[dict], front: set[int], path: Path, title: str) -> Path:
    """The explored designs: ripple and IAE against the ISR's cycles (its budget as a line per
    point's rate) and ripple against memory; the Pareto front in red, designs that miss their
    deadline or do not regulate hollow."""
    pairs = (("cycles", "ripple_pp_v"), ("cycles", "iae_v_s"), ("memory_words", "ripple_pp_v"))
    scale = {"ripple_pp_v": (1e3, "worst ripple (mV pp)"), "iae_v_s": (1e6, "IAE (uV s, summed)"),
             "cycles": (1.0, "ISR cycles (audit)"), "memory_words": (1.0, "code + data (16-bit words)")}
    fig, ax = plt.subplots(1, len(pairs), figsize=(5.5 * len(pairs), 4.5), constrained_layout=True)
    for a, (x, y) in zip(ax, pairs):
        for p in points:
            ok = p["fits"] and p["regulates"]
            on_front = p["sample"] in front
            a.scatter(p[x] * scale[x][0], p[y] * scale[y][0], s=40 if on_front else 25,
                      facecolors=("tab:red" if on_front else "tab:blue") if ok else "none",
                      edgecolors="tab:red" if on_front else "tab:blue")
            a.annotate(str(p["sample"]), (p[x] * scale[x][0], p[y] * scale[y][0]), fontsize=7,
                       xytext=(3, 3), textcoords="offset points")
        a.set_xlabel(scale[x][1])
        a.set_ylabel(scale[y][1])
        a.grid(True, lw=0.3)
    ax[0].scatter([], [], color="tab:red", label="Pareto front")
    ax[0].scatter([], [], color="tab:blue", label="fits and regulates")
    ax[0].scatter([], [], facecolors="none", edgecolors="tab:blue", label="over budget or not regulating")
    ax[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
