"""The __TMS320C28XX__ branch of pecgen_iq.h, built on the host against a model of TI's
intrinsics (firmware/host/c28x_intrinsics.h): bit-exact with the portable build."""
import subprocess

import numpy as np
import pytest

from codegen.check.verify import emulate, make_vectors, run_c
from codegen.emit import printer as emit
from codegen.emit.gcc import CFLAGS

from .conftest import ROOT

FAKE = ROOT / "firmware" / "host" / "c28x_intrinsics.h"
C28X = ["-D__TMS320C28XX__", "-include", str(FAKE)]


def test_c28x_branch_is_bit_exact_with_the_portable_build_and_the_emulator(comp, tmp_path):
    vec = make_vectors(comp, 20_000, seed=4)
    portable = run_c(comp, vec, tmp_path / "portable")
    c28x = run_c(comp, vec, tmp_path / "c28x", extra_cflags=C28X)
    expected, _, _ = emulate(comp, vec)
    for k in portable:
        assert np.array_equal(portable[k], c28x[k]), k
        assert np.array_equal(c28x[k], expected[k]), k


def test_c28x_branch_uses_the_intrinsics_and_no_int64_division(comp, tmp_path):
    """Preprocessed under __TMS320C28XX__, the step calls __IQmpy/__qmpy32/__IQsat and forms
    every quotient by shift-and-subtract: no 64-bit '/' (a run-time library call on the C28x)."""
    for name, text in comp.files.items():
        (tmp_path / name).write_text(text)
    pre = subprocess.run(["gcc", "-E", "-P", *C28X, str(tmp_path / "pmlkboostevm.c")], capture_output=True,
                         text=True, check=True).stdout
    assert "pec_fake_qmpy" in pre and "pec_fake_iqsat" in pre
    udiv = pre[pre.index("pec_udiv(uint64_t num"):]
    udiv = udiv[:udiv.index("\n}")]
    assert "/" not in udiv and "for (k = 0; k < 32; ++k)" in udiv


@pytest.mark.parametrize("n", [0, 32, 39])
def test_the_intrinsics_model_refuses_an_out_of_range_shift(n, tmp_path):
    src = tmp_path / "bad.c"
    src.write_text(f"#include <stdint.h>\nint32_t f(int32_t a, int32_t b);\n"
                   f"int32_t f(int32_t a, int32_t b) {{ return __IQmpy(a, b, {n}); }}\n")
    res = subprocess.run(["gcc", *CFLAGS, *C28X, "-c", str(src), "-o", str(tmp_path / "bad.o")],
                         capture_output=True, text=True)
    assert res.returncode != 0 and "negative" in res.stderr


def test_the_old_dead_ternary_form_would_not_compile(tmp_path):
    """pecgen 0.1.0 wrote pec_mpy(a, b, 39) as (n in 1..31 ? __IQmpy(a, b, 39) : ...): the
    intrinsic sees N = 39 even in the untaken branch. The printer now picks the form per N."""
    src = tmp_path / "old.c"
    src.write_text("#include <stdint.h>\nint32_t f(int32_t a, int32_t b);\nint32_t f(int32_t a, int32_t b) "
                   "{ return ((39 >= 1 && 39 <= 31) ? __IQmpy(a, b, 39) : 0); }\n")
    res = subprocess.run(["gcc", *CFLAGS, *C28X, "-c", str(src), "-o", str(tmp_path / "old.o")],
                         capture_output=True, text=True)
    assert res.returncode != 0
    iq = emit.with_runtime({"x.c": "pec_mpy(a, b, 3); pec_mpy_hi(a, b, 40);"})["pecgen_iq.h"]
    defines = [ln for ln in iq.splitlines() if ln.startswith(("#define pec_mpy(", "#define pec_mpy_hi("))]
    assert len(defines) == 4 and not [ln for ln in defines if "?" in ln]
