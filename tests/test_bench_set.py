"""The benchmarks' ``--set KEY=VALUE`` (bench/common.py): the lever tables of docs/simulation.md
are the shipped spec with a few fields changed, and each must be what the command says."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import yaml

from codegen.spec.parse import parse_spec

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


def _common():
    spec = importlib.util.spec_from_file_location("bench_common", ROOT / "bench" / "common.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_set_changes_nested_fields_reads_yaml_and_removes_with_null():
    apply_sets = _common().apply_sets
    data = apply_sets(yaml.safe_load(SPEC.read_text()),
                      ["sensors.v_C.pin=[B2, D2]", "controller.voltage_loop.fine_band=10 mV", "controller.voltage_loop.fine_crossover=100 Hz",
                       "controller.load_estimator.beta=0.0005", "pinn=null"])
    assert data["sensors"]["v_C"]["pin"] == ["B2", "D2"]
    assert "pinn" not in data
    spec = parse_spec(data, SPEC.stem, SPEC.read_bytes(), str(SPEC.parent))
    assert spec.controller.beta == 0.0005
    assert not spec.pinn.enabled and spec.pinn.identifier is None


def test_set_refuses_a_missing_section_and_a_value_without_a_key():
    apply_sets = _common().apply_sets
    with pytest.raises(SystemExit, match="no section controler"):
        apply_sets(yaml.safe_load(SPEC.read_text()), ["controler.patterns=on_first"])
    with pytest.raises(SystemExit, match="KEY=VALUE"):
        apply_sets({}, ["on_first"])
