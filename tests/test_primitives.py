"""pecgen_iq.h against the emulator's primitives and IQmath's definitions, bit for bit."""
import ctypes
import subprocess

import numpy as np
import pytest

from codegen.emit import printer as emit
from codegen.emit.gcc import CFLAGS
from codegen.fxp import fixed as F

WRAPPERS = r"""
#include "pecgen_iq.h"
int32_t t_mpy(int32_t a, int32_t b, uint16_t n) { return pec_mpy(a, b, n); }
int32_t t_rmpy(int32_t a, int32_t b, uint16_t n) { return pec_rmpy(a, b, n); }
int32_t t_rsmpy(int32_t a, int32_t b, uint16_t n) { return pec_rsmpy(a, b, n); }
int32_t t_sat(int32_t x, int32_t lo, int32_t hi) { return pec_sat(x, lo, hi); }
int32_t t_div_shl(int32_t n, int32_t m, uint16_t s) { return pec_div_shl(n, m, s); }
int32_t t_ratio01(int32_t n, int32_t m) { return pec_ratio01(n, m); }
"""


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("prims")
    (d / "w.c").write_text(WRAPPERS)
    (d / "pecgen_iq.h").write_text(emit.render_runtime())      # every helper, used or not
    so = d / "libw.so"
    subprocess.run(["gcc", *CFLAGS, f"-I{d}", "-shared", "-fPIC", "-o", str(so), str(d / "w.c")], check=True)
    lib = ctypes.CDLL(str(so))
    for name in ("t_mpy", "t_rmpy", "t_rsmpy", "t_div_shl"):
        getattr(lib, name).argtypes = [ctypes.c_int32, ctypes.c_int32, ctypes.c_uint16]
        getattr(lib, name).restype = ctypes.c_int32
    lib.t_sat.argtypes = [ctypes.c_int32] * 3
    lib.t_sat.restype = ctypes.c_int32
    lib.t_ratio01.argtypes = [ctypes.c_int32] * 2
    lib.t_ratio01.restype = ctypes.c_int32
    return lib


def _wrap(x: int) -> int:
    return (x + 2 ** 31) % 2 ** 32 - 2 ** 31


def _samples(rng, k):
    edge = [0, 1, -1, 2 ** 31 - 1, -(2 ** 31), 2 ** 30, -(2 ** 30), 12345, -54321]
    return [int(v) for v in np.concatenate([edge, rng.integers(-(2 ** 31), 2 ** 31, k)])]


def test_mpy_family_matches_iqmath_and_emulator(lib):
    rng = np.random.default_rng(0)
    A, B = _samples(rng, 300), _samples(rng, 300)
    for n in (1, 15, 24, 29, 30, 31):
        for a, b in zip(A, B):
            p = a * b
            iq_mpy = _wrap(p >> n)                         # _IQNmpy: floor, wrap
            iq_rmpy = _wrap((p + (1 << (n - 1))) >> n)     # _IQNrmpy: round, wrap
            iq_rsmpy = max(-(2 ** 31), min(2 ** 31 - 1, (p + (1 << (n - 1))) >> n))   # _IQNrsmpy
            assert lib.t_mpy(a, b, n) == iq_mpy
            assert lib.t_rmpy(a, b, n) == iq_rmpy
            assert lib.t_rsmpy(a, b, n) == iq_rsmpy
            assert _wrap(int(F.mpy(np.int64(a), np.int64(b), n))) == iq_mpy
            assert int(F.rsmpy(np.int64(a), np.int64(b), n)) == iq_rsmpy


def test_sat_division_ratio_match_emulator(lib):
    rng = np.random.default_rng(1)
    for x in _samples(rng, 200):
        assert lib.t_sat(x, -1000, 5000) == min(max(x, -1000), 5000)
    for _ in range(2000):
        m = int(rng.integers(1, 2 ** 31))
        n = int(rng.integers(0, 2 ** 31))
        assert lib.t_ratio01(n, m) == int(F.ratio01(np.int64(n), np.int64(m)))
        s = int(rng.integers(0, 32))
        nn = int(rng.integers(-(2 ** 31), 2 ** 31)) >> s   # keep the quotient in range for small m
        mm = int(rng.integers(2 ** 20, 2 ** 31)) * int(rng.choice([-1, 1]))
        q = int(F.div(np.int64(nn), np.int64(mm), s))
        if -(2 ** 31) <= q < 2 ** 31:
            assert lib.t_div_shl(nn, mm, s) == q
