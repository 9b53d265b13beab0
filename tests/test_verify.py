"""Equivalence on every CI run: C vs emulator bit for bit, C vs float within proven bounds."""
import pytest

from codegen.check.verify import verify

N = 100_000


@pytest.fixture(scope="module")
def result(comp):
    return verify(comp, n=N, seed=2026)


def test_c_equals_emulator_bit_for_bit(result):
    assert result["vectors"] == N
    assert result["mismatch_vs_emulator"] == 0, result["mismatch_vs_emulator_by_field"]


def test_c_decision_equals_float_except_proven_near_ties(result):
    assert result["mismatch_vs_float"] == 0
    assert result["near_ties_vs_float"] < 0.001 * N


def test_no_value_leaves_its_proven_error_bound(result):
    assert result["bound_violations"] == 0
    assert result["max_abs_error"]["i_L_pred"] <= result["error_bound_static"]["i_L_pred"]
    assert result["max_abs_error"]["v_C_pred"] <= result["error_bound_static"]["v_C_pred"]
