"""Bad specs fail with one line naming the field and the fix; nothing is written."""
import copy

import pytest
import yaml

from pecgen.cli import main
from codegen.spec import load_spec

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
    "unknown_model": (_mutate("controller.model", "mpc"), "controller.model", "use one of"),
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
