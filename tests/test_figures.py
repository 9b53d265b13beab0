"""Every figure `pecgen check` prints agrees with the textbook and with the comments of the spec
`pecgen new` wrote (issue 42): a grid of designs, 3.3 V to 400 V out, 5 W to 1 kW, 50 kHz to
1 MHz, one to 20 switching periods per decision. The spec is `pecgen new`'s text (derive and
render, without the solver-window search, which does not touch these figures); the figures
are `pecgen check`'s (codegen.core.figures.derived_figures, what cmd_check prints)."""
import math
import re

import pytest
import yaml

from codegen.core.figures import derived_figures
from codegen.design.new import baseline_candidates, derive, render
from codegen.errors import SpecError
from codegen.spec.parse import parse_spec

# (V_in, V_o): 3.3 V to 400 V out
CONVERSIONS = [(2.5, 3.3), (3.3, 5.0), (5.0, 20.0), (12.0, 48.0), (24.0, 60.0), (48.0, 400.0)]
POWERS = [5.0, 60.0, 1000.0]
F_SW = [50e3, 100e3, 250e3, 500e3, 1e6]
PWM_PERIODS = [None, 1, 7, 20]       # None: pecgen new's own choice (ceil(f_sw / 50 kHz) above 70 kHz)
TOL = 0.01


def _designs():
    for v_in, v_o in CONVERSIONS:
        for P in POWERS:
            for f in F_SW:
                for k in PWM_PERIODS:
                    yield pytest.param(v_in, v_o, P, f, k, id=f"{v_in:g}V-{v_o:g}V-{P:g}W-{f / 1e3:g}kHz-K{k}")


def _spec_text(v_in, v_o, P, f, k):
    d = derive("grid", v_in, v_o, P, f, pwm_periods=k)
    return d, render(d, baseline_candidates(d)[0])


def _close(got, want, what):
    assert math.isclose(got, want, rel_tol=TOL, abs_tol=1e-12), f"{what}: {got} against {want}"


@pytest.mark.parametrize("v_in,v_o,P,f,k", list(_designs()))
def test_each_figure_is_the_textbooks_and_the_specs_comments_agree(v_in, v_o, P, f, k):
    try:
        d, text = _spec_text(v_in, v_o, P, f, k)
    except SpecError as e:      # pecgen new refuses it with a one-line reason (e.g. an L below the wiring's)
        pytest.skip(f"pecgen new refuses this design: {e}")
    spec = parse_spec(yaml.safe_load(text), default_name="grid")     # what pecgen new wrote must load
    fig = derived_figures(spec)
    c = spec.converter
    K = spec.pwm_periods
    f_sw = f
    D = 1 - c.V_in / c.V_o_ref
    # the textbook, from the spec's own values
    _close(fig["ideal_duty"], D, "ideal duty")
    _close(fig["K_crit"], D * (1 - D) ** 2, "K_crit")
    _close(fig["ccm_dcm_boundary_load_ohm"], 2 * c.L * f_sw / (D * (1 - D) ** 2), "R_crit = 2 L f_sw / (D (1-D)^2)")
    _close(fig["K_nominal"], 2 * c.L * f_sw / c.R_load, "K = 2 L f_sw / R")
    _close(fig["inductor_ripple_pp_A"], c.V_in * D / (c.L * f_sw), "ripple = V_in D / (L f_sw)")
    _close(fig["pwm_frequency_hz"], f_sw, "the PWM runs at f_sw")
    assert abs(fig["pwm_frequency_error_pct"]) < 100 * TOL
    _close(fig["pwm_frequency_error_pct"], 100 * (fig["pwm_frequency_hz"] / f_sw - 1), "PWM error")
    _close(fig["T_pwm_us"], 1e6 / f_sw, "switching period")
    _close(fig["T_s_us"], K * 1e6 / f_sw, "control period: K switching periods")
    assert fig["pwm_periods"] == K == (k if k is not None else d.pwm_periods)
    assert fig["pwm_tbprd"] + 1 == round(100e6 / f_sw)
    assert fig["cycle_budget_per_period"] == math.floor(200e6 * K / f_sw + 1e-9)
    assert fig["nominal_mode"] == ("CCM" if c.R_load < fig["ccm_dcm_boundary_load_ohm"] else "DCM")
    _close(fig["d_ss_nominal"], 1 - c.V_in / c.V_o_ref * (1 + (c.R_L + c.R_C) / c.R_load), "d_ss (Eq. 26)")
    assert fig["duty_set_cmpa_values"] == len(spec.controller.duty_set)       # pecgen new's duties never collide
    # the spec's comments say the same
    m = re.search(r"Nominal duty ([\d.]+); the CCM/DCM\n# boundary load at nominal V_in is ([\d.]+) ohm", text)
    assert m, "the envelope comment names the duty and the boundary"
    _close(float(m[1]), fig["ideal_duty"], "the comment's nominal duty")
    _close(float(m[2]), fig["ccm_dcm_boundary_load_ohm"], "the comment's boundary load")
    m = re.search(r"ripple of the ([\d.e+]+) A input current", text)
    _close(float(m[1]), P / v_in, "the comment's input current")
    m = re.search(r"R_load: ([\d.]+) ohm", text)
    _close(float(m[1]), v_o ** 2 / P, "the comment's rated load")
    m = re.search(r"crossover: ([\d.]+) (k?)Hz   # f_s / 150", text)
    _close(float(m[1]) * (1e3 if m[2] else 1.0), 1e6 / (150 * fig["T_s_us"]), "the outer loop's f_s / 150")
    if K > 1:
        m = re.search(r"on whole ticks of the\n  # (\d+)-tick PWM period", text)
        assert m and int(m[1]) == fig["pwm_tbprd"] + 1
    m = re.search(r"the larger of [\d.]+ % output ripple \(([\d.e+]+) uF\)", text)
    I_o = P / v_o
    _close(float(m[1]) * 1e-6, I_o * D / (f_sw * 0.005 * v_o), "the comment's C for 0.5 % ripple = I_o D / (f_sw dV)")


def test_the_grid_covers_what_the_issue_names():
    """Most of the grid is designed (the rest is refused with a reason), across every axis."""
    made = []
    for p in _designs():
        v_in, v_o, P, f, k = p.values
        try:
            made.append((v_o, P, f, _spec_text(v_in, v_o, P, f, k)[0].pwm_periods))
        except SpecError:
            pass
    assert len(made) >= 160
    assert {3.3, 400.0} <= {x[0] for x in made} and {5.0, 1000.0} <= {x[1] for x in made}
    assert {50e3, 1e6} <= {x[2] for x in made} and {1, 7, 20} <= {x[3] for x in made}
