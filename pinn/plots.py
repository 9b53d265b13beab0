"""Training pictures: loss curves (train/validation, data/physics terms) and the parameter
estimates against the truth on the test split."""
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
