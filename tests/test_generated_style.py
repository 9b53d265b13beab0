"""The generated C as a C2000 reviewer reads it: stable names from the model's bindings,
real values beside every constant, equation-headed blocks, no copies under a second name,
truthful headers with extern "C" guards, and only the runtime helpers that are called."""
import copy
import dataclasses
import difflib
import re

import pytest
import yaml

from codegen.emit import printer as emit
from codegen.pipeline import compile_spec
from codegen.spec.parse import parse_spec

from .conftest import SPEC

BASE = yaml.safe_load(SPEC.read_text())
STATEMENT = re.compile(r"const int32_t (\w+) = (.*?);   /\* (.*) \*/$")


def _compile(data, unroll=None):
    spec = parse_spec(data, spec_dir=str(SPEC.parent))
    if unroll is not None:
        spec = dataclasses.replace(spec, target=dataclasses.replace(spec.target, unroll=unroll))
    return compile_spec(spec)


def _statements(text):
    return [m.groups() for m in map(STATEMENT.search, text.splitlines()) if m]


def test_no_name_comes_from_a_node_index(comp):
    for fname in ("pmlkboostevm.c", "pmlkboostevm_pinn.c", "pmlkboostevm_identifier.c"):
        names = [s[0] for s in _statements(comp.files[fname])]
        assert names
        assert not [n for n in names if re.fullmatch(r"t\d+|\w+_\d{3,}", n)], fname


@pytest.mark.parametrize("solver", ["enumerate", "structured"])
def test_one_weight_changed_gives_a_small_diff(solver):
    """lambda_d 0.02 -> 0.025 changes no name, and only the statements of the cost J (its
    constant, and the Q formats range analysis derives from it) and, structured, of the
    locator's slope of J (its polynomial coefficients loc<k>_u<u>_d<n> and their Horner
    evaluations dJ_u<u>_<level>): nothing else moves."""
    base = copy.deepcopy(BASE)
    base["controller"]["solver"] = solver
    data = copy.deepcopy(base)
    data["controller"]["weights"]["lambda_d"] = 0.025
    old, new = (_compile(d).files["pmlkboostevm.c"].splitlines() for d in (base, data))
    changed = [ln for ln in difflib.unified_diff(old, new, lineterm="", n=0)
               if ln.startswith(("+", "-")) and not ln.startswith(("+++", "---"))]
    assert len(old) == len(new)
    assert 0 < len(changed) <= (0.1 if solver == "enumerate" else 0.2) * len(old), len(changed)
    # (a line whose code is the same may change its comment: a constant the new weight now
    # equals, e.g. 2 lambda_d = 0.05 = d_hold, loses its name, cse having merged the two)
    code = {ln[0] + ln[1:].split("/*")[0] for ln in changed}
    changed_code = [ln for ln in changed if ("-" if ln[0] == "+" else "+") + ln[1:].split("/*")[0] not in code]
    names = {re.sub(r"_t\d+$", "", m.group(1)) for ln in changed_code
             for m in [re.search(r"const int32_t (\w+) =", ln)] if m}
    assert all(re.fullmatch(r"J_u[01]|dJ_u[01]_\d+|loc\d+_u[01]_d\d", n) for n in names), names
    assert [s[0] for s in _statements("\n".join(old))] == [s[0] for s in _statements("\n".join(new))]
    for ln in changed_code:
        m = STATEMENT.search(ln)
        arm = re.match(r"[+-]\s*(?:int32_t )?((?:J_|dJ_|loc)\w*)(?: = |;)", ln)   # an if's result (codegen.core.branches)
        assert "sha256" in ln or (m and m.group(1).startswith(("J_", "dJ_", "loc"))) or arm, ln


def test_every_constant_carries_its_real_value(comp):
    for name, rhs, note in _statements(comp.files["pmlkboostevm.c"]):
        literals = re.findall(r"INT32_C\((-?\d+)\)", rhs)
        if rhs.startswith("pec_sat("):
            literals = literals[:-2]           # the saturation bounds: the interval says them
        for _ in literals:
            assert re.search(r"(= )?-?\d[\d.e+-]*", note.split("IQ", 1)[1]), (name, rhs, note)
    assert "1 - beta = 0.998" in comp.files["pmlkboostevm.c"]


def test_blocks_are_headed_by_the_binding_and_its_equation(comp):
    c = comp.files["pmlkboostevm.c"]
    for binding, eq in (("G_k", "Eq. 24"), ("G_f", "Eq. 25"), ("d_ss", "Eq. 26"), ("J_u1", "Eq. 27")):
        assert re.search(rf"/\* {binding}: .*\({re.escape(eq)}", c), binding


def test_no_copy_statements_and_no_shifted_literals(comp):
    for fname, text in comp.files.items():
        if fname.endswith(".c"):
            copies = [s for s in _statements(text) if re.fullmatch(r"[A-Za-z_]\w*|(s|p|in)->\w+", s[1])]
            assert not copies, (fname, copies[:3])
            assert "pec_shl(INT32_C(" not in text, fname


def test_runtime_helpers_are_emitted_only_when_used(comp):
    iq = comp.files["pecgen_iq.h"]
    defined = set(re.findall(r"static inline int32_t (pec_\w+)\(", iq)) | set(re.findall(r"#define (pec_\w+)\(", iq))
    sources = "\n".join(t for n, t in comp.files.items() if n.endswith(".c")) + iq
    for helper in defined:
        calls = len(re.findall(rf"\b{helper}\(", sources)) - len(re.findall(rf"(int32_t|define) {helper}\(", iq))
        assert calls > 0, f"{helper} is emitted but never called"
    assert "pec_rmpy" not in iq and "pec_rsmpy" not in iq
    assert set(emit.used_helpers([sources])) <= set(emit.RUNTIME_HELPERS)


def test_headers_have_extern_c_guards_and_includes_at_the_top(comp):
    for fname, text in comp.files.items():
        if fname.endswith(".h") and fname != "pecgen_tanh.h":
            assert 'extern "C" {' in text, fname
        lines = text.splitlines()
        first_decl = next((k for k, ln in enumerate(lines) if ln.startswith(("typedef", "void", "extern const",
                                                                                "static"))), len(lines))
        assert not [ln for ln in lines[first_decl:] if ln.startswith("#include")], fname


def test_headers_tell_the_truth_about_loops(spec):
    enumerating = copy.deepcopy(BASE)
    enumerating["controller"]["solver"] = "enumerate"
    for unroll in (True, False):
        files = _compile(enumerating, unroll=unroll).files
        h, c = files["pmlkboostevm.h"], files["pmlkboostevm.c"]
        loops = len(re.findall(r"for \(j = 0; j < PMLKBOOSTEVM_M; \+\+j\)", c))
        if unroll:
            assert loops == 0 and "unrolled: straight-line code, no loops" in h
        else:
            assert loops == 2 and "run in two loops of M = 10 iterations" in h
    # structured (the shipped default): one bounded loop per u over the located window, of the
    # spec's solver_window duties (the shipped spec's 2)
    files = _compile(BASE).files
    h, c = files["pmlkboostevm.h"], files["pmlkboostevm.c"]
    K = BASE["controller"]["solver_window"]
    assert K == 2
    assert len(re.findall(rf"for \(j = j_lo; j < \(j_lo \+ {K}\); \+\+j\)", c)) == 2
    assert f"a loop evaluates the {K} duties around it" in h
