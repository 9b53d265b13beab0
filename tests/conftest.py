from pathlib import Path

import pytest

import yaml

from codegen.pipeline import compile_spec
from codegen.spec import load_spec, parse_spec

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


@pytest.fixture(scope="session")
def spec():
    return load_spec(SPEC)


@pytest.fixture(scope="session")
def comp(spec):
    return compile_spec(spec)


def edited_spec(**edits):
    """The shipped spec with fields replaced: ``sampling__f_s="400 kHz"`` sets sampling.f_s
    (a missing section on the way is created); a value of None removes the field."""
    data = yaml.safe_load(SPEC.read_text())
    for path, value in edits.items():
        d = data
        keys = path.split("__")
        for k in keys[:-1]:
            d = d.setdefault(k, {})
        if value is None:
            d.pop(keys[-1], None)
        else:
            d[keys[-1]] = value
    return parse_spec(data, spec_dir=str(SPEC.parent))
