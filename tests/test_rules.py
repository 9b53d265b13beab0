"""Design rules (issue 10, item 1): each names the field, the reason and the fix; errors stop
the commands, warnings are listed by `check` and in the build report."""
import json

import pytest
import yaml

from codegen.design import rules
from codegen.errors import SpecError
from codegen.spec.parse import load_spec, parse_spec
from pecgen.cli import main

from .conftest import ROOT, edited_spec, pecgen_new

SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


_spec = edited_spec


def _fields(spec, level="error"):
    return {f.field for f in rules.check(spec) if f.level == level}


def test_the_shipped_designs_pass_every_rule():
    assert rules.errors(rules.check(load_spec(SPEC))) == []
    assert rules.errors(rules.check(load_spec(ROOT / "tests" / "data" / "boost_5v_12v.yaml"))) == []


def test_a_48v_to_400v_design_with_the_shipped_settings_is_refused():
    """The issue's second design: D tops out below d_ss, the input current leaves the i_L
    envelope, and the ADC's v_C range ends at 60 V. (The shipped outer loop's 4 kHz crossover
    is refused at 50 kHz by the spec itself, above f_s / 20: the design takes 1 kHz.)"""
    with pytest.raises(SpecError, match="controller.voltage_loop.crossover"):
        _spec(sampling__f_s="50 kHz")
    s = _spec(converter__V_in="48 V", converter__V_o_ref="400 V", converter__L="1 mH", converter__C="100 uF",
              converter__R_load="100 ohm", sampling__f_s="50 kHz",
              envelope__V_in=["40 V", "56 V"], envelope__v_C=["0 V", "450 V"], envelope__R_load=["100 ohm", "5000 ohm"],
              pinn__V_in_range=["40 V", "56 V"], pinn__R_range=["100 ohm", "5000 ohm"], ratings__v_o_max="420 V",
              ratings__v_C_max="450 V", ratings__uvlo=["30 V", "35 V"], controller__voltage_loop__crossover="1 kHz")
    assert {"controller.duty_set", "envelope.i_L", "sensors.v_C.gain"} <= _fields(s)     # v_C's front end: [0, 60) V
    f = next(x for x in rules.check(s) if x.field == "controller.duty_set")
    assert "d_ss" in f.reason and "add duties up to" in f.fix


def test_a_value_without_its_prefix_is_flagged():
    f = next(x for x in rules.check(_spec(converter__L=10)) if x.field == "converter.L")
    assert f.level == "warning" and "did you mean 10 uH?" in f.fix
    f = next(x for x in rules.check(_spec(converter__C="1 nF")) if x.field == "converter.C")
    assert "1e-09 F is implausible" in f.reason and "did you mean" not in f.fix   # too small: no prefix fixes it


def test_huge_duty_sets_and_a_16_bit_overflow_are_caught():
    assert "controller.duty_set" in _fields(_spec(controller__duty_set=[round(0.05 + k * 0.9 / 2000, 6)
                                                                        for k in range(2000)]))
    many = _spec(controller__duty_set=[round(0.05 + k * 0.8 / 100, 6) for k in range(100)])
    assert "target.unroll" in _fields(many, "warning")
    # (the outer loop's crossover below f_s / 20, else the spec itself is refused first)
    assert "sampling.f_s" in _fields(_spec(sampling__f_s="1 kHz", controller__voltage_loop__crossover="20 Hz"))


def test_pinn_ranges_must_contain_the_nominal_design():
    assert "pinn.R_range" in _fields(_spec(pinn__R_range=["200 ohm", "500 ohm"]))
    assert "pinn.L_range" in _fields(_spec(pinn__L_range=[1.1, 1.3]))


def test_errors_stop_the_commands_and_check_lists_them(tmp_path, capsys):
    data = yaml.safe_load(SPEC.read_text())
    data["controller"]["duty_set"] = [0.1, 0.2, 0.3]
    data["pinn"]["model"] = str(SPEC.parent / data["pinn"]["model"])
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    assert main(["check", str(bad), "--json"]) == 2
    out = json.loads(capsys.readouterr().out)
    assert any(f["field"] == "controller.duty_set" and f["level"] == "error" for f in out["design_rules"])
    assert main(["generate", str(bad), "-o", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.duty_set" in err[0] and "fix:" in err[0]
    assert not (tmp_path / "gen").exists()


# --- derived from the design (issue 10, item 2) --------------------------------------------
def _without(*paths):
    data = yaml.safe_load(SPEC.read_text())
    for path in paths:
        d = data
        keys = path.split("__")
        for k in keys[:-1]:
            d = d[k]
        d.pop(keys[-1])
    return data


def test_outer_loop_gains_follow_crossover_and_phase_margin():
    from codegen.spec import formulas as design
    k_p, k_i = design.outer_loop_gains(4e3, 60.0, 1030e-6, 0.5)     # the shipped spec's derivation
    assert k_p == pytest.approx(44.8, rel=1e-2) and k_i == pytest.approx(6.5e5, rel=1e-2)
    data = yaml.safe_load(SPEC.read_text())
    ctl = parse_spec(data, spec_dir=str(SPEC.parent)).controller
    assert (ctl.k_p, ctl.k_i) == pytest.approx((k_p, k_i))
    data["controller"]["voltage_loop"]["crossover"] = "1.5 kHz"            # k_p in f_c, k_i in f_c^2
    ctl = parse_spec(data, spec_dir=str(SPEC.parent)).controller
    assert (ctl.k_p, ctl.k_i) == pytest.approx((k_p * 1.5 / 4, k_i * (1.5 / 4) ** 2))
    data["controller"]["voltage_loop"]["crossover"] = "4 kHz"
    # a design with another C gets gains for its own C
    data["converter"]["C"] = "220 uF"
    assert parse_spec(data, spec_dir=str(SPEC.parent)).controller.k_p == pytest.approx(k_p * 220 / 1030)
    data["controller"]["voltage_loop"]["k_p"] = "45 A/V"
    with pytest.raises(Exception, match="not both"):
        parse_spec(data, spec_dir=str(SPEC.parent))


def test_an_omitted_duty_set_is_derived_from_the_operating_range():
    data = _without("controller__duty_set")
    data["controller"]["M"] = 12
    s = parse_spec(data, spec_dir=str(SPEC.parent))
    assert len(s.controller.duty_set) == 12
    d_lo, d_hi = rules.required_duty_range(s)
    assert min(s.controller.duty_set) <= d_lo and max(s.controller.duty_set) >= d_hi
    assert not {f.field for f in rules.check(s)} & {"controller.duty_set"}
    data["controller"]["duty_set"] = [0.2, 0.5]
    with pytest.raises(Exception, match="not both"):
        parse_spec(data, spec_dir=str(SPEC.parent))


def test_pecgen_new_writes_a_spec_that_loads_passes_the_rules_and_compiles(tmp_path, capsys):
    out = tmp_path / "b5.yaml"
    info, s = pecgen_new(out, capsys, "--fsw", "100kHz")
    assert s.name == "b5" and info["name"] == "b5"
    # it says whether the audit fits, and up to which f_s (the ISR takes a period less the ADC latency);
    # above 70 kHz it decides once in two switching periods (sampling.pwm_periods)
    assert info["pwm_periods"] == s.pwm_periods == 2 and s.f_s == pytest.approx(50e3)
    assert info["fits"] == (info["f_s_max_hz"] >= s.f_s) and info["isr_cycles"] > 0
    assert rules.errors(rules.check(s)) == []
    assert s.converter.R_load == pytest.approx(14.4) and len(s.controller.duty_set) == 10
    assert "uH" in out.read_text() and "# L = " in out.read_text()      # it says how each value was derived
    assert s.scenario("step_down").steps[0][1] == pytest.approx(14.4 / 0.2)
    assert main(["generate", str(out), "-o", str(tmp_path / "gen")]) == 0
    assert (tmp_path / "gen" / "b5.c").exists()
    from sim.simulate import simulate  # it regulates, and its PI baseline can be tuned
    for m in simulate(s, "step_up", ["mpc", "pi"])["runs"]:
        assert m["settled"] and m["within_ratings"], m
    capsys.readouterr()
    assert main(["new", "--vin", "5V", "--vout", "12V", "--power", "10W", "--fsw", "100kHz", "-o", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["new", "--vin", "12V", "--vout", "5V", "--power", "10W", "--fsw", "100kHz"]) == 2
    assert "only steps up" in capsys.readouterr().err


@pytest.mark.slow
def test_pecgen_new_sizes_the_solver_window_so_that_verify_passes(tmp_path, capsys):
    """3.3 V -> 13.2 V, 200 W: with the paper's model (no diode drop) the locator's first-order
    model leaves the enumeration's arg-min outside windows of 2, 3 and 4 duties on a few of
    verify's vectors (the default of 3 failed pecgen build). pecgen new tries windows from 2 up
    on verify's own vectors and writes the smallest that misses none: pecgen verify, on the C,
    then passes its decision check. At 3.3 V pecgen new now writes controller.model_diode, and
    with the diode in the model a window of 2 holds on the same design."""
    import yaml

    from codegen.design.new import size_window
    out = tmp_path / "b200.yaml"
    assert main(["new", "--vin", "3.3V", "--vout", "13.2V", "--power", "200W", "--fsw", "100kHz", "--pwm-periods", "1",
                 "-o", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    K = json.loads(cap.out)["solver_window"]
    assert "model_diode: true" in out.read_text() and K == 2 and load_spec(out).controller.solver_window == K
    tried = [ln for ln in cap.err.splitlines() if ln.startswith("  solver_window ")]
    assert len(tried) == 1 and "taken" in tried[0]
    # the paper's model on the same design: the search goes past 2, 3 and 4
    data = yaml.safe_load(out.read_text())
    data["controller"]["model_diode"] = False
    w = size_window(data, "b200")
    assert w.K is not None and w.K > 3 and len(w.tried) == w.K - 2
    assert all(f"a window of {k} missed" in line for k, line in zip(range(2, w.K), w.tried))
    data["controller"]["solver_window"] = w.K
    paper = tmp_path / "paper.yaml"
    paper.write_text(yaml.safe_dump(data))
    for spec_path in (out, paper):
        assert main(["verify", str(spec_path), "--json"]) == 0
        res = json.loads(capsys.readouterr().out)
        assert res["passed"] and res["vs_enumeration"]["mismatch"] == 0 and res["vectors"] == 100_000


@pytest.mark.parametrize("vin, vout, fsw, field, words", [
    ("12V", "13V", "50kHz", "--vout", "within the envelope's input range"),     # V_in + 20 % reaches V_o
    ("3.3V", "400V", "50kHz", "--vout", "needs a duty of 0.993"),               # beyond one boost stage
    ("5V", "12V", "1kHz", "--fsw", "16-bit TBPRD"),                              # the ePWM's period register
    ("12V", "24V", "10MHz", "--fsw", "switching periods per decision"),         # 200 periods; the time base counts 64
    ("1V", "1.3V", "600kHz", "--power", "below the 10 nH"),                      # 10 kA: L rounded to 0 uH
])
def test_pecgen_new_refuses_what_it_cannot_design(vin, vout, fsw, field, words, tmp_path, capsys):
    out = tmp_path / "x.yaml"
    power = "10kW" if field == "--power" else "10W"
    assert main(["new", "--vin", vin, "--vout", vout, "--power", power, "--fsw", fsw, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"pecgen: error: {field}: ") and words in err[0] and "fix: " in err[0]
    assert not out.exists()


def test_an_input_at_or_above_the_output_is_a_spec_error(tmp_path, capsys):
    """A boost cannot regulate V_in >= V_o; a derived duty set took the square root of a
    negative number there (a traceback)."""
    data = _without("controller__duty_set")
    data["controller"]["M"] = 10
    data["envelope"]["V_in"] = ["9 V", "25 V"]
    with pytest.raises(Exception, match="envelope.V_in"):
        parse_spec(data, spec_dir=str(SPEC.parent))


def test_check_warns_when_the_audit_does_not_fit(capsys):
    """'The cycle budget is respected': check runs the audit on a design that can work."""
    assert main(["check", str(SPEC), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    w = [f for f in out["design_rules"] if f["level"] == "warning" and "the audit puts" in f["reason"]]
    assert w and "_isr" in w[0]["reason"] and "pecgen audit" in w[0]["fix"]


def test_a_short_that_no_controller_can_limit_is_named_with_its_current():
    """A resistive scenario load below what the diode path allows: with the switch off the
    input still drives (V_in - V_F)/(R_L + R_D + R) through the inductor. `check` warns on the
    scenario, with the current (the shipped short's 128 A is what sim/ measures: 128.7 A), and
    the scenario's acceptance failure points there."""
    from sim.metrics import acceptance
    spec = load_spec(SPEC)
    f = [x for x in rules.check(spec) if x.field == "scenarios.fault_output_short"]
    assert len(f) == 1 and f[0].level == "warning" and "= 128 A" in f[0].reason and "input fuse" in f[0].fix
    assert [x.field for x in rules.check(spec) if x.field.startswith("scenarios.")] == ["scenarios.fault_output_short"]
    # 5 ohm: 2.3 A with the switch off; the controller's to hold, no warning
    mild = _spec(scenarios__fault_output_short__steps=[["1 ms", "5 ohm"], ["3 ms", "100 ohm"]])
    assert "scenarios.fault_output_short" not in _fields(mild, "warning")
    m = {"settled": True, "settling_band_v": 0.024, "steady_state_error_v": 0.0, "avg_pp_v": 0.0,
         "within_ratings": False, "i_L_peak_a": 128.7, "v_o_peak_v": 24.1, "v_C_peak_v": 24.1}
    assert "no gate pattern limits it" in acceptance(spec, "fault_output_short", m)[0]
    assert "no gate pattern" not in acceptance(mild, "fault_output_short", m)[0]


def test_a_design_whose_monitor_can_never_read_a_period_is_warned():
    """The health monitor's four samples need a conversion (290 ns for the shipped front ends)
    in each half of the period: at 1 MHz no duty allows that, so `check` warns on health."""
    assert "health" not in _fields(load_spec(SPEC), "warning")
    fast = _spec(sampling__f_s="1 MHz")
    f = [x for x in rules.check(fast) if x.field == "health"]
    assert len(f) == 1 and f[0].level == "warning" and "290 ns" in f[0].reason and "1000 ns" in f[0].reason


def test_check_lists_the_warnings_and_exits_0(capsys):
    """The two warnings above as `pecgen check` prints them: one line each, naming the field and
    the fix, and exit 0 (a warning does not stop the commands)."""
    assert main(["check", str(SPEC)]) == 0
    lines = [x.strip() for x in capsys.readouterr().out.splitlines() if x.strip().startswith("warning:")]
    short = [x for x in lines if x.startswith("warning: scenarios.fault_output_short:")]
    assert len(short) == 1 and "= 128 A" in short[0] and "fix: put an input fuse" in short[0]
    assert not [x for x in lines if x.startswith("warning: health:")]


def test_the_audit_names_the_rate_field_of_a_slow_task_over_budget_and_an_overloaded_cpu2():
    """pinn.identifier.every: 1 (the shipped 4 read every on-first period): the read of a
    period, 469 cycles, no longer fits its one period, and CPU2 carries more than 100 %. Each
    finding names the field to raise, by how much, and the rate fields of CPU2's tasks."""
    from codegen.pipeline import compile_spec
    from codegen.timing.audit import audit
    comp = compile_spec(_spec(pinn__identifier__every=1))
    a = audit(comp, "c28x")
    found = rules.audit_findings(a)
    read = a["functions"]["pmlkboostevm_ident_observe"]
    over = [f for f in found if f.field == "pinn.identifier.every"]
    assert not read["fits"] and len(over) == 1, found
    assert "ident_observe" in over[0].reason
    assert f"{read['cycles'] / read['budget_cycles']:.2f}x or more" in over[0].fix and "gets 1 period and needs 2" in over[0].fix
    load = [f for f in found if f.field == "target" and "CPU2 carries" in f.reason]
    assert len(load) == 1 and a["cpu_load_fraction"]["CPU2"] > 1.0
    for field in ("pinn.identifier.every", "health.every", "pinn.update_every"):
        assert field in load[0].fix
    shipped = rules.audit_findings(audit(compile_spec(_spec()), "c28x"))
    assert not [f for f in shipped if f.field != "sampling.f_s"]      # only the ISR's line


def test_a_design_without_an_esr_has_no_health_monitor():
    """The monitor flags ESR/ESR_0, so converter.R_C = 0 (or left out) leaves it no ESR_0: with a
    health: section that is an error on R_C; without one the monitor is left out, with a
    warning, and the step still compiles (it was a ZeroDivisionError)."""
    from codegen.pipeline import compile_spec
    with pytest.raises(SpecError, match="converter.R_C"):
        _spec(converter__R_C=None)
    s = _spec(converter__R_C=None, health=None, pinn__enabled=False)
    assert "converter.R_C" in _fields(s, "warning")
    comp = compile_spec(s)
    assert comp.health is None and not any("health" in name for name in comp.files)
    assert rules.errors(rules.check(_spec(converter__R_C="5 mohm", health=None))) == []


def test_a_spec_without_scenarios_is_warned_that_build_cannot_pass():
    f = next(x for x in rules.check(_spec(scenarios={})) if x.field == "scenarios")
    assert f.level == "warning" and "verdict is FAIL" in f.reason
    assert "scenarios" not in _fields(load_spec(SPEC), "warning")


# --- issue 42: what a new user met ------------------------------------------------------------
def _field_findings(spec, field):
    return [f for f in rules.check(spec) if f.field == field]


def test_an_inductance_far_from_the_sizing_rule_is_named_with_its_factor():
    """`L: 10 mH` on the shipped spec (1000x the design's 10 uH) passed without a word."""
    assert _field_findings(load_spec(ROOT / "spec" / "pmlkboostevm.yaml"), "converter.L") == []
    (f,) = _field_findings(edited_spec(converter__L="10 mH"), "converter.L")
    assert f.level == "warning" and "10 mH is 144x the 69.4 uH that the design rule gives" in f.reason
    # 347x below, a unit slip? (without the saturation scenario, whose L must match converter.L's order)
    (f,) = _field_findings(edited_spec(converter__L="0.2 uH", scenarios=None), "converter.L")
    assert "did you mean 200 uH?" in f.fix


def test_a_capacitance_far_from_the_sizing_rule_is_named_too():
    (f,) = _field_findings(edited_spec(converter__C="1 uF"), "converter.C")
    assert f.level == "warning" and "x the" in f.reason and "uF that the design rule gives" in f.reason


def test_duties_that_share_a_compare_value_are_named():
    """M = 1,000 on the shipped spec's 167-tick period: the PWM tells 103 of them apart."""
    assert _field_findings(load_spec(ROOT / "spec" / "pmlkboostevm.yaml"), "controller.duty_set") == []
    spec = edited_spec(controller__duty_set=None, controller__M=1000)
    (f,) = [x for x in _field_findings(spec, "controller.duty_set") if "CMPA" in x.reason]
    assert "1,000 duties fall on 103 distinct CMPA values of the 167-tick period" in f.reason
    assert "at most 103 duties" in f.fix


def test_a_step_with_no_time_left_says_so_instead_of_a_negative_budget():
    from pecgen.report import _over_budget
    aud = {"functions": {"x_isr": {"cycles": 4376, "budget_cycles": 275, "overhead_cycles": 297},
                         "x_step": {"cycles": 4079, "budget_cycles": -22}}, "isr_budget_cycles": 275}
    text = _over_budget(aud)
    assert "x_isr 4,376 / 275 cycles" in text and "-22" not in text
    assert "x_step 4,079 cycles: the ISR's own 297 cycles leave no time for it in its 275" in text
