"""controller.weights.lambda_di: the penalty on the change of the period-start current (not in
Eq. 27) that damps the period-to-period alternation of tracking the period-average current
alone (docs/simulation.md)."""
import pytest

from codegen.pipeline import compile_spec
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.metrics import metrics

from .conftest import edited_spec


def test_the_shipped_cost_carries_the_term_for_both_patterns(spec):
    assert spec.controller.lambda_di > 0
    comp = compile_spec(spec, with_pinn=False)
    for u_ in (0, 1):
        J = next(b.expr for b in comp.program.candidates[u_] if b.name == "J")
        assert any(str(sym) == "lambda_di_k" for sym in J.free_symbols)


@pytest.mark.parametrize("edit", [{"controller__delay_compensation": False, "controller__observer_gain": 1.0},
                                  {"controller__model": "switched"}])
def test_without_the_pwm_prediction_of_the_period_under_way_it_still_verifies(edit):
    """The weight reads the sample's current without the delay compensation, and the switched
    model's period end."""
    from codegen.check.verify import verify
    comp = compile_spec(edited_spec(**edit), with_pinn=False)
    assert comp.spec.controller.solver == "enumerate"      # the structured solver needs both
    assert comp.spec.controller.lambda_di > 0
    r = verify(comp, n=5000, seed=4)
    assert r["passed"] and r["mismatch_vs_emulator"] == 0


def _swing(spec) -> float:
    """The period-averaged v_o's peak-to-peak in the steady window at 12 ohm, ideal sensors."""
    comp = compile_spec(spec, with_pinn=False)
    return metrics(spec, run(spec, spec.scenario("steady_12ohm"), GeneratedMPC(comp, adaptive=False)))["avg_pp_v"]


def test_it_damps_the_alternation_at_12_ohm():
    """With ideal sensors (no ADC), tracking the average alone swings the duty across D from one
    period to the next; the term calms it."""
    plain = _swing(edited_spec(controller__weights__lambda_di=0.0, plant__adc__enabled=False))
    damped = _swing(edited_spec(plant__adc__enabled=False))
    print(f"period-averaged v_o swing at 12 ohm: {plain * 1e3:.2f} mV without, {damped * 1e3:.2f} mV with lambda_di")
    assert damped < 0.5 * plain
