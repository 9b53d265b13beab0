"""controller.voltage_loop.fine_band: inside +-fine_band of V_o,ref the outer loop is the PI of
fine_crossover (the same phase margin), outside it the main PI's slope, continuous at the
band's edge (docs/simulation.md)."""
import numpy as np
import pytest

from codegen.check.verify import verify
from codegen.core.model import nominal_model_params
from codegen.core.reference import build_reference
from codegen.errors import SpecError
from codegen.pipeline import compile_spec
from codegen.spec import formulas as design

from .conftest import edited_spec, mean_ripple

FINE = {"controller__voltage_loop__fine_band": "10 mV", "controller__voltage_loop__fine_crossover": "1 kHz"}


@pytest.fixture(scope="module")
def pair():
    """The shipped step without the fine band, and with a 10 mV / 1 kHz one."""
    return [compile_spec(edited_spec(**e), with_pinn=False) for e in ({}, FINE)]


def _pi_part(comp, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The outer loop's error e_v and i_L,ref less its feed-forward, for samples V_o,ref - e at an
    integrator of 0 (the reference model, one vector per sample; e_v is e plus the ESR
    correction of the load current's drop)."""
    V_o = comp.spec.converter.V_o_ref
    n = len(e)
    leaves = {"i_L": 1.0, "v_in": 12.0, "u_prev": 1.0, "d_prev": 0.3, "G_hat": 1 / 100, "i_D_avg": 0.24,
              "integ": 0.0, "trip": 0.0, "uvlo": 0.0, "frozen": 0.0, "off_last": 0.0}   # off_last 0: no ESR correction
    leaves.update(nominal_model_params(comp.spec))
    vec = {k: np.full(n, float(v)) for k, v in leaves.items()
           if k in comp.program.inputs + comp.program.state + comp.program.model_params}
    for k in ("v_C", "v_C_prev", "v_C_seen", "v_C_prior"):
        if k in comp.program.inputs + comp.program.state:
            vec[k] = V_o - e
    r = build_reference(comp.program).evaluate(vec)
    return r["e_v"], r["i_L_ref"] - V_o ** 2 * r["G_f"] / 12.0


def test_the_gains_are_the_fine_crossovers():
    ctl = edited_spec(**FINE).controller
    C, D = 1030e-6, 1 - 12 / 24
    assert ctl.fine_band == pytest.approx(0.010)
    assert (ctl.k_p_fine, ctl.k_i_fine) == pytest.approx(design.outer_loop_gains(1000.0, 60.0, C, D), rel=1e-12)
    assert ctl.k_p_fine == pytest.approx(ctl.k_p / 4, rel=1e-12)          # k_p scales with f_c
    assert ctl.k_i_fine == pytest.approx(ctl.k_i / 16, rel=1e-12)         # k_i with f_c^2


def test_inside_the_band_the_slope_is_the_fine_gains_outside_the_main(pair):
    """The PI part of i_L,ref against the error: k_p,fine + k_i,fine T_s inside the band, the
    main k_p + k_i T_s beyond it, and no step at the edge."""
    comp = pair[1]
    ctl, T_s = comp.spec.controller, comp.spec.T_s
    e = np.array([0.0, 0.004, 0.008, 0.012, 0.016, 0.020, 0.024, -0.004, -0.008])
    e_seen, p = _pi_part(comp, e)      # prior = sample: the observer's v_C is the sample
    inside = (ctl.k_p_fine + ctl.k_i_fine * T_s)
    outside = (ctl.k_p + ctl.k_i * T_s)
    assert (p[2] - p[1]) / (e_seen[2] - e_seen[1]) == pytest.approx(inside, rel=1e-3)
    assert (p[4] - p[3]) / (e_seen[4] - e_seen[3]) == pytest.approx(outside, rel=1e-3)
    assert (p[6] - p[5]) / (e_seen[6] - e_seen[5]) == pytest.approx(outside, rel=1e-3)
    assert (p[8] - p[7]) / (e_seen[8] - e_seen[7]) == pytest.approx(inside, rel=1e-3)
    band = ctl.fine_band
    edge = inside * (band - e_seen[0]) + outside * (e_seen[4] - band)   # continuous at the edge
    assert p[4] - p[0] == pytest.approx(edge, rel=1e-3)
    e_plain, without = _pi_part(pair[0], e)
    assert (without[2] - without[1]) / (e_plain[2] - e_plain[1]) == pytest.approx(outside, rel=1e-3)


def test_the_c_is_bit_exact_and_decides_as_the_enumeration(pair):
    r = verify(pair[1], n=5000, seed=3)
    assert r["passed"] and r["mismatch_vs_emulator"] == 0


def test_it_lowers_the_light_load_ripple(pair):
    """At 200 ohm the 4 kHz loop turns the sample's noise into ~11 mV of ripple; the 1 kHz fine
    loop inside 10 mV of the reference lowers it (10.6 to 6.6 mV over these 2 seeds; 3 seeds in
    docs/simulation.md)."""
    without, with_fine = (mean_ripple(c, "steady_200ohm") for c in pair)
    print(f"200 ohm ripple: {without * 1e3:.1f} mV without the fine band, {with_fine * 1e3:.1f} mV with it")
    assert with_fine < 0.8 * without


@pytest.mark.parametrize("edit, field, message", [
    ({"controller__voltage_loop__fine_band": "10 mV"}, "controller.voltage_loop.fine_band", "without fine_crossover"),
    ({"controller__voltage_loop__fine_crossover": "1 kHz"}, "controller.voltage_loop.fine_crossover",
     "without fine_band"),
    ({**FINE, "controller__voltage_loop__fine_crossover": "5 kHz"}, "controller.voltage_loop.fine_crossover",
     "not below the crossover"),
    ({**FINE, "controller__voltage_loop__fine_band": "-5 mV"}, "controller.voltage_loop.fine_band", "must be positive"),
    ({**FINE, "controller__voltage_loop__fine_band": "20 V"}, "controller.voltage_loop.fine_band", "not small"),
])
def test_a_bad_fine_band_names_its_field(edit, field, message):
    with pytest.raises(SpecError, match=message) as e:
        edited_spec(**edit)
    assert e.value.field == field
