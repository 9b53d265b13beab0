"""sampling.pwm_periods (issue 10: the examples up to 1 MHz): the PWM runs k switching periods
per control period, the step predicts over all k, and the firmware loads each decision at the
control period's start. docs/timing.md, "Above the ISR's own rate"."""

import numpy as np
import pytest
import yaml

from codegen.check.verify import window_check
from codegen.core import model as M
from codegen.design import rules
from codegen.errors import SpecError
from codegen.pipeline import compile_spec
from codegen.spec import formulas as design
from codegen.spec.parse import load_spec, parse_spec
from codegen.timing.audit import audit
from pecgen.cli import main
from sim.loop import control_period
from sim.plant import Load, Plant, model_circuit_control_period, model_circuit_period
from sim.tuning import plant_params

from .conftest import ROOT, pecgen_new

EXAMPLE = ROOT / "spec" / "examples" / "boost_12v_48v_1mhz.yaml"


def _data(**sampling):
    data = yaml.safe_load(EXAMPLE.read_text())
    data["sampling"] = sampling
    return data


def test_the_control_period_holds_pwm_periods_switching_periods():
    spec = load_spec(EXAMPLE)
    assert spec.pwm_periods == 20
    assert spec.T_s == pytest.approx(20e-6) and spec.T_pwm == pytest.approx(1e-6)
    assert spec.f_sw == pytest.approx(1e6) and spec.f_s == pytest.approx(50e3)
    same = parse_spec(_data(f_s="50 kHz", pwm_periods=20))      # f_s (the control rate) and k say the same
    assert same.T_s == pytest.approx(spec.T_s) and same.T_pwm == pytest.approx(spec.T_pwm)


@pytest.mark.parametrize("sampling, field", [
    ({"f_sw": "1 MHz", "pwm_periods": 0}, "sampling.pwm_periods"),
    ({"f_sw": "1 MHz", "pwm_periods": 2.5}, "sampling.pwm_periods"),
    ({"f_sw": "1 MHz", "pwm_periods": True}, "sampling.pwm_periods"),
    ({"f_sw": "1 MHz", "f_s": "50 kHz"}, "sampling"),
])
def test_a_bad_sampling_section_names_its_field(sampling, field):
    with pytest.raises(SpecError) as e:
        parse_spec(_data(**sampling))
    assert e.value.field == field


def test_what_reads_the_switching_period_itself_is_refused_or_left_out():
    data = yaml.safe_load(EXAMPLE.read_text())
    findings = rules.check(parse_spec(data))
    assert [f.field for f in findings if f.level == "warning"] == ["sampling.pwm_periods"]   # the health monitor
    assert "left out" in next(f.reason for f in findings if f.field == "sampling.pwm_periods")
    assert compile_spec(parse_spec(data), with_pinn=False).health is None
    data["pinn"] = {"enabled": True, "model": "none.onnx"}
    assert "pinn.enabled" in {f.field for f in rules.errors(rules.check(parse_spec(data)))}
    # the control time base (ePWM1) counts k switching periods in its 16-bit TBPRD
    slow = _data(f_sw="80 kHz", pwm_periods=64)         # 64 x 1,250 ticks
    slow["controller"]["voltage_loop"]["crossover"] = "20 Hz"
    assert "sampling.pwm_periods" in {f.field for f in rules.errors(rules.check(parse_spec(slow)))}


def test_check_stops_on_a_pinn_with_pwm_periods_and_writes_nothing(tmp_path, capsys):
    data = yaml.safe_load(EXAMPLE.read_text())
    data["pinn"] = {"enabled": True, "model": "none.onnx"}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    assert main(["generate", str(bad), "-o", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pinn.enabled" in err[0] and "fix:" in err[0]
    assert not (tmp_path / "gen").exists()


def test_the_structured_solver_with_pwm_periods_needs_on_first_patterns():
    with pytest.raises(SpecError) as e:
        parse_spec({**yaml.safe_load(EXAMPLE.read_text()),
                    "controller": {**yaml.safe_load(EXAMPLE.read_text())["controller"], "patterns": "both",
                                   "solver": "structured"}})
    assert e.value.field == "controller.patterns"


def test_one_pwm_period_is_the_papers_prediction_exactly():
    """k = 1: control_period_prediction is period_prediction, drift 0 (generated/ is unchanged,
    and CI checks it byte for byte)."""
    spec = load_spec(ROOT / "spec" / "pmlkboostevm.yaml")
    f = M.prediction_functions(spec)
    x = (3.0, 24.1, 12.0, 1 / 100.0, 0.5)
    want = model_circuit_period(spec.converter, spec.T_s, 1, x[0], x[1], x[2], x[3], x[4])
    assert abs(f[1][0](*x) - want[0]) < 1e-3 and abs(f[1][1](*x) - want[1]) < 1e-4


def test_the_control_period_prediction_tracks_the_exact_switching_periods_in_ccm():
    """Near the operating point and d_ss, where the current stays above zero for the whole
    control period: within 0.75 A, 30 mV and 0.25 A of the exact circuit's 20 switching
    periods (docs/timing.md has the distribution)."""
    spec = load_spec(EXAMPLE)
    c, env = spec.converter, spec.envelope
    f = M.prediction_functions(spec)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(200):
        vin = rng.uniform(*env.V_in)
        R = np.exp(rng.uniform(np.log(env.R_load[0]), np.log(c.R_load * 2)))
        d = design.steady_state_duty(vin, c.V_o_ref, R, c.R_L, c.R_C) + rng.uniform(-0.03, 0.03)
        i0 = c.V_o_ref ** 2 / (R * vin) * rng.uniform(0.8, 1.2)
        v0 = c.V_o_ref * rng.uniform(0.99, 1.01)
        want = model_circuit_control_period(c, spec.T_pwm, spec.pwm_periods, 1, i0, v0, vin, 1 / R, d)
        if want[0] <= 0.1:
            continue
        got = [f[1][col](i0, v0, vin, 1 / R, d) for col in range(3)]
        assert abs(got[0] - want[0]) < 0.75 and abs(got[1] - want[1]) < 0.03 and abs(got[2] - want[2]) < 0.25
        checked += 1
    assert checked > 100


def test_the_locator_scaled_to_the_control_period_finds_the_enumerations_duty():
    res = window_check(compile_spec(load_spec(EXAMPLE), with_pinn=False), n=20_000)
    assert res["mismatch"] == 0 and res["equal"] > 0.95 * res["vectors"]


def test_the_derived_duties_lie_on_whole_ticks():
    d = design.tick_duty_set(0.1, 0.8, 40, 100)          # derived_duty_set's range: 0.05 to 0.82
    assert len(d) == 40 and d[0] <= 0.05 and d[-1] == pytest.approx(0.82)
    steps = np.diff(np.array(d) * 100)
    assert np.allclose(steps, steps[0]) and np.allclose(steps, np.round(steps)) and round(steps[0]) >= 1
    spec = load_spec(EXAMPLE)
    ticks = np.array(spec.controller.duty_set) * 100
    assert np.allclose(ticks, np.round(ticks), atol=1e-9)


def test_the_plant_runs_k_switching_periods_per_decision():
    spec = load_spec(EXAMPLE)
    p = plant_params(spec)
    a, b = Plant(p, Load("cr", spec.converter.R_load), 5.0, 48.0), Plant(p, Load("cr", spec.converter.R_load), 5.0, 48.0)
    n_on = 75
    i1, v1, lo, hi, mean = control_period(a, 1, n_on, spec.pwm_periods)
    peaks = []
    for _ in range(spec.pwm_periods):
        i, v, *_ = b.period(1, n_on)
        peaks.append(b.i_peak)
    assert (i1, v1) == (i, v) and a.i_peak == max(peaks)
    assert a.t == pytest.approx(spec.T_s, rel=1e-9)
    assert lo <= mean <= hi


def test_the_audit_prices_the_isr_at_the_control_rate():
    res = audit(compile_spec(load_spec(EXAMPLE), with_pinn=False))
    isr = res["functions"]["boost_12v_48v_1mhz_isr"]
    assert isr["rate_hz"] == pytest.approx(50e3) and isr["budget_cycles"] < 4000 and isr["fits"]


def test_pecgen_new_decides_every_few_periods_above_70_khz(tmp_path, capsys):
    r, spec = pecgen_new(tmp_path / "s.yaml", capsys, "--fsw", "500kHz")
    assert r["pwm_periods"] == spec.pwm_periods == 10 and spec.f_s == pytest.approx(50e3)
    assert r["fits"] and r["solver"] == "structured"
    assert pecgen_new(tmp_path / "t.yaml", capsys, "--fsw", "60kHz")[0]["pwm_periods"] == 1


def test_the_firmware_loads_each_decision_at_the_control_periods_start(tmp_path):
    """ePWM1 counts the control period and syncs the gate (EPWM2A), whose CMPA and AQCTLA
    load on that SYNC only; the driverlib fake runs the plant only for that set-up
    (fake_pwm_periods), and the ISR then decides as the step does."""
    from sim.firmware import FirmwareMPC
    spec = load_spec(EXAMPLE)
    fw = FirmwareMPC(compile_spec(spec, with_pinn=False), workdir=tmp_path)
    fw.reset(spec.converter.V_in)
    assert fw.lib.fake_pwm_periods() == 20
    log = fw.config_log()
    EPWM1, EPWM2 = 0x4000, 0x4100
    assert ("EPWM_setTimeBasePeriod", (EPWM1, 20 * 100 - 1)) in log and ("EPWM_setTimeBasePeriod", (EPWM2, 99)) in log
    assert ("EPWM_setCounterCompareShadowLoadMode", (EPWM2, 0, 8)) in log      # EPWM_COMP_LOAD_ON_SYNC_ONLY
    assert ("EPWM_setSyncOutPulseMode", (EPWM1, 1)) in log                       # SYNCO at TBCTR = 0
    assert ("EPWM_enableADCTrigger", (EPWM1, 0)) in log                          # the sample: ePWM1's SOCA


def test_pecgen_new_refuses_a_count_of_periods_it_cannot_use(tmp_path, capsys):
    out = tmp_path / "x.yaml"
    assert main(["new", "--vin", "5V", "--vout", "12V", "--power", "10W", "--fsw", "1MHz", "--pwm-periods", "0",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pecgen: error: --pwm-periods: ") and "fix: " in err[0]
    assert not out.exists()
