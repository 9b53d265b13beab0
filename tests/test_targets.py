"""The target registry (codegen/targets): one folder per target, asked by the spec parser,
the audit and the firmware, listed by `pecgen targets`; the TEMPLATE says what a new one provides."""
import ast
import dataclasses
import json

import pytest
import yaml

from codegen import targets
from codegen.errors import SpecError
from codegen.targets import backends
from codegen.targets.target import Target
from codegen.timing.audit import load_target

from .conftest import ROOT, edited_spec


def test_the_registry_holds_each_target_folder_but_the_template():
    folders = {p.name for p in (ROOT / "codegen" / "targets").iterdir() if (p / "__init__.py").exists()}
    assert folders - {"TEMPLATE"} == set(targets.names())
    for name, t in targets.REGISTRY.items():
        assert t.name == name and t.cost_model.name == name and t.cost_model.chip


def test_the_template_names_every_field_of_a_target():
    tree = ast.parse((ROOT / "codegen" / "targets" / "TEMPLATE" / "__init__.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Target")
    assert {k.arg for k in call.keywords} == {f.name for f in dataclasses.fields(Target)}


def test_the_template_cost_model_prices_every_class_the_c28x_prices():
    from codegen.targets.TEMPLATE import TARGET
    tpl = TARGET.cost_model
    assert set(load_target("c28x").ops) <= set(tpl.ops)
    assert set(load_target("c28x").placement) <= set(tpl.placement)
    raw = yaml.safe_load((ROOT / "codegen" / "targets" / "TEMPLATE" / "cost.yaml").read_text())
    assert {"target", "chip", "clock_hz", "sources", "ops", "isr", "adc_latency", "placement", "memory"} <= set(raw)


def test_the_spec_takes_its_target_facts_from_the_registry(spec):
    dev = spec.target.device
    assert dev is targets.get(spec.target.name)
    assert spec.target.clock_hz == dev.clock_hz and spec.target.pwm_clock_hz == dev.pwm_clock_hz


def test_a_validation_target_is_not_a_specs(spec):
    with pytest.raises(SpecError) as e:
        edited_spec(target__name="avr")
    assert e.value.field == "target.name" and "use one of: c28x" in str(e.value)


def test_the_audit_defaults_to_the_specs_target(comp):
    from codegen.timing.audit import audit
    assert audit(comp) == audit(comp, comp.spec.target.name)


def test_only_targets_with_a_generator_have_firmware():
    assert set(backends.FIRMWARE) == set(targets.names())
    assert backends.firmware_for("c28x") is not None and backends.firmware_for("avr") is None


def test_pecgen_targets_lists_the_registry(capsys):
    from pecgen.cli import main
    assert main(["targets", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == list(targets.names())
    c28x = next(r for r in rows if r["name"] == "c28x")
    assert c28x["deployable"] and c28x["firmware"] and c28x["number_formats"] == ["q"]
    assert main(["targets"]) == 0
    assert "TMS320F28379D" in capsys.readouterr().out
