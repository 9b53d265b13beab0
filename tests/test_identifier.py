"""The windowed identifier (pinn/identifier.py, issue 12): its accumulators, its physics
guesses, a small seeded training run, the gate, and the ONNX export."""
from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch

from codegen.core import contract
from codegen.errors import PecgenError
from pinn import identifiability as I
from pinn import identifier as ID
from pinn.train import export_onnx

SMALL = ID.IdentifierConfig(batches=8, per_batch=100, epochs=20)


@pytest.fixture(scope="module")
def small(spec):
    return ID.train(spec, SMALL)


@pytest.fixture(scope="module")
def small_plant(spec):
    return ID.train(spec, ID.IdentifierConfig(batches=8, per_batch=100, epochs=20, physics="plant"))


def test_features_from_running_sums_are_the_window_statistics(spec):
    rng = np.random.default_rng(3)
    N = 50
    y = rng.standard_normal((2, N, 4, 2))
    d = rng.choice([0.4, 0.5], N)
    X = ID.features(spec, ID.accumulate(y, d), 12.0, spec.T_s)
    yy = y.reshape(2, N, 8)
    col = {n: j for j, n in enumerate(ID.FEATURE_NAMES)}
    at = ID.SAMPLE_NAMES.index
    np.testing.assert_allclose(X[:, col["mean_v_o_mid_on"]], yy[:, :, at("v_o_mid_on")].mean(1))
    slope = np.polyfit(np.arange(N), yy[0, :, at("i_L_mid_off")], 1)[0]
    np.testing.assert_allclose(X[0, col["change_i_L_mid_off"]], slope * N, rtol=1e-9)
    dslope = np.polyfit(d, yy[1, :, at("i_L_start")], 1)[0]
    np.testing.assert_allclose(X[1, col["duty_slope_i_L_start"]], dslope * d.std(), rtol=1e-9)
    held = ID.features(spec, ID.accumulate(y, np.full(N, 0.45)), 12.0, spec.T_s)
    assert np.all(held[:, [col[f"duty_slope_{s}"] for s in ID.SAMPLE_NAMES]] == 0)


@pytest.mark.parametrize("R, tol, tol_R_L", [(12.0, 1e-4, 0.01), (24.0, 1e-4, 0.01), (100.0, 1e-4, 0.05),
                                             (500.0, 0.01, None)])
def test_physics_guess_of_L(spec, R, tol, tol_R_L):
    """Clean windows over the drift ranges of L, C, R_L and R_C: where the current flows at
    mid-off (12 to 100 ohm), the two slopes give L within 0.01 %, whatever R_L is, and R_L
    within 1 % (12, 24 ohm) or 5 % (100 ohm: a 10 mV drop); at 500 ohm the current stops
    before mid-off in most windows, and the lossless rise V_in d T / (i_off - i_start) is
    within 1 % (R_L's drop is what the network corrects). The rise alone misses by R_L's drop,
    up to 0.2 % at 100 ohm."""
    rng = np.random.default_rng(0)
    w = ID.windows(spec, rng, 20, 64, "steady", V_in=12.0, R=R, keep_samples=True)
    clean, _ = I.simulate(w.p, w.window, 12.0, spec.T_s)
    X = ID.features(spec, ID.accumulate(clean, w.window.d), 12.0, spec.T_s, I.Losses())
    L_guess = I.nominal_parameters(spec)[0] * np.exp(X[:, ID.GUESS["L"]])
    np.testing.assert_array_less(np.abs(L_guess / w.theta[:, 0] - 1), tol)
    if tol_R_L is not None:
        R_L_guess = spec.converter.R_L * X[:, ID.FEATURE_NAMES.index("R_L_guess")]
        np.testing.assert_array_less(np.abs(R_L_guess / w.theta[:, 3] - 1), tol_R_L)
    if R == 100.0:                        # the rise alone, for the record
        m = clean.mean(1)
        rise = 12.0 * w.window.d.mean() * spec.T_s / (m[:, 2, 0] - m[:, 0, 0])
        assert np.max(np.abs(rise / w.theta[:, 0] - 1)) > 10 * tol


@pytest.mark.parametrize("physics", ["model", "plant"])
@pytest.mark.parametrize("R, tol", [(12.0, 0.0015), (24.0, 0.0015), (100.0, 0.0015), (500.0, 0.005)])
def test_physics_guess_of_R(spec, physics, R, tol):
    """Clean windows over the drift ranges: the power balance on the diode's current, falling
    with the losses (V_F, R_D, R_C0 and the two slopes' R_L), is within 0.15 % of R from 12 to
    100 ohm and 0.5 % at 500 ohm. With the plant's losses left out it misses by over 1 % at
    100 ohm (its V_F is 3 % of v_o - V_in)."""
    circuit = ID.Circuit.of(spec, physics)
    w = ID.windows(spec, np.random.default_rng(0), 20, 64, "steady", V_in=12.0, R=R, physics=physics)
    clean, _ = I.simulate(w.p, w.window, 12.0, circuit.T, circuit.losses)
    X = ID.features(spec, ID.accumulate(clean, w.window.d, ticks=circuit.ticks), 12.0, circuit.T, circuit.losses)
    R_guess = I.nominal_parameters(spec)[2] * np.exp(X[:, ID.GUESS["R"]])
    np.testing.assert_array_less(np.abs(R_guess / w.theta[:, 2] - 1), tol)
    if physics == "plant" and R == 100.0:
        col = {n: j for j, n in enumerate(ID.FEATURE_NAMES)}
        L = I.nominal_parameters(spec)[0] * np.exp(X[:, ID.GUESS["L"]])
        v_o = X[:, [col["mean_v_o_mid_on"], col["mean_v_o_turn_off"], col["mean_v_o_mid_off"]]].mean(1)
        lossless = ID.diode_R(spec, L, X[:, col["R_L_guess"]], X[:, col["mean_i_L_turn_off"]], v_o, 12.0,
                              X[0, col["d_mean"]], circuit.T, I.Losses())
        assert np.min(np.abs(lossless / w.theta[:, 2] - 1)) > 0.01


@pytest.mark.parametrize("R", [12.0, 24.0, 100.0, 500.0])
def test_physics_guess_of_R_C(spec, R):
    """Clean windows over the drift ranges (C 0.7 to 1.0 C0 among them): where the current
    flows at mid-off, v_o's step from turn-off to mid-off, less what C0 gained, gives R_C
    within 6 % (C's drift is most of it); at 500 ohm the current has stopped and the guess
    says 1, no information."""
    w = ID.windows(spec, np.random.default_rng(0), 20, 64, "steady", V_in=12.0, R=R, physics="plant")
    circuit = ID.Circuit.of(spec, "plant")
    clean, _ = I.simulate(w.p, w.window, 12.0, circuit.T, circuit.losses)
    X = ID.features(spec, ID.accumulate(clean, w.window.d, ticks=circuit.ticks), 12.0, circuit.T, circuit.losses)
    ratio = X[:, ID.FEATURE_NAMES.index("R_C_guess")]
    if R == 500.0:
        assert np.all(ratio == 1.0)
    else:
        np.testing.assert_array_less(np.abs(spec.converter.R_C * ratio / w.theta[:, 4] - 1), 0.06)


def test_training_is_deterministic(spec, small):
    again = ID.train(spec, SMALL)
    for a, b in zip(small.model.state_dict().values(), again.model.state_dict().values()):
        assert torch.equal(a, b)


def test_identifies_L_and_R_and_holds_C(spec, small):
    """Steady state, 256 periods at the nominal design: L and R well inside the issue's 1 % and
    2 %; C is not observable there (CRLB > 100 %), so its sigma stays above the gate's
    threshold and the gate holds it."""
    r = ID.against_limit(spec, small, "steady", 256, 40)
    assert r["rms_rel"]["L"] < 0.005 and r["rms_rel"]["R"] < 0.02
    assert r["crlb_rel"]["C"] > 1.0
    assert r["taken"]["L"] == 1.0 and r["taken"]["C"] == 0.0
    assert 0.5 < small.val["z_spread"]["L"] < 1.5         # sigma is calibrated on held-out windows


def test_the_ekf_baseline_runs_on_more_windows_than_the_fit(spec, small):
    """against_limit's ekf_trials: the EKF alone on the first that many of the same windows,
    the identifier's RMS beside it on the same ones; L within 1 % for both on a steady window
    of 64 periods."""
    r = ID.against_limit(spec, small, "steady", 64, 6, ekf_trials=3)
    assert r["ekf_trials"] == 3 and "ls_rms_rel" not in r
    assert r["ekf_rms_rel_all"]["L"] < 0.01 and r["identifier_rms_rel_ekf_windows"]["L"] < 0.01


def test_a_model_trained_on_other_features_is_refused(spec, monkeypatch):
    """The design hash stamped in the identifier's ONNX covers its features' version
    (contract.IDENTIFIER_FEATURES_VERSION): the committed model is read, and the same file is
    refused once the features are another version's, naming the fix."""
    ID.OnnxIdentifier(spec)
    monkeypatch.setattr(contract, "IDENTIFIER_FEATURES_VERSION", contract.IDENTIFIER_FEATURES_VERSION - 1)
    with pytest.raises(PecgenError, match="trained for another design.*pecgen train SPEC --identifier"):
        ID.OnnxIdentifier(spec)


def test_gate_holds_uninformed_estimates():
    prior = np.array([10e-6, 1e-3, 100.0, 0.02, 0.005])
    gate = ID.Gate(prior)
    sigma_ok = np.array([0.001, 0.5, 0.001, 0.5, 0.5])
    first = gate.update(prior * 0.8, sigma_ok)
    np.testing.assert_allclose(first, prior * [0.8, 1, 0.8, 1, 1])
    # an idle window: every sigma large, the estimate back at the prior; nothing moves
    held = gate.update(prior, np.full(5, 0.9))
    np.testing.assert_allclose(held, prior * [0.8, 1, 0.8, 1, 1])
    assert list(gate.taken) == [1, 0, 1, 0, 0]


def test_onnx_export_matches_onnxruntime(spec, small, tmp_path):
    X = ID.windows(spec, np.random.default_rng(5), 16, 128, "dither").X
    err = export_onnx(small.model, tmp_path / "identifier.onnx", X, contract.training_hash(spec))
    assert err <= 1e-5
    ops = {n.op_type for n in onnx.load(str(tmp_path / "identifier.onnx")).graph.node}
    assert ops <= {"Gemm", "Tanh", "Add", "MatMul"}, ops


@pytest.mark.parametrize("R, n_on", [(100.0, 84), (12.0, 91)])
def test_plant_samples_are_the_exact_model_with_the_plant_losses(spec, R, n_on):
    """sim/'s switching plant sampled at the four instants (tick grid, R_on, R_D, V_F) and the
    CRLB's exact model given the same losses, duty grid and mid-off instant agree to 1e-9; the
    controller's lossless circuit is off by amperes (what physics='plant' is for)."""
    from sim.plant import Load, Plant
    from sim.tuning import periodic_steady_state, plant_params
    p = plant_params(spec)
    x = periodic_steady_state(p, Load("cr", R), n_on) * [1.05, 0.99]
    plant = Plant(p, Load("cr", R), *x)
    plant.sampling = True
    got = []
    for _ in range(100):
        plant.period(1, n_on)
        got.append(plant.samples)
    got = np.array(got)
    c = spec.converter
    row = np.array([[c.L, c.C, R, c.R_L, c.R_C, x[0], x[1], R]])
    win = ID.Circuit.of(spec, "plant").window(np.full(100, n_on / p.period_ticks))
    exact, _ = I.simulate(row, win, c.V_in, p.period_ticks * p.tick, I.Losses.of_plant(spec))
    # from the second period: in the first, the plant has no previous topology for v_o's start sample
    np.testing.assert_allclose(exact[0, 1:], got[1:], rtol=0, atol=1e-9)
    lossless, _ = I.simulate(row, win, c.V_in, p.period_ticks * p.tick)
    assert np.abs(lossless[0, :, :, 0] - got[:, :, 0]).max() > 0.5


def test_plant_physics_identifies_the_drifted_switching_plant(spec, small_plant):
    """Trained with the plant's losses, on sim/'s plant through the ADC model at the drift
    scenario's L 80 %, C 70 %: L within 0.5 %, R within 2 %, C held (not taken)."""
    r = ID.on_plant(spec, small_plant, "steady", 256, 10, scale={"L": 0.8, "C": 0.7})
    assert abs(r["mean_rel"]["L"]) < 0.005 and r["rms_rel"]["L"] < 0.005
    assert r["rms_rel"]["R"] < 0.02
    assert r["taken"]["L"] == 1.0 and r["taken"]["C"] == 0.0


def test_identified_mpc_follows_the_drifted_L_in_closed_loop(spec, comp, small_plant):
    """drift_l80_c70 in SIL: the generated step against the switching plant, its L from the
    identifier (four samples per on-first period read, one period in pinn.identifier.every = 4,
    windows of 256 reads: 4,200 periods close 4 or 5) through the gate. L converges to the
    plant's 8 uH; the shipped spec also applies off-first periods, so its windows are incomplete
    and only L may be taken; the step's T_s/L follows the estimate."""
    from pinn.online import IdentifiedMPC
    from sim.loop import run
    ctl = IdentifiedMPC(comp, small_plant, 256)
    run(spec, spec.scenario("drift_l80_c70"), ctl)
    assert ctl.every == 4 and len(ctl.estimates) >= 4
    L_true = 0.8 * spec.converter.L
    assert abs(ctl.gate.value[0] / L_true - 1) < 0.005
    assert list(ctl.gate.taken[1:]) == [0, 0, 0, 0]
    assert abs(spec.T_s / (ctl.P.TsL * 2.0 ** -ctl.q_param["TsL"]) / ctl.gate.value[0] - 1) < 1e-3


def test_an_off_first_period_makes_the_window_incomplete(spec, comp, small_plant):
    """With every parameter trusted: a window with an off-first period in it gates L only, a
    complete one all five; by default (TRUSTED) the loop takes L alone."""
    from pinn.online import TRUSTED, IdentifiedMPC
    ctl = IdentifiedMPC(comp, small_plant, 4, trust=ID.PARAMS, every=1)
    ctl.reset(24.0)
    on = [(0.0, 24.0), (0.5, 24.0), (1.0, 24.0), (0.5, 24.0)]
    for samples in (on, None, on, on, on):
        ctl.observe(samples, 0.5, 12.0)
    sigma = ctl.estimates[-1][1]
    assert np.isfinite(sigma[0]) and np.all(np.isinf(sigma[1:]))
    for _ in range(4):
        ctl.observe(on, 0.5, 12.0)
    assert np.all(np.isfinite(ctl.estimates[-1][1]))
    assert TRUSTED == ("L",)
    default = IdentifiedMPC(comp, small_plant, 4, every=1)
    default.reset(24.0)
    for _ in range(4):
        default.observe(on, 0.5, 12.0)
    assert np.isfinite(default.estimates[-1][1][0]) and np.all(np.isinf(default.estimates[-1][1][1:]))


def test_with_every_it_reads_one_period_in_n_and_counts_k_in_reads(spec, comp, small_plant):
    """pinn.identifier.every = 3: only periods 3, 6, 9, ... are read (an off-first one among
    them leaves its slot empty), so a window of 4 reads closes at period 15; k counts the
    periods it could read (period / 3), the spacing the features trained on."""
    from pinn.online import IdentifiedMPC
    ctl = IdentifiedMPC(comp, small_plant, 4, every=3)
    ctl.reset(24.0)
    on = [(0.0, 24.0), (0.5, 24.0), (1.0, 24.0), (0.5, 24.0)]
    for period in range(1, 16):
        ctl.observe(None if period == 9 else on, 0.5, 12.0)
        if period == 14:
            assert ctl._k == [1, 2, 4] and not ctl.estimates
    assert ctl.at == [15] and ctl.since == [1]
    assert IdentifiedMPC(comp, small_plant, 4).every == spec.pinn.identifier.every == 4   # the shipped spec's


def test_firmware_reads_leave_out_the_duties_the_adc_cannot_sample(spec, comp, small_plant):
    """firmware_reads: as the firmware's ISR, the identifier skips an on-first period whose
    four instants the ADC cannot convert in turn (d = 0.10 on the shipped spec), without
    making the window incomplete; the observable ones (d = 0.50) fill it."""
    from codegen.estimators.health import observable
    from pinn.online import IdentifiedMPC
    ticks = comp.health.ticks
    assert not observable(comp.health, 1, round(0.10 * ticks)) and observable(comp.health, 1, round(0.50 * ticks))
    on = [(0.0, 24.0), (0.5, 24.0), (1.0, 24.0), (0.5, 24.0)]
    fw = IdentifiedMPC(comp, small_plant, 4, every=1, firmware_reads=True, trust=ID.PARAMS)
    sil = IdentifiedMPC(comp, small_plant, 4, every=1, trust=ID.PARAMS)
    for c in (fw, sil):
        c.reset(24.0)
        for d in (0.5, 0.1, 0.5, 0.1, 0.5):
            c.observe(on, d, 12.0)
    assert len(sil.estimates) == 1 and not fw.estimates and fw._k == [1, 3, 5]
    fw.observe(on, 0.5, 12.0)
    assert fw.at == [6] and np.all(np.isfinite(fw.estimates[-1][1]))     # complete: every parameter may pass


def _float_and_compiled(spec, comp, sc, every=None):
    """The committed identifier in SIL on ``sc`` in float (numpy features, onnxruntime), its
    reads recorded, and a compiled chain (the generated C) fed the same reads."""
    from pinn.online import IdentifiedMPC
    from sim.loop import run
    ident = ID.OnnxIdentifier(spec)
    ref, reads = IdentifiedMPC(comp, ident, 256, every=every), []
    observe = ref.observe

    def recorded(*a):
        reads.append(a)
        observe(*a)
    ref.observe = recorded
    run(spec, sc, ref)
    c = IdentifiedMPC(comp, ident, 256, compiled=True, every=every)
    c.reset(24.0)
    for r in reads:
        c.observe(*r)
    return ref, c


def test_the_compiled_chain_reads_as_the_float_chain(spec, comp):
    """The committed identifier on drift_l80_c70 in SIL, in float (numpy features,
    onnxruntime), its reads recorded; the same reads through the generated C of its features
    and its network (CompiledChain, as the firmware would run them) give each window whose
    features lie inside the network's input range the same estimates, within the network's
    proven bounds (ln L 2.8e-6, ln R 3.9e-4: docs/pinn.md) and the features' rounding, and the same gate decisions; and run
    in the loop at the shipped pinn.identifier.every, the compiled chain takes L to the plant's.
    (A window outside the range: the C saturates its inputs, the float chain does not; the next
    test.)"""
    from pinn.online import IdentifiedMPC
    from sim.loop import run
    sc = spec.scenario("drift_l80_c70")
    ref, c = _float_and_compiled(spec, comp, sc, every=1)     # every period: the most windows to compare
    ident = ref.ident
    assert len(c.estimates) == len(ref.estimates) and c.outside == ref.outside and ref.outside.count(False) >= 10
    for out, (t_f, s_f, held_f), (t_c, s_c, held_c) in zip(ref.outside, ref.estimates, c.estimates):
        if out:
            break                            # the held values part from here
        assert abs(np.log(t_c[0] / t_f[0])) < 1e-5 and abs(np.log(t_c[2] / t_f[2])) < 5e-4
        assert abs(np.log(s_c[0] / s_f[0])) < 1e-4 and np.allclose(held_c, held_f, rtol=1e-5, atol=0)
    assert list(c.gate.taken) == list(ref.gate.taken)
    loop = IdentifiedMPC(comp, ident, 256, compiled=True)
    run(spec, sc, loop)
    assert len(loop.estimates) >= 4 and abs(loop.gate.value[0] / (0.8 * spec.converter.L) - 1) < 0.005


def test_windows_outside_the_training_range_are_flagged_alike_in_both_chains(spec, comp):
    """saturation_100_to_15's first window holds the load step, whose duty change lies outside
    the identifier's (padded) training range: the float chain (numpy features) and the compiled
    one (the C's features) flag the same windows, at least that one; where no feature is
    outside, their L agree within the network's proven bound on the same reads, and where one
    is, the C's saturated inputs give another estimate (docs/pinn.md)."""
    f, c = _float_and_compiled(spec, comp, spec.scenario("saturation_100_to_15"))
    assert len(f.outside) == len(f.estimates) >= 3 and c.outside == f.outside and f.outside[0]
    for out, (t_f, s_f, _), (t_c, s_c, _) in zip(f.outside, f.estimates, c.estimates):
        if not out:
            assert abs(np.log(t_c[0] / t_f[0])) < 1e-5 and abs(np.log(s_c[0] / s_f[0])) < 1e-4
        else:
            assert abs(np.log(s_c[0] / s_f[0])) > 1e-3        # the clipped network's sigma


def test_train_identifier_cli_writes_a_stamped_onnx_the_loop_reads(tmp_path, capsys, spec):
    """`pecgen train --identifier` writes the ONNX and its figures (all or none), stamped with
    the design; OnnxIdentifier (onnxruntime) reads it back and predicts as the trained
    network; another design's model is refused, naming the fix."""
    import json

    from pecgen.cli import main

    from .conftest import SPEC, edited_spec
    assert main(["train", str(SPEC), "--identifier", "--samples", "800", "--epochs", "3", "-o", str(tmp_path),
                 "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    path = tmp_path / "pmlkboostevm.identifier.onnx"
    assert path.exists() and path.with_suffix(".json").exists() and out["windows"] == 800
    assert out["onnx_max_abs_error_vs_torch"] <= 1e-5
    ident = ID.OnnxIdentifier(spec, path)
    X = ID.windows(spec, np.random.default_rng(1), 4, 64, "steady", physics="plant").X
    theta, sigma = ident.predict(X)
    assert theta.shape == (4, 5) and np.all(sigma > 0)
    # it carries its features' training ranges, and compiles to fixed point
    from codegen.estimators.identifier import compile_identifier
    ci = compile_identifier(spec, path)
    assert ci.feature_names == tuple(ID.FEATURE_NAMES)
    assert all(lo < hi for lo, hi in ci.bounds.values())
    assert main(["train", str(SPEC), "--identifier", "--samples", "800", "--epochs", "3", "-o", str(tmp_path),
                 "--no-progress"]) == 2
    assert "--force" in capsys.readouterr().err
    other = edited_spec(pinn__identifier__physics="model")
    with pytest.raises(PecgenError, match="trained for another design.*pecgen train SPEC --identifier"):
        ID.OnnxIdentifier(other, path)


@pytest.mark.parametrize("field, value, says", [
    ("samples_per_period", 1, "carries nothing"),
    ("physics", "spice", "use 'plant'"),
    ("window_periods", 4, ">= 16"),
    ("every", 0, ">= 1"),
])
def test_identifier_spec_fields_are_checked(field, value, says):
    from codegen.errors import SpecError

    from .conftest import edited_spec
    with pytest.raises(SpecError, match=says) as e:
        edited_spec(**{f"pinn__identifier__{field}": value})
    assert f"pinn.identifier.{field}" in str(e.value)


def test_simulate_mpc_identified_runs_the_shipped_identifier(capsys):
    """The committed identifier beside the shipped spec, in SIL from the command line."""
    import json

    from pecgen.cli import main

    from .conftest import SPEC
    assert main(["simulate", str(SPEC), "--scenario", "drift_l80_c70", "--controller", "mpc-identified",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"][0]["controller"] == "mpc-identified" and out["iae_v_s"] > 0


def test_coefficients_are_saturated_to_the_drift_ranges(spec, comp, small_plant):
    """An estimate outside the PINN's drift ranges reaches the step saturated (its Q formats
    hold those ranges), never as an overflow."""
    from codegen.fxp import fixed as F
    from pinn.online import IdentifiedMPC
    ctl = IdentifiedMPC(comp, small_plant, 4)
    ctl.reset(24.0)
    ctl._set({"L": 1.0, "C": 1e-9, "R": 1.0, "R_L": 10.0, "R_C": 0.0})
    c, cfg = spec.converter, spec.pinn
    assert ctl.P.TsL == F.quantise(spec.T_s / (cfg.L_range[1] * c.L), ctl.q_param["TsL"])
    assert ctl.P.CTs == F.quantise(cfg.C_range[0] * c.C / spec.T_s, ctl.q_param["CTs"])
    assert ctl.P.R_L_hat == F.quantise(cfg.R_L_range[1] * c.R_L, ctl.q_param["R_L_hat"])


def test_the_reports_true_L_follows_the_saturation_table(spec):
    """The report's identifier table compares a saturating inductor's estimate with the
    table's L at the steady window's mean mid-ripple current of its on-first periods (linear
    between the table's points; off-first periods do not count), and a drifted plant's with its
    scaled L."""
    from types import SimpleNamespace

    from pecgen.report import _true_L
    n = int(round(spec.metrics.steady_window / spec.T_s))
    start = np.concatenate([np.full(500, 0.5), np.full(n, 2.5)])
    u = np.ones(500 + n)
    u[-10:] = 0                                  # off first: its start is the peak, not the valley
    r = SimpleNamespace(T=spec.T_s, i_L=start, i_L_peak=np.where(u == 1, start + 1.0, 9.0), u=u)
    sat = spec.scenario("saturation_100_to_15")
    assert _true_L(spec, sat, r) == pytest.approx(9.0e-6 + (8.2e-6 - 9.0e-6) * (3.0 - 2.0) / 2.0, rel=1e-9)
    assert _true_L(spec, spec.scenario("drift_l80_c70"), r) == pytest.approx(0.8 * spec.converter.L)
