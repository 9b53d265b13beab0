"""The PI baseline's tuner (sim/tuning.py): margins over the envelope, 'auto' (issue 10)."""
import math

import numpy as np
import pytest

from codegen.errors import SpecError
from sim import tuning
from sim.plant import Load
from tests.conftest import edited_spec


def _linear_closed_loop_grows(spec, R, k_p, k_i, periods=40000):
    """The PI on the linearised period map at load R, iterated in time: True if it diverges."""
    lin = tuning._linearise(tuning.plant_params(spec), Load("cr", R), spec.converter.V_o_ref, True)
    x, integ, d_prev = np.array([0.0, 1e-3]), 0.0, 0.0
    for _ in range(periods):
        e = -x[1]
        integ += k_i * lin.T * e
        d = k_p * e + integ
        x = lin.A @ x + lin.B * d_prev
        d_prev = d
    return bool(np.max(np.abs(x)) > 1.0)


def test_margins_agree_with_the_linear_loop_in_time():
    """pi_margins' closed-loop stability (the characteristic polynomial's roots) is what the
    linearised loop does when iterated: the 250 Hz / 60 deg PI designed at 100 ohm diverges
    at 10 ohm (the CCM resonance) and decays at 100 ohm."""
    spec = edited_spec(baseline_pi__crossover="250 Hz", baseline_pi__phase_margin="60 deg")
    t = tuning.tune_pi(spec)
    rows = {r["R_ohm"]: r for r in tuning.pi_margins(spec, t.k_p, t.k_i)}
    assert rows[100.0]["stable"] and rows[100.0]["phase_margin_deg"] == pytest.approx(60.0, abs=0.5)
    assert rows[100.0]["crossover_hz"] == pytest.approx(250.0, rel=0.01)
    assert not rows[10.0]["stable"]
    assert _linear_closed_loop_grows(spec, 10.0, t.k_p, t.k_i)
    assert not _linear_closed_loop_grows(spec, 100.0, t.k_p, t.k_i)


def test_auto_is_stable_with_the_margin_at_every_load_and_cannot_be_pushed():
    spec = edited_spec(baseline_pi__crossover="auto", baseline_pi__phase_margin="45 deg")
    t = tuning.tune_pi(spec)
    rows = tuning.pi_margins(spec, t.k_p, t.k_i)
    assert {r["R_ohm"] for r in rows} >= {10.0, 100.0, 1000.0}
    assert all(r["stable"] and r["phase_margin_deg"] >= 45.0 for r in rows)
    assert t.crossover_hz == pytest.approx(min(r["crossover_hz"] for r in rows))
    # 'best': a 25 % higher k_p (its zero where it was) breaks the margin at some load
    f_z = t.k_i / (2 * math.pi * t.k_p)
    k_p = 1.25 * t.k_p
    worse = tuning.pi_margins(spec, k_p, k_p * 2 * math.pi * f_z)
    assert any(not r["stable"] or r["phase_margin_deg"] < 45.0 for r in worse)


def test_auto_says_so_when_no_pi_has_the_margin():
    from codegen.errors import PecgenError
    spec = edited_spec(baseline_pi__crossover="auto", baseline_pi__phase_margin="89 deg")
    with pytest.raises(PecgenError, match="baseline_pi: no PI is stable with 89 deg"):
        tuning.tune_pi(spec)


def test_crossover_is_a_frequency_or_auto():
    with pytest.raises(SpecError, match="baseline_pi.crossover.*auto"):
        edited_spec(baseline_pi__crossover="fast")
