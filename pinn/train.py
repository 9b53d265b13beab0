"""`pecgen train`: data -> physics-informed training -> ONNX (checked with onnxruntime) -> plots.

Loss (Eq. 13-18): L = w_d L_data + w_f L_phys, L_data the RMSE over the standardised next
state, switch pattern (weight w_u) and parameters (Eq. 16), L_phys the mean squared
forward-Euler residual of the averaged ODE with the network's own parameters (Eq. 18).
Adam, mini-batches, early stopping on the validation loss, deterministic for a seed.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
from tqdm import tqdm

from codegen.core import contract
from codegen.spec.schema import Spec

from .data import PARAMS, Dataset, generate
from .model import F_MATRIX, LAST, MLP, OUTPUTS, Physics, Scaling, folded, targets
from .plots import plot_training

ORT_TOLERANCE = 1e-5


@dataclass
class TrainResult:
    epochs: int
    best_epoch: int
    train_seconds: float
    data_seconds: float
    val_rmse_state: float
    param_error_pct: dict[str, float]
    param_error_pct_noisy: dict[str, float] = field(default_factory=dict)
    onnx: str = ""
    onnx_max_abs_error_vs_torch: float = float("nan")
    history: dict[str, list[float]] = field(default_factory=dict)
    plots: list[str] = field(default_factory=list)
    parameters: int = 0

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d.pop("history")
        d["final_losses"] = {k: v[-1] for k, v in self.history.items() if v}
        return d


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    return tqdm(total=total, desc="training", unit="epoch", file=sys.stderr, leave=False)


def _tensor(a) -> torch.Tensor:
    return torch.tensor(a, dtype=torch.float64)


@dataclass
class _TrainingSet:
    """The split data (70:15:15), the standardisation, the physics residual, and the training
    inputs with the Eq. 17 backward-step samples appended."""
    train: Dataset
    val: Dataset
    test: Dataset
    scaling: Scaling
    physics: Physics
    x_std: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    seconds: float


def _training_set(spec: Spec, n: int) -> _TrainingSet:
    cfg = spec.pinn
    t0 = time.perf_counter()
    data = generate(spec, n, seed=cfg.seed)
    tr, va, te = data.split(seed=cfg.seed)
    t_data = time.perf_counter() - t0
    Y_tr = targets(tr.X, tr.x_next, tr.u_next, tr.psi)
    sc = Scaling.fit(tr.X @ F_MATRIX.T, Y_tr)
    x_std = tr.x_next.std(axis=0)                  # "normalised state": units of the state's spread
    phys = Physics(1.0 / spec.f_s, sc, data.psi_nominal, x_std)
    X, Y = tr.X, Y_tr
    if cfg.synthetic_backward:
        X_syn = phys.backward_step(tr.X, tr.psi)
        last = tr.X[:, -5:]
        Y_syn = targets(X_syn, last[:, :2], last[:, 2], tr.psi)
        X, Y = np.vstack([tr.X, X_syn]), np.vstack([Y_tr, Y_syn])
    return _TrainingSet(tr, va, te, sc, phys, x_std, X, Y, t_data)


class _Loss:
    """L_data (Eq. 16, RMSE over the standardised outputs, w_u on the switch pattern) and
    L_phys (Eq. 18, the physics residual with the network's own parameters)."""

    def __init__(self, spec: Spec, ts: _TrainingSet):
        sc = ts.scaling
        self.in_mean, self.in_std = _tensor(sc.in_mean), _tensor(sc.in_std)
        self.out_mean, self.out_std = _tensor(sc.out_mean), _tensor(sc.out_std)
        self.w = torch.ones(len(OUTPUTS), dtype=torch.float64)
        self.w[2] = spec.pinn.w_u
        self.Fm = _tensor(F_MATRIX)
        self.phys = ts.physics

    def __call__(self, model, X_si, Y_si):
        z = model((X_si @ self.Fm.T - self.in_mean) / self.in_std)
        err = z - (Y_si - self.out_mean) / self.out_std
        l_data = torch.sqrt(torch.mean(torch.sum(self.w * err ** 2, dim=1)))        # Eq. 16
        pred_si = z * self.out_std + self.out_mean
        pred_si = torch.cat([pred_si[:, :2] + X_si[:, LAST:LAST + 2], pred_si[:, 2:]], dim=1)
        l_phys = torch.mean(torch.sum(self.phys.residual(X_si, pred_si) ** 2, dim=1))   # Eq. 18
        return l_data, l_phys


@dataclass
class _Fit:
    epochs: int
    best_epoch: int
    history: dict[str, list[float]]
    seconds: float


def _fit(model, losses: _Loss, cfg, ts: _TrainingSet, epochs: int, progress: bool) -> _Fit:
    """Adam on mini-batches, early stopping on the validation loss; the model ends with the
    best epoch's weights."""
    opt = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
    Xt, Yt = _tensor(ts.X), _tensor(ts.Y)
    va = ts.val
    Xv, Yv = _tensor(va.X), _tensor(targets(va.X, va.x_next, va.u_next, va.psi))
    hist: dict[str, list[float]] = {k: [] for k in ("train_data", "train_phys", "val_data", "val_phys")}
    best, best_state, best_epoch, stale = float("inf"), None, 0, 0
    gen = torch.Generator().manual_seed(cfg.seed)
    bar = _progress(epochs, progress)
    t1 = time.perf_counter()
    epoch = 0
    for epoch in range(1, epochs + 1):
        model.train()
        perm = torch.randperm(len(Xt), generator=gen)
        acc_d = acc_p = 0.0
        for s in range(0, len(Xt), cfg.batch_size):
            idx = perm[s:s + cfg.batch_size]
            l_d, l_p = losses(model, Xt[idx], Yt[idx])
            loss = cfg.w_d * l_d + cfg.w_f * l_p
            opt.zero_grad()
            loss.backward()
            opt.step()
            acc_d += float(l_d.detach()) * len(idx)
            acc_p += float(l_p.detach()) * len(idx)
        model.eval()
        with torch.no_grad():
            v_d, v_p = losses(model, Xv, Yv)
        for k, v in (("train_data", acc_d / len(Xt)), ("train_phys", acc_p / len(Xt)),
                     ("val_data", float(v_d)), ("val_phys", float(v_p))):
            hist[k].append(v)
        val = cfg.w_d * float(v_d) + cfg.w_f * float(v_p)
        if val < best - 1e-12:
            best, best_epoch, stale = val, epoch, 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            stale += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(val=f"{val:.4g}", best=best_epoch)
        if stale >= cfg.patience:
            break
    if bar is not None:
        bar.close()
    model.load_state_dict(best_state)
    return _Fit(epoch, best_epoch, hist, time.perf_counter() - t1)


def train(spec: Spec, samples: int | None = None, max_epochs: int | None = None, out: Path | None = None,
          progress: bool = True, export: bool = True, evaluate_noisy: bool = True,
          final_dir: Path | None = None) -> TrainResult:
    """Train the PINN for ``spec``; with ``export``, write the ONNX, its figures and plots into
    ``out`` (default: beside the spec). ``final_dir``: where they will end up when ``out`` is
    a staging folder (the paths recorded in the figures)."""
    cfg = spec.pinn
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    torch.use_deterministic_algorithms(True)
    n = samples or cfg.samples
    ts = _training_set(spec, n)
    losses = _Loss(spec, ts)
    model = MLP(cfg.hidden).double()
    fit = _fit(model, losses, cfg, ts, max_epochs or cfg.max_epochs, progress)
    net = folded(model, ts.scaling)

    def predict(X):
        with torch.no_grad():
            return net(_tensor(X)).numpy()
    pv = predict(ts.val.X)
    z_err = (pv[:, :2] - ts.val.x_next) / ts.x_std
    res = TrainResult(epochs=fit.epochs, best_epoch=fit.best_epoch, train_seconds=round(fit.seconds, 2),
                      data_seconds=round(ts.seconds, 2), val_rmse_state=float(np.sqrt(np.mean(z_err ** 2))),
                      param_error_pct=param_errors(predict, generate(spec, max(60, n // 5), seed=cfg.seed + 1,
                                                                     noise_lsb=0.0)),
                      history=fit.history, parameters=sum(p.numel() for p in model.parameters()))
    if evaluate_noisy:
        res.param_error_pct_noisy = param_errors(predict, generate(spec, max(60, n // 5), seed=cfg.seed + 2,
                                                                   noise_lsb=10.0))
    if export:
        path = out / spec.pinn.model if out else spec.pinn.model_path
        final = (final_dir / spec.pinn.model) if final_dir else path
        res.onnx = str(final)
        res.onnx_max_abs_error_vs_torch = export_onnx(net, path, ts.test.X, contract.training_hash(spec))
        plot_training(res, net, ts.test, path.with_suffix(".png"))
        res.plots = [str(final.with_suffix(".png"))]
        path.with_suffix(".json").write_text(json.dumps(res.as_dict(), indent=2, sort_keys=True) + "\n")
    return res


def stamp(model, spec_hash: str) -> None:
    """Record the design the model was trained for in its metadata."""
    onnx.helper.set_model_props(model, {contract.SPEC_HASH_KEY: spec_hash})


def param_errors(predict, ds: Dataset) -> dict[str, float]:
    """Mean absolute percentage error of each parameter estimate."""
    p = predict(ds.X)[:, 3:]
    return {k: float(np.mean(np.abs(p[:, j] / ds.psi[:, j] - 1)) * 100) for j, k in enumerate(PARAMS)}


def export_onnx(net, path: Path, X_check: np.ndarray, spec_hash: str) -> float:
    """Export in float64 (the outputs span 1e-5 H to 500 ohm: float32 alone would differ by
    more than 1e-5 on R), stamped with the design's hash (``contract.training_hash``), and
    return max |onnxruntime - torch| on X_check (<= ORT_TOLERANCE)."""
    net = net.double().eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    x = torch.tensor(X_check[:1], dtype=torch.float64)
    torch.onnx.export(net, (x,), str(path), input_names=["window"], output_names=["estimate"],
                      dynamic_axes={"window": {0: "batch"}, "estimate": {0: "batch"}}, dynamo=False,
                      opset_version=17)
    model = onnx.load(str(path))
    stamp(model, spec_hash)
    onnx.save(model, str(path))
    onnx.checker.check_model(model)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"window": X_check.astype(np.float64)})[0]
    with torch.no_grad():
        want = net(torch.tensor(X_check, dtype=torch.float64)).numpy()
    err = float(np.max(np.abs(got - want)))
    if err > ORT_TOLERANCE:
        raise RuntimeError(f"onnxruntime differs from torch by {err:.3g} (> {ORT_TOLERANCE})")
    return err
