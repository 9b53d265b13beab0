"""Ratings (issue 11, item 4): the protection in the step's IR, bit-exact in C and emulator,
and the closed-loop fault scenarios against the switching-level plant."""
import numpy as np
import pytest
import yaml

from codegen.check.verify import Vectors, emulate, leaf_formats, quantised, run_c
from codegen.core import contract
from codegen.core.model import nominal_model_params
from codegen.errors import SpecError
from codegen.pipeline import compile_spec
from codegen.spec.parse import load_spec, parse_spec
from sim.controllers import GeneratedMPC
from sim.loop import run
from sim.simulate import simulate

from .conftest import ROOT, edited_spec

SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


@pytest.fixture(scope="module")
def comp():
    return compile_spec(load_spec(SPEC), with_pinn=False)


def _vectors(comp, rows: list[dict]) -> Vectors:
    base = {"i_L": 2.0, "v_C": 24.0, "v_in": 12.0, "u_prev": 0.0, "d_prev": 0.5, "G_hat": 0.01, "v_C_prev": 24.0,
            "i_D_avg": 0.5, "integ": 0.0, "trip": 0.0, "uvlo": 0.0, "frozen": 0.0, "v_C_seen": 23.9, "off_last": 0.0,
            "v_C_prior": 24.0}
    if comp.program.model_params:
        base.update(nominal_model_params(comp.spec))
    q = leaf_formats(comp)
    return quantised(comp, {k: [r.get(k, v) for r in rows] for k, v in base.items() if k in q})


def _step(comp, rows):
    vec = _vectors(comp, rows)
    c = run_c(comp, vec)
    e, _, _ = emulate(comp, vec)
    for k in c:
        assert np.array_equal(c[k], e[k]), k
    q_trip = next(n.q for n in comp.graph.nodes if n.op == "state" and n.name == "trip")
    return c, c["next_trip"] * 2.0 ** -q_trip


def test_trips_hold_the_switch_off_and_count_down_to_the_retry(comp):
    spec = comp.spec
    n_retry = contract.retry_periods(spec)
    rows = [{}, {"i_L": 14.5}, {"v_C": 31.0}, {"trip": 5.0}, {"trip": 1.0}, {"uvlo": 1.0, "v_in": 8.2},
            {"uvlo": 0.0, "v_in": 8.2}, {"uvlo": 1.0, "v_in": 8.6}, {"v_in": 7.5}]
    c, trip = _step(comp, rows)
    b = contract.PROTECT_BITS
    assert list(c["protect"]) == [0, b["over_current"] | b["latched"], b["over_voltage"] | b["latched"],
                                  b["latched"], 0, b["uvlo"], 0, 0, b["uvlo"]]
    assert list(trip) == [0, n_retry, n_retry, 4, 0, 0, 0, 0, 0]
    held = c["protect"] != 0
    for k, v in contract.HELD_OFF.items():
        assert np.all(c[k][held] == v), k
    assert np.all(c["next_u_prev"][held] == 0) and np.all(c["next_d_prev"][held] == 0)
    assert np.all(c["d_index"][~held] >= 0)             # running: a candidate of D


@pytest.mark.parametrize("field,value,fix", [
    ("v_o_max", "20 V", "above the output reference"),
    ("uvlo", ["9 V", "8 V"], "low < high"),
    ("uvlo", ["8 V", "13 V"], "below the nominal input"),
    ("retry_after", "1 us", "at least one period"),
    ("v_C_max", "25 V", "lower v_o_max"),
])
def test_bad_ratings_name_the_field_and_the_fix(field, value, fix):
    data = yaml.safe_load(SPEC.read_text())
    data["ratings"][field] = value
    with pytest.raises(SpecError) as e:
        parse_spec(data, spec_dir=str(SPEC.parent))
    assert e.value.field == f"ratings.{field}"
    assert fix in str(e.value)


def _mpc(spec, scenario):
    return simulate(spec, scenario, ["mpc"])["runs"][0]


@pytest.mark.slow
def test_vin_loss_locks_out_and_restarts():
    spec = load_spec(SPEC)
    m = _mpc(spec, "fault_vin_loss")
    assert m["within_ratings"] and m["settled"]
    assert 1.9e-3 <= m["held_off_s"] <= 2.2e-3          # V_in is gone for 2 ms


@pytest.mark.slow
def test_open_load_stays_within_the_ratings():
    m = _mpc(load_spec(SPEC), "fault_open_load")
    assert m["within_ratings"], m


@pytest.mark.slow
def test_a_frozen_v_C_sensor_is_held_off_by_the_detector_and_else_by_the_hardware_trip():
    """v_C's sensor freezes at a reading a few LSB below V_o_ref. The step's frozen-sensor
    detector (ratings.frozen_after = 128) holds the switch off 128 periods later, within the
    ratings. Without it the voltage loop winds up, and the step's own over-voltage trip, which
    reads the same frozen sensor, cannot see v_o rise; only the firmware's CMPSS comparator on
    the pin holds it, at 1.05 v_o_max (docs/protection.md)."""
    spec = load_spec(SPEC)
    m = _mpc(spec, "fault_stuck_v_C")
    assert m["within_ratings"] and m["v_o_peak_v"] < spec.converter.V_o_ref + 0.2, m
    r = run(spec, spec.scenario("fault_stuck_v_C"), GeneratedMPC(compile_spec(spec)))
    held = np.nonzero(r.protect.astype(int) & contract.PROTECT_BITS["frozen_sensor"])[0]
    assert held.size and abs(r.t[held[0]] - (1e-3 + spec.ratings.frozen_after * spec.T_s)) < 2 * spec.T_s
    assert (r.protect[held[0]:] != 0).all()                     # held while the sensor stays frozen
    # without the detector: the reading pinned 3 LSB below V_o_ref, as the docstring's case (where
    # the last sample froze above V_o_ref the loop winds down instead, and v_o sags under the step)
    bare = edited_spec(ratings__frozen_after=None, scenarios__fault_stuck_v_C__v_C_stuck_value="23.95 V")
    m = _mpc(bare, "fault_stuck_v_C")
    assert m["v_o_peak_v"] > bare.ratings.v_o_max and not m["within_ratings"]
    fw = simulate(bare, "fault_stuck_v_C", ["mpc"], impl="firmware")
    assert bare.ratings.v_o_max < fw["v_o_peak_v"] <= 1.05 * bare.ratings.v_o_max + 0.05 < bare.ratings.v_C_max


def test_no_scenario_but_the_frozen_sensor_trips_the_detector():
    spec = load_spec(SPEC)
    g = GeneratedMPC(compile_spec(spec))
    for sc in spec.scenarios:
        if sc.name in ("fault_stuck_v_C", "fault_output_short"):
            continue
        r = run(spec, sc, g)
        assert not (r.protect.astype(int) & contract.PROTECT_BITS["frozen_sensor"]).any(), sc.name


def test_frozen_after_is_checked():
    with pytest.raises(SpecError, match=r"ratings\.frozen_after.*whole number"):
        edited_spec(ratings__frozen_after=4)


@pytest.mark.slow
def test_output_short_trips_and_recovers_but_the_diode_path_is_the_source_s():
    """A boost cannot limit a short through its diode: the switch is held off (so it is not
    the switch that carries the fault), i_L is set by V_in over the loop's resistance, and the
    converter restarts once the short is released (docs/protection.md)."""
    spec = load_spec(SPEC)
    m = _mpc(spec, "fault_output_short")
    assert m["held_off_s"] >= 1.5e-3 and m["settled"]
    assert m["i_L_peak_a"] > spec.ratings.i_L_peak      # honest: beyond the rating, physics
    assert not m["within_ratings"]


def test_scenario_acceptance_names_each_failure():
    """Issue 10, item 3: a PASS needs every scenario's acceptance; each failure is named."""
    from sim.metrics import acceptance
    spec = load_spec(SPEC)
    good = {"settled": True, "settling_band_v": 0.024, "steady_state_error_v": 0.001, "avg_pp_v": 0.01,
            "within_ratings": True, "i_L_peak_a": 5.0, "v_o_peak_v": 24.1, "v_C_peak_v": 24.1}
    assert acceptance(spec, "steady_200ohm", good) == []
    bad = dict(good, settled=False, avg_pp_v=0.03, within_ratings=False, i_L_peak_a=20.0)
    why = acceptance(spec, "steady_200ohm", bad)
    assert why[0] == "not settled" and "limit cycle" in why[1] and "i_L 20.0 A > 14 A" in why[2]
    # a fault that does not clear need only stay within the ratings
    assert acceptance(spec, "fault_stuck_v_C", dict(good, settled=False, steady_state_error_v=3.0)) == []


def test_an_unknown_acceptance_is_refused():
    data = yaml.safe_load(SPEC.read_text())
    data["scenarios"]["steady_200ohm"]["accept"] = "hope"
    with pytest.raises(SpecError) as e:
        parse_spec(data, spec_dir=str(SPEC.parent))
    assert e.value.field == "scenarios.steady_200ohm.accept"


def test_the_uvlo_fix_gives_an_example_below_the_specs_own_input():
    """The example in the fix is derived from V_in (70 % / 75 %, as pecgen new writes), not a
    fixed [8 V, 9 V] that lies above a 5 V design's input (issue 41)."""
    import re
    data = yaml.safe_load(SPEC.read_text())
    data["ratings"]["uvlo"] = ["13 V", "14 V"]
    with pytest.raises(SpecError) as e:
        parse_spec(data, spec_dir=str(SPEC.parent))
    lo, hi = (float(x) for x in re.search(r"e\.g\. \[([\d.]+) V, ([\d.]+) V\]", e.value.fix).groups())
    V_in = float(str(data["converter"]["V_in"]).split()[0])
    assert 0 < lo < hi < V_in and lo == pytest.approx(0.7 * V_in, rel=0.01)
