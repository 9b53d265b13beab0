"""Every field of the shipped spec, replaced in turn by a value of the wrong kind, gives a
one-line SpecError, never a traceback (codegen/check/spec_fuzz.py). A fuzz of `pecgen check` found
five: converter.R_C = 0, target.name as a list or a mapping, plant_scale factors that are not
numbers. This runs the loader and the design rules on every mutation;
bench/bench_spec_fuzz.py runs the whole of `pecgen check`, the step's compile included."""
import pytest
import yaml

from codegen.check import spec_fuzz
from codegen.design import rules
from codegen.spec.parse import parse_spec

from .conftest import SPEC

BASE = yaml.safe_load(SPEC.read_text())


def test_the_fuzz_reaches_every_section_and_every_field():
    paths = list(spec_fuzz.leaves(BASE))
    assert {p[0] for p in paths} == set(BASE) and len(paths) > 250
    assert ("converter", "R_C") in paths and ("controller", "duty_set", 3) in paths


@pytest.mark.parametrize("path", [SPEC, *sorted((SPEC.parent / "examples").glob("*.yaml"))], ids=lambda p: p.stem)
def test_no_field_of_the_wrong_kind_gives_a_traceback(path):
    """The shipped spec (3,541 mutations) and the examples pecgen new wrote (896 each: their
    other sections, on-first patterns, the rate split, per-unit loads)."""
    tried, findings = spec_fuzz.fuzz(yaml.safe_load(path.read_text()),
                                     lambda d: rules.check(parse_spec(d, spec_dir=str(path.parent))))
    assert tried > 800
    assert not findings, "\n".join(findings[:20])
