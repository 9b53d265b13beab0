"""Software in the loop: the generated C regulates the simulated converter."""
import dataclasses
import json

import numpy as np
import pytest

from codegen.spec.schema import Scenario
from pecgen.cli import main
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.metrics import metrics
from sim.simulate import make_controller

from .conftest import SPEC

PAPER = ("step_cc_1a_to_0a2", "step_cc_0a2_to_1a", "step_cr_200_to_500")


def _nominal_pi(spec):
    """The spec with the paper-style PI: 250 Hz / 60 deg designed at the nominal load."""
    return dataclasses.replace(spec, baseline_pi=dataclasses.replace(spec.baseline_pi, crossover_hz=250.0,
                                                                     phase_margin_deg=60.0))


@pytest.fixture(scope="module")
def mpc(comp):
    return GeneratedMPC(comp)


@pytest.mark.parametrize("name", PAPER + ("startup", "vin_step_12_to_10", "steady_cc_0a3"))
def test_sil_scenario_completes_within_the_envelope(spec, mpc, name):
    r = run(spec, spec.scenario(name), mpc)
    env = spec.envelope
    assert len(r.t) == round(spec.scenario(name).duration / r.T)
    assert env.v_C[0] <= r.v_C.min() and r.v_C.max() <= env.v_C[1]
    assert env.i_L[0] <= r.i_L.min() and r.i_L.max() <= env.i_L[1]
    m = metrics(spec, r)
    assert m["steady_state_error_v"] <= 0.005 * spec.converter.V_o_ref


@pytest.mark.parametrize("R", [12.0, 24.0, 50.0, 100.0, 200.0, 350.0, 500.0])
def test_no_limit_cycle_or_drift_from_12_to_500_ohm(spec, mpc, R):
    sc = Scenario(name=f"sweep_{R:g}", load="cr", value=R, steps=(), vin_steps=(), duration=3e-3, start="steady",
                  plant_scale=(), description="")
    spec2 = dataclasses.replace(spec, scenarios=spec.scenarios + (sc,))
    r = run(spec2, sc, mpc)
    V = spec.converter.V_o_ref
    err = r.v_o_avg - V
    half = len(err) // 2
    assert abs(err[half:].mean()) <= 0.005 * V                 # steady-state error <= 0.5 %
    assert np.ptp(r.v_o_avg[half:]) <= 0.0025 * V              # no sustained oscillation of the average
    assert np.abs(err[half:]).max() <= np.abs(err[:half]).max() + 0.001 * V   # not growing


def test_mpc_beats_the_pi_baseline_on_the_paper_steps(spec, mpc):
    """Against the spec's baseline (crossover: auto, the best PI stable with 45 deg at every
    load: a few Hz, it does not settle within the runs) and against the nominal-load design
    of 250 Hz / 60 deg (unstable at 10 to 46 ohm on the linearised map, but the stronger
    competitor on these steps)."""
    nominal = _nominal_pi(spec)
    for name in PAPER:
        m = metrics(spec, run(spec, spec.scenario(name), mpc))
        p = metrics(spec, run(spec, spec.scenario(name), make_controller(spec, "pi")))
        assert m["iae_v_s"] <= 0.5 * p["iae_v_s"], (name, m["iae_v_s"], p["iae_v_s"])
        p = metrics(spec, run(spec, spec.scenario(name), make_controller(nominal, "pi")))
        assert m["iae_v_s"] <= 0.5 * p["iae_v_s"], (name, m["iae_v_s"], p["iae_v_s"])
        assert m["settled"] and p["settled"]
        assert m["settling_time_s"] <= 0.5 * p["settling_time_s"], (name, m["settling_time_s"], p["settling_time_s"])


def test_simulate_cli_json_and_plot(tmp_path, capsys):
    png = tmp_path / "s.png"
    rc = main(["simulate", str(SPEC), "--scenario", "steady_200ohm", "--controller", "mpc", "--plot", str(png), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("settling_time_s", "peak_deviation_v", "iae_v_s", "ripple_pp_v", "steady_state_error_v", "periods_per_s"):
        assert key in out
    assert png.stat().st_size > 10_000


def test_simulate_list_and_bad_scenario(capsys):
    assert main(["simulate", str(SPEC), "--list"]) == 0
    listed = capsys.readouterr().out
    for name in PAPER + ("steady_12ohm", "steady_200ohm", "steady_500ohm", "steady_cc_0a6", "steady_cc_0a4",
                         "steady_cc_0a3", "startup", "vin_step_12_to_10"):
        assert name in listed
    lines = {line.split()[0]: line for line in listed.splitlines()}
    assert "plant: C x0.7, L x0.8" in lines["drift_l80_c70"]                 # how each plant departs from the spec's
    assert "R_C x1 -> x2.5 over 2-22 ms" in lines["capacitor_ageing"]
    assert "L saturating to 6 uH at 16 A" in lines["saturation_100_to_15"]
    assert "plant:" not in lines["steady_12ohm"]
    assert main(["simulate", str(SPEC), "--scenario", "step_cc_1a_to_0a3"]) == 2
    assert "did you mean 'step_cc_1a_to_0a2'" in capsys.readouterr().err


def test_open_loop_needs_a_duty(capsys):
    assert main(["simulate", str(SPEC), "--scenario", "steady_12ohm", "--controller", "open-loop"]) == 2
    assert "--duty" in capsys.readouterr().err


def test_pinn_updates_the_mpc_model_in_the_loop(spec, comp):
    """drift_l80_c70: with `mpc` the generated PINN runs every pinn.update_every periods and its
    estimate reaches the step's coefficients; `mpc-nominal` keeps the spec's values."""
    sc = spec.scenario("drift_l80_c70")
    adaptive = GeneratedMPC(comp, adaptive=True)
    nominal = GeneratedMPC(comp, adaptive=False)
    ra, rn = run(spec, sc, adaptive), run(spec, sc, nominal)
    assert np.ptp(rn.diag["L_hat"]) == 0 and abs(rn.diag["L_hat"][0] / spec.converter.L - 1) < 1e-6
    assert np.ptp(ra.diag["L_hat"]) > 0                      # the estimates moved the model
    lo, hi = spec.pinn.L_range
    assert np.all(ra.diag["L_hat"] >= lo * spec.converter.L * 0.999)   # saturated to the drift range
    assert np.all(ra.diag["L_hat"] <= hi * spec.converter.L * 1.001)
    for r in (ra, rn):
        assert metrics(spec, r)["steady_state_error_v"] <= 0.005 * spec.converter.V_o_ref


@pytest.mark.slow
def test_start_up_peak_deviation_is_the_overshoot_not_the_initial_distance(spec):
    """Issue 10: two different start-ups must not both report V_o - (V_in - V_F) = 12,449 mV."""
    from sim.simulate import simulate
    runs = {m["controller"]: m for m in simulate(spec, "startup", ["mpc", "pi"])["runs"]}
    initial = spec.converter.V_o_ref - (spec.converter.V_in - spec.plant.V_F)
    assert runs["mpc"]["peak_deviation_v"] < 0.5 < initial
    assert runs["pi"]["peak_deviation_v"] != pytest.approx(runs["mpc"]["peak_deviation_v"], rel=0.1)
    assert runs["pi"]["peak_deviation_v"] < initial - 1e-3


def test_the_start_up_iae_bound_is_the_closed_form_without_load():
    """Without load, C dv/dt = P / v gives v^2 = v_0^2 + 2 P t / C, and the IAE up to V_o is
    V_o T - (C / 3P)(V_o^3 - v_0^3) with T = C (V_o^2 - v_0^2) / 2P."""
    from codegen.spec.formulas import startup_iae_bound
    C, V_in, I, v0, V = 1030e-6, 12.0, 12.0, 11.55, 24.0
    P = V_in * I
    T = C * (V * V - v0 * v0) / (2 * P)
    exact = V * T - C / (3 * P) * (V ** 3 - v0 ** 3)
    assert startup_iae_bound(V_in, v0, V, C, 1e15, I, dt=1e-8) == pytest.approx(exact, rel=1e-4)
    assert startup_iae_bound(V_in, v0, V, C, 1.0, I) == float("inf")      # 576 W of load from 144 W


def test_no_start_up_beats_the_bound_of_its_current_rating(spec):
    """Both controllers keep i_L within ratings.i_L_peak, so neither start-up's IAE can fall
    below the lossless bound at that current (codegen.spec.formulas.startup_iae_bound; the MPC
    comes within ~10 % of the bound at its own i_ref_max, bench/bench_baselines.py)."""
    from codegen.spec.formulas import startup_iae_bound
    from sim.simulate import simulate
    conv = spec.converter
    sc = spec.scenario("startup")
    bound = startup_iae_bound(conv.V_in, conv.V_in - spec.plant.V_F, conv.V_o_ref, conv.C, sc.value,
                              spec.ratings.i_L_peak)
    for run_ in simulate(spec, "startup", ["mpc-nominal", "pi"])["runs"]:
        assert run_["i_L_peak_a"] <= spec.ratings.i_L_peak
        assert bound < run_["iae_v_s"] < 1.5 * bound, run_["controller"]


def test_the_pi_baseline_respects_the_current_rating_at_start_up(spec):
    """Issue 10: the start-up PI reached ~200 A in the inductor, then, with a limit on the
    sample alone, 16.9 A against the 14 A rating. Its duty is now capped so that the current
    the period it applies to can reach stays below ratings.i_L_peak, through the one-period
    delay: the plant's true peak is within the rating, and the acceptance says so. Both the
    spec's 'auto' PI and the faster nominal-load design (which also settles in the run)."""
    from sim.simulate import simulate
    nominal = _nominal_pi(spec)
    for s in (spec, nominal):
        pi = simulate(s, "startup", ["pi"])["runs"][0]
        assert pi["i_L_peak_a"] <= spec.ratings.i_L_peak
        assert pi["within_ratings"]
    assert pi["settled"]


def test_saturating_inductor_scenario_drives_into_saturation_and_regulates(spec, comp):
    """saturation_100_to_15 (issue 12 item 6b): the plant's L follows the table the scenario
    gives, the load step drives the current where L is more than 20 % down, the MPC (nominal
    model) still meets the scenario's acceptance, and the same run with a linear inductor is a
    different trajectory: the table reaches the plant."""
    from sim.metrics import acceptance
    from sim.tuning import plant_params
    sc = spec.scenario("saturation_100_to_15")
    p = plant_params(spec, saturation=sc.L_saturation)
    assert p.L_at(16.0) == pytest.approx(0.6 * spec.converter.L)      # 40 % down at the envelope's top
    r = run(spec, sc, GeneratedMPC(comp, adaptive=False))
    assert p.L_at(float(r.i_L_peak.max())) < 0.8 * spec.converter.L
    assert acceptance(spec, sc.name, metrics(spec, r)) == []
    linear = run(spec, dataclasses.replace(sc, L_saturation=()), GeneratedMPC(comp, adaptive=False))
    assert np.max(np.abs(linear.i_L - r.i_L)) > 0.05
