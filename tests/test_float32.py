"""The float32 number format (codegen/f32, issue 38): its rules, its C against its emulator bit
for bit, its proven bounds, and the float targets' audit."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from codegen.check import verify as V
from codegen.core.ops import OPS
from codegen.emit.gcc import CFLAGS
from codegen.errors import PecgenError
from codegen.f32 import float32 as F
from codegen.pipeline import compile_spec, number_format
from codegen.spec.parse import load_spec
from codegen.timing.audit import audit

SPEC = "spec/pmlkboostevm.yaml"


def _on(target: str):
    spec = load_spec(SPEC)
    return dataclasses.replace(spec, target=dataclasses.replace(spec.target, name=target))


@pytest.fixture(scope="module", params=["cla", "c28x_fpu"])
def comp(request):
    return compile_spec(_on(request.param))


def test_every_operation_is_lowered_to_float32():
    assert set(OPS) <= set(F.LOWERING)


@pytest.mark.parametrize("v", [0.1, 1.0, -2.5, 618.0, 1e-9, 3.0e38, 0.16666667, 2.0 ** -126])
def test_a_literal_reads_back_as_the_same_float32(v):
    text = F.c_literal(v)
    assert text.endswith("f") and np.float32(float(text[:-1])) == np.float32(v)


def test_denormals_are_flushed_with_their_sign():
    x = np.array([1e-39, -1e-39, 2.0 ** -126, 0.0], dtype=np.float32)
    out = F.flush(x)
    assert out[0] == 0 and not np.signbit(out[0]) and out[1] == 0 and np.signbit(out[1])
    assert out[2] == np.float32(2.0 ** -126)


def test_the_cla_division_meets_its_proven_bound():
    """MEINVF32's model and two Newton steps, on a million divisors over 40 octaves: within
    the relative bound the range analysis carries (newton_rel of a 2^-7 estimate)."""
    rng = np.random.default_rng(0)
    y = (rng.uniform(1, 2, 1_000_000) * 2.0 ** rng.integers(-20, 20, 1_000_000)).astype(np.float32)
    y *= np.where(rng.random(y.size) < 0.5, -1, 1).astype(np.float32)
    x = rng.uniform(-4, 4, y.size).astype(np.float32)
    q = F.CLA_DIV.evaluate(x, y).astype(np.float64)
    exact = x.astype(np.float64) / y.astype(np.float64)
    rel = np.abs(q - exact) / np.maximum(np.abs(exact), 1e-300)
    assert rel.max() <= F.CLA_DIV.quotient_rel
    assert F.CLA_DIV.quotient_rel < 8 * F.U          # two steps leave a few ulps, not 2^-7


def test_the_estimate_model_is_within_what_the_bound_assumes():
    y = np.linspace(1, 2, 100_001, dtype=np.float32)
    rel = np.abs(F.inv_estimate(y).astype(np.float64) * y - 1)
    assert rel.max() < F.EST_REL and rel.max() > F.EST_REL / 8     # an 8-bit estimate, not an exact one


def test_the_host_build_has_no_fused_multiply_add():
    assert "-ffp-contract=off" in CFLAGS and "-fexcess-precision=standard" in CFLAGS


def test_the_format_follows_the_target():
    assert number_format(_on("cla")) is F.FORMATS["newton"]
    assert number_format(_on("c28x_fpu")) is F.FORMATS["tmu"]
    assert number_format(load_spec(SPEC)).name == "q"


def test_the_float_step_is_float_c(comp):
    c = comp.files[f"{comp.spec.c_prefix}.c"]
    assert '#include "pecgen_f32.h"' in c and "PEC_F32_ROUNDING();" in c and "int32_t" not in c.split("_step(")[1]
    header = comp.files["pecgen_f32.h"]
    assert ("__meinvf32" in header) == (comp.spec.target.name == "cla")
    assert "pecgen_iq.h" not in comp.files


def test_float_c_is_bit_exact_with_the_emulator(comp, tmp_path):
    """The host C (MXCSR: round to nearest, FTZ, DAZ) and the numpy emulator, 20,000 vectors:
    every output and state field the same bits; the decisions equal the exact ones except on
    near-ties within the proven bounds, and verify passes."""
    res = V.verify(comp, n=20_000, seed=1)
    assert res["mismatch_vs_emulator"] == 0, res["mismatch_vs_emulator_by_field"]
    assert res["mismatch_vs_float"] == 0 and res["bound_violations"] == 0
    assert res["vs_enumeration"]["mismatch"] == 0
    assert res["near_tie_fraction"] <= 0.001 and res["passed"]     # measured 0 of 100,000 (docs/float32.md)


def test_a_wrong_float_rule_would_be_caught(tmp_path, monkeypatch):
    """A C expression one ulp off in every product: the bit-exact check sees it."""
    mul = F.LOWERING["mul"]
    monkeypatch.setitem(F.LOWERING, "mul", dataclasses.replace(
        mul, c=lambda pr, i, n: f"({mul.c(pr, i, n)}) * 1.0000001f"))
    res = V.verify(compile_spec(_on("cla")), n=2_000, seed=2)
    assert res["mismatch_vs_emulator"] > 0 and not res["passed"]


def test_a_divisor_that_may_be_zero_is_refused():
    from codegen.core.ir import Node
    x = Node("input", name="x", interval=(0.0, 1.0), err=0.0)
    y = Node("input", name="y", interval=(-1.0, 1.0), err=0.0)
    with pytest.raises(PecgenError, match="reaches zero"):
        F.lowering("div").rule(F.FORMATS["newton"], Node("div", (0, 1)), [x, y], 2)


@pytest.mark.parametrize("target", ["cla", "c28x_fpu"])
def test_the_float_audit_keeps_the_json_shape(target, capsys):
    from pecgen.cli import main
    main(["audit", SPEC, "--target", target, "--json"])
    res = json.loads(capsys.readouterr().out)
    step = res["functions"]["pmlkboostevm_step"]
    assert {"cycles", "budget_cycles", "fits", "core", "rate_hz"} <= set(step) and "fits" in res
    classes = {r["class"] for r in step["breakdown"]}
    assert classes and all(c.startswith("f32.") or c in ("branch", "store", "argmin", "table_load", "loop_iteration",
                                                          "call", "immediate") for c in classes)
    assert res["target"] == target and step["core"] == ("CLA" if target == "cla" else "CPU1")
    if target == "cla":       # the message RAMs, 128 words each way: the params twice and the index in
        to, back = res["memory"]["msg_to_task"], res["memory"]["msg_from_task"]
        assert to["capacity_words"] == back["capacity_words"] == 128 and to["fits"] and back["fits"]
        assert to["words"] == 2 * 2 * 5 + 1


def test_the_cla_task_is_cheaper_than_the_fixed_point_isr_but_does_not_fit_yet():
    """Today's formulation (762 float operations a period): the CLA prices it at 1,973 cycles
    against 275; issue 38's reformulation to <= 150 operations is still open."""
    spec = load_spec(SPEC)
    fixed = audit(compile_spec(spec))["functions"]["pmlkboostevm_isr"]["cycles"]
    cla = audit(compile_spec(_on("cla")))["functions"]["pmlkboostevm_isr"]
    assert cla["cycles"] < fixed / 2 and not cla["cycles"] <= cla["budget_cycles"]


def test_the_delta_form_is_what_brings_the_near_ties_down():
    """Without the delta form (V_o - v_C^{k+1} formed from the 24 V prediction, and w_v (V_o -
    v_C)^2 kept in J) float32 decides 0.5 % of verify's vectors otherwise than exact arithmetic,
    and verify fails on it, naming the criterion; with it, none of 20,000."""
    from codegen.core import model
    spec = _on("cla")
    build = model.build_step
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(model, "build_step", lambda s, shift=0, delta_v=False: build(s, shift))
        plain = V.verify(compile_spec(spec), n=20_000, seed=3)
    assert not plain["passed"] and any("near-ties" in w for w in plain["failed_because"])
    assert plain["near_tie_fraction"] > 0.002
    delta = V.verify(compile_spec(spec), n=20_000, seed=3)
    assert delta["passed"] and delta["near_tie_fraction"] < 0.0005


def test_the_float_scaling_of_the_adc_codes_is_a_rounded_multiply_add():
    from codegen import sampling
    comp = compile_spec(_on("cla"))
    scales = sampling.adc_scales(comp)
    for sc in scales:
        for code in (0, 1, 2047, 4095):
            want = np.float32(np.float32(code) * np.float32(sc.lsb) + np.float32(sc.lo))
            assert sc.iq(code) == float(want)
    i_L = scales[0]
    assert abs(i_L.iq(4095) - (4095 * comp.spec.plant.sensors.lsb("i_L") + comp.spec.plant.sensors.full_scale("i_L")[0])) < 1e-5


def test_the_float_step_regulates_in_the_closed_loop():
    """SIL: the float32 C on the switching plant, the paper's constant-resistance step; against
    the fixed-point C on the same run (both on the nominal model)."""
    from sim.simulate import simulate
    q = simulate(load_spec(SPEC), "step_cr_200_to_500", ["mpc-nominal"])
    f = simulate(_on("cla"), "step_cr_200_to_500", ["mpc-nominal"])
    assert f["settled"] and f["within_ratings"]
    assert abs(f["iae_v_s"] / q["iae_v_s"] - 1) < 0.1 and abs(f["ripple_pp_v"] / q["ripple_pp_v"] - 1) < 0.1


def test_the_float_c_has_no_undefined_behaviour_nor_float_trap():
    """The float step under UBSan with float-divide-by-zero and float-cast-overflow trapping,
    on verify's vectors: no report."""
    flags = ["-fsanitize=undefined,float-divide-by-zero,float-cast-overflow", "-fno-sanitize-recover=all",
             "-fno-omit-frame-pointer"]
    import os
    import subprocess
    import sys
    code = (f"import numpy as np, dataclasses\n"
            f"from codegen.check import verify as V\nfrom codegen.pipeline import compile_spec\n"
            f"from codegen.spec.parse import load_spec\n"
            f"s = load_spec({SPEC!r}); s = dataclasses.replace(s, target=dataclasses.replace(s.target, name='cla'))\n"
            f"c = compile_spec(s); v = V.make_vectors(c, 5000, 4)\n"
            f"r = V.run_c(c, v, extra_cflags={flags!r})\nprint('ran', len(r['u']))\n")
    asan = subprocess.run(["gcc", "-print-file-name=libubsan.so"], capture_output=True, text=True).stdout.strip()
    env = {**os.environ, "LD_PRELOAD": asan, "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0 and "ran 5000" in res.stdout, res.stderr[-2000:]
    assert "runtime error" not in res.stderr


def test_the_float_self_test_header_passes_on_the_host(tmp_path):
    """`pecgen vectors` for a float spec: float32 literals, compared bit for bit; the step built
    with the project's flags under the target's MXCSR passes all of them, and a header with
    one expected value nudged by an ulp fails one."""
    import subprocess

    from codegen.check.selftest import render_selftest_header
    from codegen.emit.gcc import CFLAGS
    comp = compile_spec(_on("cla"))
    for name, text in comp.files.items():
        (tmp_path / name).write_text(text)
    header = render_selftest_header(comp, 200, "vec.h", seed=5)
    assert "static const float pmlkboostevm_vec_out" in header and "INT32_C" not in header
    main = ('#include <stdio.h>\n#include <xmmintrin.h>\n#include "vec.h"\n'
            'int main(void) { _mm_setcsr(0x9FC0u); printf("%d\\n", (int)pmlkboostevm_selftest()); return 0; }\n')
    (tmp_path / "main.c").write_text(main)

    def failures(text: str) -> int:
        (tmp_path / "vec.h").write_text(text)
        subprocess.run(["gcc", *[f for f in CFLAGS if f != "-Werror"], "-Wno-unused-function", "-o", str(tmp_path / "st"),
                        str(tmp_path / "main.c"), str(tmp_path / "pmlkboostevm.c")], check=True, cwd=tmp_path)
        return int(subprocess.run([str(tmp_path / "st")], capture_output=True, text=True, check=True).stdout)
    assert failures(header) == 0
    head, out = header.split("pmlkboostevm_vec_out", 1)
    first = out.split("{ ", 2)[2].split(",")[4].strip()          # J of the first vector
    nudged = F.c_literal(np.nextafter(np.float32(float(first[:-1])), np.float32(np.inf)))
    assert failures(head + "pmlkboostevm_vec_out" + out.replace(f" {first},", f" {nudged},", 1)) == 1
