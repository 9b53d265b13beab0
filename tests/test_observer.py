"""controller.observer_gain: the v_C the outer loop and the delay compensation start from is
the last step's prediction of this sample plus K times the sample's innovation
(docs/simulation.md), and the bumpless start of the PI baseline on a steady orbit."""
import numpy as np
import pytest

from codegen.check.verify import leaf_formats, quantised, run_c
from codegen.core.model import nominal_model_params
from codegen.core.reference import build_reference
from codegen.errors import SpecError
from codegen.pipeline import compile_spec
from sim.loop import run
from sim.metrics import metrics
from sim.simulate import make_controller

from .conftest import edited_spec, mean_ripple


@pytest.fixture(scope="module")
def pair():
    """The shipped step (K = 0.25) and the same without the observer (K = 1)."""
    return [compile_spec(edited_spec(controller__observer_gain=k), with_pinn=False) for k in (0.25, 1.0)]


def _leaves(comp, **si) -> dict:
    base = {"i_L": 4.0, "v_C": 24.0, "v_in": 12.0, "u_prev": 1.0, "d_prev": 0.5, "G_hat": 1 / 12, "v_C_prev": 24.0,
            "i_D_avg": 2.0, "integ": 0.0, "trip": 0.0, "uvlo": 0.0, "frozen": 0.0, "v_C_seen": 24.0,
            "off_last": 1.0, "v_C_prior": 24.0}
    base.update(nominal_model_params(comp.spec))
    base.update(si)
    return {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in base.items()
            if k in comp.program.inputs + comp.program.state + comp.program.model_params}


def _reference(comp, **si):
    leaves = _leaves(comp, **si)
    n = max(len(v) for v in leaves.values())
    return build_reference(comp.program).evaluate({k: np.broadcast_to(v, n) for k, v in leaves.items()})


def test_the_shipped_spec_observes_v_C(spec):
    assert spec.controller.observer_gain == 0.25


def test_a_step_of_the_sample_moves_the_reference_by_K_of_it(pair):
    """The outer loop reads prior + K (sample - prior): a sample 4 LSB above the prior moves
    i_L,ref by K times what it moves without the observer. The load estimator keeps the sample."""
    dv = 4 * 14.65e-3
    V_o = pair[0].spec.converter.V_o_ref
    moves = []
    for comp in pair:
        lo, hi = (_reference(comp, v_C=24.0 + x, v_C_prev=24.0 + x) for x in (0.0, dv))
        pi = [r["i_L_ref"][0] - V_o ** 2 * r["G_f"][0] / 12.0 for r in (lo, hi)]   # less the feed-forward
        moves.append(float(pi[0] - pi[1]))
        assert hi["i_R"][0] == pytest.approx(lo["i_R"][0], rel=1e-12)        # the estimator: the sample
    with_obs, without = moves
    assert without == pytest.approx((pair[1].spec.controller.k_p + pair[1].spec.controller.k_i * pair[1].spec.T_s)
                                    * dv, rel=1e-9)
    assert with_obs == pytest.approx(0.25 * without, rel=1e-9)


def test_the_prior_is_the_delay_compensations_prediction(pair):
    """next v_C_prior, in the C, is v_C_dc: where the decision being applied takes v_C by the
    next sample, from the observer's v_C (here a prior 50 mV below the sample)."""
    comp = pair[0]
    assert comp.program.state_update["v_C_prior"] == "v_C_dc"
    rows = {"v_C_prior": [23.95, 23.95], "u_prev": [1.0, 0.0]}
    ref = _reference(comp, v_C_prior=np.array(rows["v_C_prior"]), u_prev=np.array(rows["u_prev"]))
    base = {k: np.full(2, v[0]) for k, v in _leaves(comp).items()}
    base.update({k: np.array(v) for k, v in rows.items()})
    vec = quantised(comp, base)
    c = run_c(comp, vec)
    q = leaf_formats(comp)["v_C_prior"]
    np.testing.assert_allclose(c["next_v_C_prior"] * 2.0 ** -q, ref["v_C_dc"], atol=1e-5)
    assert np.all(ref["v_C_obs"] == pytest.approx(23.95 + 0.25 * (ref["v_C_k"] - 23.95), abs=1e-12))


@pytest.mark.parametrize("gain, message", [(0.0, "outside"), (1.5, "outside"), (-0.25, "outside")])
def test_a_gain_outside_0_1_is_refused(gain, message):
    with pytest.raises(SpecError, match=message) as e:
        edited_spec(controller__observer_gain=gain)
    assert e.value.field == "controller.observer_gain"


def test_the_observer_needs_the_delay_compensation():
    with pytest.raises(SpecError, match="delay_compensation: true, or observer_gain: 1") as e:
        edited_spec(controller__delay_compensation=False)
    assert e.value.field == "controller.observer_gain"
    assert edited_spec(controller__delay_compensation=False, controller__observer_gain=1.0).controller.observer_gain == 1


def test_it_lowers_the_light_load_ripple(pair):
    """At 500 ohm each code the v_C sample flips by moved i_L,ref by 0.65 A, 13 times the load
    current; with K = 0.25 the MPC's ripple falls (11.0 to 7.9 mV over these 2 seeds,
    docs/simulation.md)."""
    with_obs, without = (mean_ripple(c, "steady_500ohm") for c in pair)
    print(f"500 ohm ripple: {with_obs * 1e3:.1f} mV with the observer, {without * 1e3:.1f} mV without")
    assert with_obs < 0.85 * without


def test_the_pi_baseline_starts_on_its_steady_orbit(spec):
    """A 'steady' scenario presets the PI's integrator to the orbit's duty: started from 0, the
    envelope PI's few-hertz loop was still 1 V off at 200 ohm after the 10 ms warm-up, and that
    drift counted as its ripple."""
    sc = spec.scenario("steady_200ohm")
    band = spec.metrics.settling_band_pct / 100 * spec.converter.V_o_ref
    preset = metrics(spec, run(spec, sc, make_controller(spec, "pi")))
    cold_run = metrics(spec, run(spec, sc, _WithoutPreset(make_controller(spec, "pi"))))
    assert preset["steady_state_error_v"] < 0.5 * band and preset["settled"]
    assert cold_run["steady_state_error_v"] > band


class _WithoutPreset:
    """A controller without ``preset``: the loop starts it as it is."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def reset(self, v_o):
        self.inner.reset(v_o)

    def step(self, i_L, v_o, v_in):
        return self.inner.step(i_L, v_o, v_in)

    def diagnostics(self):
        return self.inner.diagnostics()
