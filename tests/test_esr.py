"""controller.esr_compensation: the v_o sample corrected to the capacitor's v_C (the ESR drop
R_C (i_D - i_R), i_D = i_L where the diode conducted at the sampling instant, i_R the last
period's average diode current), in the IR, bit-exact in C and emulator, and in the loop."""
import numpy as np
import pytest

from codegen.check import verify
from codegen.check.verify import emulate, leaf_formats, quantised, run_c
from codegen.core import contract
from codegen.core.model import nominal_model_params
from codegen.errors import SpecError
from codegen.pipeline import compile_spec
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.metrics import acceptance, metrics

from .conftest import edited_spec


@pytest.fixture(scope="module")
def esr():
    return compile_spec(edited_spec(controller__esr_compensation=True), with_pinn=False)


def _step(comp, rows: list[dict]) -> dict:
    base = {"i_L": 4.0, "v_C": 24.0, "v_in": 12.0, "u_prev": 1.0, "d_prev": 0.5, "G_hat": 1 / 12, "v_C_prev": 24.0,
            "i_D_avg": 2.0, "integ": 0.0, "trip": 0.0, "uvlo": 0.0, "frozen": 0.0, "v_C_seen": 23.9,
            "off_last": 1.0, "v_C_prior": 24.0}
    base.update(nominal_model_params(comp.spec))
    q = leaf_formats(comp)
    vec = quantised(comp, {k: [r.get(k, v) for r in rows] for k, v in base.items() if k in q})
    c = run_c(comp, vec)
    e, _, _ = emulate(comp, vec)
    for k in c:
        assert np.array_equal(c[k], e[k]), k
    return {k: c[k] * 2.0 ** -q.get(k[5:], 0) if k.startswith("next_") else c[k] for k in c}


def test_the_sample_is_corrected_by_the_esr_drop_of_the_period_that_ended(esr):
    """v_C_prev (next) is the corrected sample: v_o + R_C i_D_avg - R_C i_L where the period that
    ended at the sample ended off, and v_o + R_C i_D_avg where it ended on (i_D_avg, the last
    period's average diode current, stands for the load's i_R); off_last (next) is whether the
    period under way ends off: on first, or held (d_prev = 0)."""
    R_C = esr.spec.converter.R_C
    out = _step(esr, [{"off_last": 1.0}, {"off_last": 0.0}, {"u_prev": 0.0, "d_prev": 0.5}, {"u_prev": 0.0, "d_prev": 0.0}])
    v = out["next_v_C_prev"]
    assert v[0] == pytest.approx(24.0 + R_C * 2.0 - R_C * 4.0, abs=1e-6)
    assert v[1] == pytest.approx(24.0 + R_C * 2.0, abs=1e-6)
    assert list(out["next_off_last"]) == [1.0, 1.0, 0.0, 1.0]


def test_verification_passes_with_the_compensation(esr):
    v = verify.verify(esr, n=20_000, seed=3)
    assert v["passed"] and v["mismatch_vs_emulator"] == 0 and v["vs_enumeration"]["mismatch"] == 0


def test_the_frozen_sensor_detector_reads_the_raw_sample(esr):
    """The detector compares the raw sample with the last raw one (v_C_seen): the corrected v_C
    moves with i_L even where the sensor repeats its code."""
    assert "v_C_seen" in contract.names(contract.FROZEN_STATE)
    out = _step(esr, [{"v_C": 23.9, "v_C_seen": 23.9, "frozen": 5.0, "i_L": 4.0},
                      {"v_C": 23.9, "v_C_seen": 23.9, "frozen": 5.0, "i_L": 6.0},
                      {"v_C": 24.0, "v_C_seen": 23.9, "frozen": 5.0}])
    assert list(out["next_frozen"]) == [6.0, 6.0, 0.0]
    assert list(out["next_v_C_seen"]) == pytest.approx([23.9, 23.9, 24.0], abs=1e-6)


def test_a_duty_of_0_or_1_is_refused():
    with pytest.raises(SpecError, match="controller.esr_compensation"):
        edited_spec(controller__esr_compensation=True, controller__duty_set=[0.0, 0.3, 0.6],
                    controller__solver="enumerate")


# the outer loop as it was when the correction was measured: 4 kHz, its gains as then written
OLD_LOOP = {"controller__voltage_loop__crossover": None, "controller__voltage_loop__phase_margin": None,
            "controller__voltage_loop__k_p": "45 A/V", "controller__voltage_loop__k_i": "650000 A/(V*s)"}


def test_the_limit_cycle_after_the_step_to_12_ohm_is_gone():
    """step_cr_100_to_12 (seed 1), the cost without the shipped lambda_di (which damps the same
    limit cycle, tests/test_current_damping.py) and with the 4 kHz outer loop and no v_C observer
    the correction was measured with: uncorrected, the ESR step that follows the decision pattern
    drives a ~30 mV limit cycle against the 24 mV band; corrected, the run meets its acceptance
    (bench/bench_baselines.py: over 3 seeds)."""
    raw, esr = (compile_spec(edited_spec(controller__esr_compensation=flag, controller__weights__lambda_di=0.0,
                                         controller__observer_gain=1.0, **OLD_LOOP),
                             with_pinn=False) for flag in (False, True))
    spec = raw.spec
    sc = spec.scenario("step_cr_100_to_12")
    plain = metrics(spec, run(spec, sc, GeneratedMPC(raw, adaptive=False)))
    fixed = metrics(esr.spec, run(esr.spec, sc, GeneratedMPC(esr, adaptive=False)))
    assert any("limit cycle" in why for why in acceptance(spec, sc.name, plain))
    assert acceptance(esr.spec, sc.name, fixed) == []
