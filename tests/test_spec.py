"""Bad specs fail with one line naming the field and the fix; nothing is written."""
import copy

import pytest
import yaml

from codegen.spec.parse import load_spec, parse_spec
from pecgen.cli import main

from .conftest import SPEC

BASE = yaml.safe_load(SPEC.read_text())


def _run_generate(tmp_path, data, capsys):
    spec_path = tmp_path / "bad.yaml"
    spec_path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    rc = main(["generate", str(spec_path), "-o", str(out)])
    err = capsys.readouterr().err
    return rc, err, out


def _mutate(path, value):
    data = copy.deepcopy(BASE)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


CASES = {
    "unknown_key_suggests": (_mutate("converter.Lx", "10 uH"), "converter.Lx", "did you mean 'L'"),
    "missing_field": (_mutate("converter.C", KeyError), "converter.C", "missing field"),
    "nonpositive_L": (_mutate("converter.L", "-10 uH"), "converter.L", "must be positive"),
    "nonpositive_C": (_mutate("converter.C", 0), "converter.C", "must be positive"),
    "nonpositive_T_s": ({**_mutate("sampling", {"T_s": "0 s"})}, "sampling.T_s", "must be positive"),
    "not_a_boost": (_mutate("converter.V_o_ref", "10 V"), "converter.V_o_ref", "only steps up"),
    "empty_duty_set": (_mutate("controller.duty_set", []), "controller.duty_set", "empty"),
    "duty_outside": (_mutate("controller.duty_set", [0.2, 1.3]), "controller.duty_set[1]", "outside [0, 1]"),
    "envelope_excludes_nominal": (_mutate("envelope.V_in", ["13 V", "15 V"]), "envelope.V_in", "excludes the nominal"),
    "unit_mistake": (_mutate("converter.L", "10 uF"), "converter.L", "henries"),
    "unknown_unit": (_mutate("converter.L", "10 furlongs"), "converter.L", "unknown unit"),
    "infinite_L": (_mutate("converter.L", "1e400 uH"), "converter.L", "not a finite number"),
    "scenario_forever": (_mutate("scenarios.steady_12ohm.duration", "1e12 s"), "scenarios.steady_12ohm.duration",
                         "longer than the 10 s"),
    "pinn_samples_a_typo": (_mutate("pinn.samples", 1e12), "pinn.samples", "more than the 10,000,000"),
    "nan_C": (_mutate("converter.C", float("nan")), "converter.C", "not a finite number"),
    "unknown_model": (_mutate("controller.model", "mpc"), "controller.model", "use one of"),
    # top level, sampling, controller, target
    "top_level_not_mapping": ([1, 2], "spec", "must be a mapping"),
    "name_not_identifier": (_mutate("name", "1boost"), "name", "not a valid C identifier"),
    "both_f_s_and_T_s": (_mutate("sampling", {"f_s": "600 kHz", "T_s": "1 us"}), "sampling", "exactly one"),
    "M_with_duty_set": (_mutate("controller.M", 12), "controller.M", "not both"),     # duty_set omitted: derived
    "repeated_duty": (_mutate("controller.duty_set", [0.2, 0.2]), "controller.duty_set", "repeated"),
    "negative_weight": (_mutate("controller.weights.w_v", -1), "controller.weights.w_v", "must not be negative"),
    "beta_outside": (_mutate("controller.load_estimator.beta", 2), "controller.load_estimator.beta", "outside (0, 1]"),
    "estimator_current": (_mutate("controller.load_estimator.current", "x"), "controller.load_estimator.current",
                          "unknown value"),
    "current_term": (_mutate("controller.current_term", "peak"), "controller.current_term", "unknown value"),
    "d_min_above_d_max": (_mutate("controller.d_min", 0.95), "controller.d_min", "d_min <= d_max"),
    "i_ref_max_beyond_envelope": (_mutate("controller.voltage_loop.i_ref_max", "100 A"),
                                  "controller.voltage_loop.i_ref_max", "exceeds the envelope"),
    "section_not_mapping": (_mutate("controller.weights", 3), "controller.weights", "expected a mapping"),
    "flag_not_bool": (_mutate("controller.delay_compensation", "yes"), "controller.delay_compensation",
                      "expected true or false"),
    "patterns_as_a_list": (_mutate("controller.patterns", [1]), "controller.patterns", "unknown value"),
    "observer_gain_outside": (_mutate("controller.observer_gain", 2), "controller.observer_gain", "outside (0, 1]"),
    "envelope_missing_field": (_mutate("envelope.i_L", KeyError), "envelope.i_L", "missing field"),
    "envelope_low_above_high": (_mutate("envelope.i_L", ["16 A", "-2 A"]), "envelope.i_L", "not below high"),
    "envelope_load_nonpositive": (_mutate("envelope.R_load", ["-1 ohm", "1000 ohm"]), "envelope.R_load",
                                  "must be positive"),
    "unknown_target": (_mutate("target.name", "arm"), "target.name", "unknown target"),
    "target_name_a_list": (_mutate("target.name", ["c28x"]), "target.name", "unknown target"),
    "zero_clock": (_mutate("target.clock", "0 Hz"), "target.clock", "must be positive"),
    # plant
    "unknown_rectifier": (_mutate("plant.rectifier", "bridge"), "plant.rectifier", "unknown rectifier"),
    "adc_bits": (_mutate("plant.adc.bits", 40), "plant.adc.bits", "plausible ADC"),
    "adc_noise": (_mutate("plant.adc.noise_lsb", -1), "plant.adc.noise_lsb", "must not be negative"),
    "adc_range": (_mutate("plant.adc.v_C_range", ["0 V", "60 V"]), "plant.adc.v_C_range", "sensors section sets"),
    "sensor_pin": (_mutate("sensors.v_in.pin", "B3"), "sensors.v_in.pin", "shares ADC B with v_C"),
    "sensor_offset": (_mutate("sensors.v_C.offset", "4 V"), "sensors.v_C.offset", "outside the ADC"),
    "negative_R_on": (_mutate("plant.R_on", "-1 mohm"), "plant.R_on", "must not be negative"),
    "saturation_shape": (_mutate("plant.L_saturation", [["0 A", "10 uH"]]), "plant.L_saturation",
                         "at least two [current, inductance] pairs"),
    "saturation_order": (_mutate("plant.L_saturation", [["8 A", "9 uH"], ["4 A", "8 uH"]]), "plant.L_saturation",
                         "must start at 0 A or above and increase"),
    "saturation_unitless": (_mutate("plant.L_saturation", [["0 A", 10], ["16 A", 6]]), "plant.L_saturation",
                            "not of the order of converter.L"),
    "saturation_rising": (_mutate("plant.L_saturation", [["0 A", "6 uH"], ["16 A", "10 uH"]]),
                          "plant.L_saturation", "L rises with the current"),
    "health_C_min": (_mutate("health.C_min", 80), "health.C_min", "not a fraction of the nominal C"),
    "health_ESR_max": (_mutate("health.ESR_max", 0.5), "health.ESR_max", "not above the nominal ESR"),
    "health_window": (_mutate("health.window_periods", 10.5), "health.window_periods", "not a window"),
    "health_every": (_mutate("health.every", 0), "health.every", "not a decimation"),
    "scenario_ramp_key": (_mutate("scenarios.steady_12ohm.plant_ramp", {"Q": [["1 ms", 1]]}),
                          "scenarios.steady_12ohm.plant_ramp", "bad plant_ramp"),
    "scenario_ramp_and_scale": (_mutate("scenarios.drift_l80_c70.plant_ramp", {"C": [["1 ms", 1], ["2 ms", 0.7]]}),
                                "scenarios.drift_l80_c70.plant_ramp.C", "both in plant_scale and in plant_ramp"),
    "scenario_ramp_order": (_mutate("scenarios.steady_12ohm.plant_ramp", {"C": [["2 ms", 1], ["1 ms", 0.7]]}),
                            "scenarios.steady_12ohm.plant_ramp.C", "the times must increase"),
    "scenario_ramp_factor": (_mutate("scenarios.steady_12ohm.plant_ramp", {"C": [["1 ms", 0]]}),
                             "scenarios.steady_12ohm.plant_ramp.C", "is not a drift factor"),
    "scenario_scale_factor": (_mutate("scenarios.drift_l80_c70.plant_scale", {"L": 0.8, "C": -1}),
                              "scenarios.drift_l80_c70.plant_scale.C", "is not a drift factor"),
    "scenario_scale_not_a_number": (_mutate("scenarios.drift_l80_c70.plant_scale", {"L": "5 kV"}),
                                    "scenarios.drift_l80_c70.plant_scale.L", "this field is a plain number"),
    "scenario_scale_a_list": (_mutate("scenarios.drift_l80_c70.plant_scale", {"L": [1, 2]}),
                              "scenarios.drift_l80_c70.plant_scale.L", "expected a plain number"),
    "scenario_saturation": (_mutate("scenarios.steady_12ohm.L_saturation", "soft"),
                            "scenarios.steady_12ohm.L_saturation", "list of at least two"),
    # pinn
    "pinn_hidden": (_mutate("pinn.hidden", [0]), "pinn.hidden", "list of layer widths"),
    "pinn_samples": (_mutate("pinn.samples", 5), "pinn.samples", "whole number >= 10"),
    "pinn_update_every": (_mutate("pinn.update_every", 2.5), "pinn.update_every", "whole number"),
    "pinn_learning_rate": (_mutate("pinn.learning_rate", 0), "pinn.learning_rate", "must be positive"),
    "pinn_loss_weight": (_mutate("pinn.w_f", -1), "pinn.w_f", "must not be negative"),
    "pinn_cc_fraction": (_mutate("pinn.cc_fraction", 2), "pinn.cc_fraction", "must lie in [0, 1]"),
    "pinn_drift_factor": (_mutate("pinn.L_range", [0, 1.2]), "pinn.L_range", "drift factors must be positive"),
    "pinn_enabled": (_mutate("pinn.enabled", "on"), "pinn.enabled", "expected true or false"),
    # baseline PI, metrics
    "pi_phase_margin": (_mutate("baseline_pi.phase_margin", "95 deg"), "baseline_pi.phase_margin", "outside [10, 90)"),
    "settling_band": (_mutate("metrics.settling_band_pct", 60), "metrics.settling_band_pct", "not a usable band"),
    # scenarios
    "scenarios_not_mapping": (_mutate("scenarios", [1]), "scenarios", "mapping of scenario names"),
    "scenario_not_mapping": (_mutate("scenarios.steady_12ohm", 3), "scenarios.steady_12ohm", "expected a mapping"),
    "scenario_unknown_key": (_mutate("scenarios.steady_12ohm.lod", "cr"), "scenarios.steady_12ohm.lod", "unknown key"),
    "scenario_load_kind": (_mutate("scenarios.steady_12ohm.load", "cp"), "scenarios.steady_12ohm.load", "unknown load"),
    "scenario_value_missing": (_mutate("scenarios.steady_12ohm.value", KeyError), "scenarios.steady_12ohm.value",
                               "missing field"),
    "scenario_negative_ohms": (_mutate("scenarios.steady_12ohm.value", "-5 ohm"), "scenarios.steady_12ohm.value",
                               "resistive load must be positive"),
    "scenario_negative_amps": (_mutate("scenarios.step_cc_1a_to_0a2.value", "-1 A"),
                               "scenarios.step_cc_1a_to_0a2.value", "must not be negative"),
    "scenario_start": (_mutate("scenarios.steady_12ohm.start", "hot"), "scenarios.steady_12ohm.start",
                       "unknown start"),
    "scenario_plant_scale": (_mutate("scenarios.steady_12ohm.plant_scale", {"Q": 2}),
                             "scenarios.steady_12ohm.plant_scale", "bad plant_scale"),
    "scenario_step_late": (_mutate("scenarios.step_cc_1a_to_0a2.steps", [["9 ms", "0.2 A"]]),
                           "scenarios.step_cc_1a_to_0a2.steps", "beyond the scenario's duration"),
    "scenario_steps_order": (_mutate("scenarios.step_cc_1a_to_0a2.steps", [["2 ms", "0.2 A"], ["1 ms", "1 A"]]),
                             "scenarios.step_cc_1a_to_0a2.steps", "must increase"),
    "scenario_steps_shape": (_mutate("scenarios.step_cc_1a_to_0a2.steps", ["1 ms"]),
                             "scenarios.step_cc_1a_to_0a2.steps", "list of [time, value] pairs"),
    "scenario_duration": (_mutate("scenarios.steady_12ohm.duration", "0 s"), "scenarios.steady_12ohm.duration",
                          "must be positive"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_spec_one_line_error_and_nothing_written(case, tmp_path, capsys):
    data, field, phrase = CASES[case]
    rc, err, out = _run_generate(tmp_path, data, capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert field in lines[0] and phrase in lines[0], lines[0]
    assert "fix:" in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_shipped_spec_loads_with_units(spec):
    assert spec.converter.L == 10e-6 and spec.converter.C == 1030e-6
    assert abs(spec.T_s - 1 / 600e3) < 1e-18
    assert len(spec.controller.duty_set) == 10


def test_envelope_derived_when_absent(tmp_path):
    data = copy.deepcopy(BASE)
    del data["envelope"]
    p = tmp_path / "noenv.yaml"
    p.write_text(yaml.safe_dump(data))
    s = load_spec(p)
    assert s.envelope.derived
    lo, hi = s.envelope.V_in
    assert lo < s.converter.V_in < hi
    assert s.envelope.v_C[1] >= s.converter.V_o_ref
    # a user who changes L gets a matching envelope without rewriting it
    data["converter"]["L"] = "4.7 uH"
    p.write_text(yaml.safe_dump(data))
    s2 = load_spec(p)
    assert s2.envelope.i_L[1] > s.envelope.i_L[1]


def test_missing_file_is_one_line(capsys):
    assert main(["check", "no/such/spec.yaml"]) == 2
    assert "not found" in capsys.readouterr().err


def test_bad_yaml_is_one_line(tmp_path, capsys):
    p = tmp_path / "x.yaml"
    p.write_text("converter: [1, 2\n")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "YAML" in err[0]


def test_a_binary_file_given_as_the_spec_is_one_line(capsys):
    """The model beside the spec, given by mistake: not 'fix the indentation or quoting'."""
    assert main(["check", str(SPEC.parent / "pmlkboostevm.pinn.onnx")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a text file" in err[0] and "give the path of a spec YAML" in err[0]


def test_scenario_loads_per_unit_of_the_rated_load():
    """Issue 10, item 2: `0.5 pu` is half the rated power (R = R_load / 0.5, I = 0.5 V_o / R_load)."""
    data = yaml.safe_load(SPEC.read_text())
    data["scenarios"] = {"half": {"load": "cr", "value": "0.5 pu", "steps": [["1 ms", "2 pu"]], "duration": "2 ms"},
                         "cc": {"load": "cc", "value": "0.25 pu", "duration": "2 ms"}}
    s = parse_spec(data, spec_dir=str(SPEC.parent))
    c = s.converter
    assert s.scenario("half").value == pytest.approx(c.R_load / 0.5)
    assert s.scenario("half").steps[0][1] == pytest.approx(c.R_load / 2)
    assert s.scenario("cc").value == pytest.approx(0.25 * c.V_o_ref / c.R_load)


def test_plant_ramp_interpolates_and_holds_at_its_ends(spec):
    sc = spec.scenario("capacitor_ageing")
    assert sc.scale_at(-1.0) == {"C": 1.0, "R_C": 1.0} == sc.scale_at(2e-3)
    assert sc.scale_at(12e-3) == pytest.approx({"C": 0.85, "R_C": 1.75})
    assert sc.scale_at(1.0) == pytest.approx({"C": 0.7, "R_C": 2.5})
