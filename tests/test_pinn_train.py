"""PINN training on a tiny configuration (real PyTorch, real ONNX, real onnxruntime)."""
import dataclasses

import numpy as np
import pytest

from pinn.data import generate
from pinn.model import averaged_rate
from pinn.train import ORT_TOLERANCE, train


@pytest.fixture(scope="module")
def tiny(spec):
    return dataclasses.replace(spec, pinn=dataclasses.replace(spec.pinn, hidden=(8,), patience=1000, batch_size=32))


@pytest.fixture(scope="module")
def trained(tiny, tmp_path_factory):
    return train(tiny, samples=160, max_epochs=120, out=tmp_path_factory.mktemp("t1"), progress=False,
                 evaluate_noisy=False)


def test_tiny_training_lowers_both_loss_terms(trained):
    h = trained.history
    assert h["train_data"][-1] < 0.9 * h["train_data"][0]
    assert h["train_phys"][-1] < 0.9 * h["train_phys"][0]
    assert trained.epochs == 120


def test_onnx_export_matches_onnxruntime(trained):
    assert trained.onnx_max_abs_error_vs_torch <= ORT_TOLERANCE


def test_training_is_deterministic_for_a_seed(tiny, trained, tmp_path):
    again = train(tiny, samples=160, max_epochs=120, out=tmp_path, progress=False, evaluate_noisy=False, export=False)
    assert again.history["train_data"] == trained.history["train_data"]
    assert again.param_error_pct == trained.param_error_pct


def test_data_is_seeded_and_inside_the_envelope(spec):
    a, b = generate(spec, 40, seed=3), generate(spec, 40, seed=3)
    assert np.array_equal(a.X, b.X) and np.array_equal(a.psi, b.psi)
    env = spec.envelope
    assert a.X[:, 1::5].min() >= env.v_C[0] and a.X[:, 1::5].max() <= env.v_C[1]
    lo, hi = spec.pinn.L_range
    assert np.all((a.psi[:, 0] >= lo * spec.converter.L * (1 - 1e-12)) & (a.psi[:, 0] <= hi * spec.converter.L * (1 + 1e-12)))


def test_physics_residual_comes_from_the_sympy_modes():
    """The averaged rate is d A_on + (1 - d) A_off of codegen.core.model: check one point by hand."""
    fi, fv = averaged_rate()
    i, v, d, vin, L, C, R, RL, RC = 2.0, 24.0, 0.5, 12.0, 10e-6, 1e-3, 100.0, 0.02, 0.005
    Rt = R + RC
    want_i = (vin - RL * i - (1 - d) * (R * RC / Rt * i + R / Rt * v)) / L
    want_v = (-(v / Rt) + (1 - d) * R * i / Rt) / C
    assert abs(fi(i, v, d, vin, L, C, R, RL, RC) / want_i - 1) < 1e-12
    assert abs(fv(i, v, d, vin, L, C, R, RL, RC) / want_v - 1) < 1e-12


def test_train_cli_json(tmp_path, capsys):
    import json

    from pecgen.cli import main

    from .conftest import SPEC
    assert main(["train", str(SPEC), "--samples", "80", "--epochs", "3", "-o", str(tmp_path), "--json",
                 "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("epochs", "train_seconds", "val_rmse_state", "param_error_pct"):
        assert key in out
    assert set(out["param_error_pct"]) == {"L", "C", "R", "R_L", "R_C"}
    assert (tmp_path / "pmlkboostevm.pinn.onnx").exists() and (tmp_path / "pmlkboostevm.pinn.png").exists()
    # the model is stamped with its design, and is not overwritten without --force
    from codegen.core import contract
    from codegen.estimators.onnx_import import read_onnx
    from codegen.spec.parse import load_spec
    meta = dict(read_onnx(tmp_path / "pmlkboostevm.pinn.onnx").metadata)
    assert meta[contract.SPEC_HASH_KEY] == contract.training_hash(load_spec(SPEC))
    before = (tmp_path / "pmlkboostevm.pinn.onnx").read_bytes()
    assert main(["train", str(SPEC), "--samples", "80", "--epochs", "3", "-o", str(tmp_path), "--no-progress"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (tmp_path / "pmlkboostevm.pinn.onnx").read_bytes() == before
