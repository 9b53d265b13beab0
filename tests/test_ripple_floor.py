"""The ripple floor of the ePWM's tick (sim.tuning.ripple_floor, issue 10 point 5): the least
ripple of a controller that holds v_o's mean within the settling band, against what the
switching plant gives."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from codegen.spec.parse import load_spec
from sim.plant import Load, Plant
from sim.tuning import periodic_steady_state, plant_params, ripple_floor

SPEC = load_spec(Path(__file__).resolve().parent.parent / "spec" / "pmlkboostevm.yaml")
V_REF = SPEC.converter.V_o_ref
BAND = SPEC.metrics.settling_band_pct / 100 * V_REF


def _bang_bang(p, load, n: int, periods: int) -> tuple[float, float]:
    """A controller that meets the band with two ticks: n - 1 while v_C is above V_ref, n
    below. Its ripple over the last 0.5 ms and its mean error there."""
    plant = Plant(p, load, *periodic_steady_state(p, load, n - 1))
    lo, hi, v = [], [], []
    for _ in range(periods):
        _, v_C, a, b = plant.period(1, n if plant.x[1] < V_REF else n - 1)
        lo.append(a)
        hi.append(b)
        v.append(v_C)
    k = int(round(SPEC.metrics.steady_window / SPEC.T_s))
    return max(hi[-k:]) - min(lo[-k:]), float(np.mean(v[-k:]) - V_REF)


@pytest.mark.parametrize("R, periods", [(12.0, 40000), (500.0, 40000)])
def test_a_controller_that_holds_the_band_has_at_least_the_floor(R, periods):
    p = plant_params(SPEC)
    load = Load("cr", R)
    f = ripple_floor(p, load, V_REF, BAND)
    ripple, error = _bang_bang(p, load, f.n_on, periods)
    assert abs(error) < BAND
    assert ripple >= f.floor_v
    if R == 500.0:                  # DCM: every period starts at i_L = 0, so the floor is tight
        assert ripple <= 1.01 * f.floor_v


def test_where_no_tick_holds_the_band_the_tick_below_has_less_ripple_than_the_floor():
    """At 12 ohm one tick moves v_o by about 0.3 V: tick 86's orbit is 37 mV low, outside the
    24 mV band, with less ripple than any controller that holds the band can have. At 200 ohm
    tick 59's orbit is inside the band, and the floor is its ripple."""
    p = plant_params(SPEC)
    f = ripple_floor(p, Load("cr", 12.0), V_REF, BAND)
    (n_below, e_below, span_below), (n, e_n, span_n) = f.below, f.above
    assert n == n_below + 1 and not f.within_band
    assert e_below < -BAND and e_n > BAND
    assert span_below < f.floor_v <= span_n
    f = ripple_floor(p, Load("cr", 200.0), V_REF, BAND)
    assert f.within_band and abs(f.above[1]) <= BAND and f.floor_v == f.orbit_ripple_v


def test_the_report_gives_each_steady_resistive_scenario_its_ripple_over_the_floor():
    from pecgen.report import comparison_lines

    def run(ripple):
        return {"iae_v_s": 1e-6, "ripple_pp_v": ripple, "settling_time_s": 1e-4, "settled": True}
    rows = {ln.split(" | ")[0][2:]: ln for ln in comparison_lines(SPEC, {sc.name: [run(0.01), run(0.005)]
                                                                        for sc in SPEC.scenarios})
            if ln.startswith("| ") and not ln.startswith("| scenario")}
    floor = ripple_floor(plant_params(SPEC), Load("cr", 200.0), V_REF, BAND).floor_v
    assert rows["steady_200ohm"].endswith(f"| {0.01 / floor:.2f}, {0.005 / floor:.2f} |")
    assert rows["step_cr_12_to_100"].endswith("| - |") and rows["steady_cc_0a4"].endswith("| - |")
    assert rows["drift_l80_c70"].endswith("| - |")
