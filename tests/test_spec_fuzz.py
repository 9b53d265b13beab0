"""Every field of the shipped spec, replaced in turn by a value of the wrong kind, gives a
one-line SpecError, never a traceback (codegen/spec_fuzz.py). A fuzz of `pecgen check` found
five: converter.R_C = 0, target.name as a list or a mapping, plant_scale factors that are not
numbers. This runs the loader and the design rules on every mutation;
bench/bench_spec_fuzz.py runs the whole of `pecgen check`, the step's compile included."""
import yaml

from codegen import rules, spec_fuzz
from codegen.spec import parse_spec

from .conftest import SPEC

BASE = yaml.safe_load(SPEC.read_text())


def test_the_fuzz_reaches_every_section_and_every_field():
    paths = list(spec_fuzz.leaves(BASE))
    assert {p[0] for p in paths} == set(BASE) and len(paths) > 250
    assert ("converter", "R_C") in paths and ("controller", "duty_set", 3) in paths


def test_no_field_of_the_wrong_kind_gives_a_traceback():
    tried, findings = spec_fuzz.fuzz(BASE, lambda d: rules.check(parse_spec(d, spec_dir=str(SPEC.parent))))
    assert tried > 3000
    assert not findings, "\n".join(findings[:20])
