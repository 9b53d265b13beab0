"""The windowed identifier's features in C (issue 12, item 5; codegen/estimators/identifier_features.py):
the generated C against its emulator (bit for bit), the emulator against pinn.identifier's
float64 features of the same samples, the network's inputs they make, ln, refusals, the audit."""
import ctypes
import dataclasses
import math
import subprocess

import numpy as np
import pytest

from codegen.emit import printer as emit
from codegen.emit import xf
from codegen.errors import PecgenError
from codegen.estimators import identifier_features as IF
from codegen.pipeline import compile_spec

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wshadow", "-pedantic", "-Werror"]
UBSAN = ["-fsanitize=undefined", "-fno-sanitize-recover=all"]
# Each feature is at most about 20 software-float operations from exact integer moments, each
# rounding by less than 2^-30 of its value: 3e-8 of the feature covers them with room.
REL = 3e-8


def _build(files: dict, d, source: str, lib: str):
    for name, text in files.items():
        (d / name).write_text(text)
    out = d / lib
    subprocess.run(["gcc", *STRICT, *UBSAN, "-O2", "-shared", "-fPIC", "-o", str(out), source], cwd=d, check=True,
                   capture_output=True)
    return ctypes.CDLL(str(out))


@pytest.fixture(scope="module")
def built(spec, tmp_path_factory):
    """(compiled spec, its feature formats, the C library of <spec>_ident_features.c)."""
    comp = compile_spec(spec)
    lib = _build(comp.files, tmp_path_factory.mktemp("features"), f"{spec.name}_ident_features.c", "libfeat.so")
    return comp, comp.identifier.features, lib


def _reads(spec, f, rng, kind: str, windows: int):
    """Windows of the plant's physics (pinn.identifier.windows: the tick grid, the ADC's noise)
    as the reads the firmware hands over: the samples in the step's IQ formats, V_in's sample,
    the on-time in ticks, and a period counter that skips 0 to 2 periods between reads (the
    loop's off-first periods)."""
    from pinn import identifier as ID
    w = ID.windows(spec, rng, windows, f.window, kind, keep_samples=True, physics="plant")
    n_on = np.round(w.window.d * f.ticks).astype(int)
    V_in = float(w.X[0, ID.FEATURE_NAMES.index("V_in")])
    period, out = 7, []
    for y in w.y:
        for k in range(f.window):
            i = [int(math.floor(x * 2 ** f.q_in[0] + 0.5)) for x in y[k, :, 0]]
            v = [int(math.floor(x * 2 ** f.q_in[1] + 0.5)) for x in y[k, :, 1]]
            vin = int(math.floor((V_in + rng.normal() * 0.01) * 2 ** f.q_in[2] + 0.5))
            out.append((i, v, vin, int(n_on[k]), period))
            period += 1 + int(rng.integers(0, 3))
    return out


def _emulate(f, reads):
    s, got = IF.FeatureSums.new(), []
    for r in reads:
        out = IF.observe(f, s, *r)
        if out is not None:
            got.append(out)
    return got, s


def _run_c(comp, lib, reads):
    c = IF.CFeatures(lib, comp.spec.c_prefix, len(comp.identifier.feature_names))
    return [out for out in (c.observe(*r) for r in reads) if out is not None], c.sums


@pytest.mark.parametrize("kind", ["steady", "dither"])
def test_c_equals_its_emulator_bit_for_bit(built, kind):
    """Two windows of the plant, then the edges: a read with n_on = 0 (not read), samples far
    outside the envelope (saturated), and a read 2^16 periods late (a new window)."""
    comp, f, lib = built
    rng = np.random.default_rng(3)
    reads = _reads(comp.spec, f, rng, kind, 2)
    i, v, vin, n_on, period = reads[5]
    reads[5] = ([10 ** 9, -10 ** 9, i[2], i[3]], [2 ** 31 - 1, -2 ** 31, v[2], v[3]], 2 ** 31 - 1, n_on, period)
    reads.insert(9, (i, v, vin, 0, period))
    reads[300:] = [(*r[:4], r[4] + IF.K_MAX) for r in reads[300:]]
    want, s = _emulate(f, reads)
    got, c = _run_c(comp, lib, reads)
    assert len(want) == 1 and got == want       # the late read restarted the second window
    assert list(c.s_y) == s.s_y and list(c.s_dy) == s.s_dy and list(c.s_ky) == s.s_ky
    assert (c.s_d, c.s_dd, c.s_k, c.s_kk, c.s_vin, c.k0, c.n) == (s.s_d, s.s_dd, s.s_k, s.s_kk, s.s_vin, s.k0, s.n)


@pytest.mark.parametrize("kind", ["steady", "dither"])
def test_the_features_are_the_float_features_of_the_same_samples(built, kind):
    """The software-float features from the exact moments against pinn.identifier.features in
    float64 on the same samples (on the grids), within REL of each feature, or of 1e-3 where
    it is near 0 (a held duty's slopes are exactly 0 in both); a logarithm within REL absolute,
    its argument's relative error; the R_L guess within REL times its cancellation."""
    from pinn import identifier as ID
    comp, f, _ = built
    rng = np.random.default_rng(11)
    reads = _reads(comp.spec, f, rng, kind, 3)
    for w in range(3):
        win = reads[w * f.window:(w + 1) * f.window]
        s = IF.FeatureSums.new()
        closed = [IF.observe(f, s, *r) is not None for r in win]
        assert closed == [False] * (f.window - 1) + [True]
        s.n = f.window                         # the last read closed the window; its sums stay until the next
        got = np.array([xf.xf_float(v) for v in IF.feature_values(f, s)])
        grid = [2.0 ** -q for q in f.q_grid]
        y = np.array([[[IF._sample(f, 0, a) * grid[0], IF._sample(f, 1, b) * grid[1]] for a, b in zip(i, v)]
                      for i, v, *_ in win])
        vin = np.mean([IF._sample(f, 2, r[2]) * grid[2] for r in win])
        k = np.array([r[4] - win[0][4] for r in win])
        T = f.ticks / comp.spec.target.pwm_clock_hz
        want = ID.features(comp.spec, ID.accumulate(y[None], np.array([r[3] for r in win]) / f.ticks, k, f.ticks), vin,
                           T)[0]
        floor = np.array([1.0 if n.startswith("ln_") else 1e-3 for n in IF.FEATURE_NAMES])
        tol = REL * np.maximum(np.abs(want), floor)
        # the R_L guess is the difference of two terms up to 1,840x its size (R_L0 times the
        # determinant) over the training envelope, as measured: its roundings scale so
        tol[IF.FEATURE_NAMES.index("R_L_guess")] *= 2000
        assert np.all(np.abs(got - want) <= tol), \
            [(n, a, b) for n, a, b, t in zip(IF.FEATURE_NAMES, got, want, tol) if abs(a - b) > t]


def test_the_c_writes_the_networks_inputs_in_its_order_and_formats(built):
    """What <spec>_ident_observe writes is what the network's own quantiser makes of the float
    features, in the network's order: within one LSB and REL of each value."""
    from pinn import identifier as ID
    comp, f, lib = built
    ci = comp.identifier
    rng = np.random.default_rng(5)
    reads = _reads(comp.spec, f, rng, "dither", 2)
    got, _ = _run_c(comp, lib, reads)
    emu, _ = _emulate(f, reads)
    assert got == emu and len(got) == 2
    q = np.array(f.q_out)
    for w, ints in enumerate(got):
        win = reads[w * f.window:(w + 1) * f.window]
        s = IF.FeatureSums.new()
        for r in win:
            IF.observe(f, s, *r)
        s.n = f.window
        X = np.array([[xf.xf_float(v) for v in IF.feature_values(f, s)]])
        order = [ID.FEATURE_NAMES.index(n) for n in ci.feature_names]
        want = np.floor(X[0, order] * 2.0 ** q)       # pec_xf_to_iq floors
        assert np.all(np.abs(np.array(ints) - want) <= 1 + REL * np.abs(want))
    assert IF.FEATURE_NAMES == ID.FEATURE_NAMES and tuple(ci.feature_names) == tuple(
        IF.FEATURE_NAMES[i] for i in f.order)


def test_ln_in_c_equals_its_emulator_and_log(built, tmp_path):
    """pec_xf_ln against codegen.emit.xf.xf_ln bit for bit, at the range split's edges and over
    e^-40 .. e^40, and within 2e-9 (absolute, or relative above 1) of math.log."""
    comp, _, _ = built
    lib = _build({"pecgen_xf.h": comp.files["pecgen_xf.h"], "ln.c":
                  '#include "pecgen_xf.h"\n'
                  "void ln(const int32_t *m, const int32_t *e, int32_t n, int32_t *rm, int32_t *re) {\n"
                  "    int32_t k;\n"
                  "    for (k = 0; k < n; ++k) { pec_xf_t a; pec_xf_t r; a.m = m[k]; a.e = e[k]; r = pec_xf_ln(a);\n"
                  "        rm[k] = r.m; re[k] = r.e; }\n}\n"}, tmp_path, "ln.c", "libln.so")
    rng = np.random.default_rng(2)
    xs = [xf.XF(m, e) for m in (2 ** 30, 2 ** 30 + 1, xf.SQRT2_M, xf.SQRT2_M + 1, 2 ** 31 - 1) for e in (-61, -30, 0, 40)]
    xs += [xf.xf_const(math.exp(t)) for t in rng.uniform(-40, 40, 3000)] + [xf.XF(0, 0), xf.XF(-2 ** 30, 0)]
    n = len(xs)
    rm, re = (ctypes.c_int32 * n)(), (ctypes.c_int32 * n)()
    lib.ln((ctypes.c_int32 * n)(*[a.m for a in xs]), (ctypes.c_int32 * n)(*[a.e for a in xs]), n, rm, re)
    want = [xf.xf_ln(a) for a in xs]
    assert [(a, b) for a, b in zip(rm, re)] == [(w.m, w.e) for w in want]
    for a, w in zip(xs, want):
        if a.m > 0:
            t = math.log(a.m) + a.e * math.log(2.0)
            assert abs(xf.xf_float(w) - t) <= 2e-9 * max(1.0, abs(t)), (a, t)
        else:
            assert w == xf.XF(0, 0)


@pytest.mark.parametrize("periods, match", [(IF.MAX_WINDOW + 1, "at most|2 to"), (1, "2 to")])
def test_a_window_the_moments_cannot_hold_is_refused(spec, periods, match):
    s = dataclasses.replace(spec, pinn=dataclasses.replace(
        spec.pinn, identifier=dataclasses.replace(spec.pinn.identifier, window_periods=periods)))
    q = {"i_L": 26, "v_C": 25, "v_in": 26}
    with pytest.raises(PecgenError, match=r"pinn\.identifier\.window_periods"):
        IF.formats(s, q, {"d_mean": 20})


def test_the_audit_prices_the_features_from_their_c(built):
    """`pecgen audit` prices the read once per pinn.identifier.every periods (the loop reads an
    on-first period one in that many) and the features once per window of reads, on the
    identifier's core, from the C's own calls."""
    from codegen.timing.audit import audit
    comp, f, _ = built
    name = comp.spec.c_prefix
    c = comp.files[f"{name}_ident_features.c"]
    calls = IF.xf_calls(c)
    # 8 divisions, the two-slope L guess's, its R_L guess's and the R_C guess's
    assert calls["ln"] == 3 and calls["sqrt"] == 1 and calls["div"] == 11 and calls["to_iq"] == len(f.order)
    a = audit(comp)
    obs, feat = a["functions"][f"{name}_ident_observe"], a["functions"][f"{name}_ident_features"]
    every = comp.spec.pinn.identifier.every
    assert obs["budget_cycles"] == every * a["period_cycles"]
    assert feat["budget_cycles"] == every * f.window * a["period_cycles"]
    assert obs["core"] == feat["core"] == a["functions"][f"{name}_identifier"]["core"]
    assert 100 < obs["cycles"] < feat["cycles"]
    q = {x.name: x.q for x in emit.interface(comp.c_graph)[0]}
    assert f.q_in == (q["i_L"], q["v_C"], q["v_in"])


def test_a_sparser_read_divides_the_features_cpu_load(built):
    """pinn.identifier.every = 4 against 1: the read's budget is 4 periods and the window's
    (the features and the network) 4 windows of periods; each of the three loads falls by 4."""
    from codegen.timing.audit import audit
    comp, f, _ = built
    name = comp.spec.c_prefix
    def every(n):
        return compile_spec(dataclasses.replace(comp.spec, pinn=dataclasses.replace(
            comp.spec.pinn, identifier=dataclasses.replace(comp.spec.pinn.identifier, every=n))))
    a1, a4 = audit(every(1))["functions"], audit(every(4))["functions"]
    for fn, periods in (("ident_observe", 1), ("ident_features", f.window), ("identifier", f.window)):
        one, four = a1[f"{name}_{fn}"], a4[f"{name}_{fn}"]
        assert (one["budget_cycles"], four["budget_cycles"]) == (periods * 333, 4 * periods * 333)
        assert four["cycles"] == one["cycles"]


# --- the gate and the hand-over of L: <spec>_ident_take (codegen/estimators/identifier.py) ---------

def test_the_hand_over_in_c_equals_its_emulator_and_ts_over_l(built, tmp_path):
    """<spec>_ident_take, built strict under UBSan, against its emulator bit for bit on the
    network's full int32 range; where it takes (ln sigma_L at most ln 0.01, the gate), T_s/L
    from L_0 e^(ln L/L_0), the estimate saturated to the drift range, within the series' bound,
    the proven rounding and one LSB of params.TsL; elsewhere *TsL is left as it was."""
    from codegen.estimators import identifier as IC
    comp, _, _ = built
    ci, spec = comp.identifier, comp.spec
    assert ci.take is not None and ci.exp_error < 1e-10
    name = spec.c_prefix
    lib = _build(comp.files, tmp_path, f"{name}_identifier.c", "libtake.so")
    take = getattr(lib, f"{name}_ident_take")
    take.restype = ctypes.c_int16
    n = len(IC.OUTPUTS)
    q = {k: ci.graph.nodes[ci.graph.prologue_out[k]].q for k in IC.TAKE_INPUTS}
    rng = np.random.default_rng(3)
    wide = rng.integers(-2 ** 31, 2 ** 31, size=(3000, n), dtype=np.int64)
    near = wide.copy()                       # about the drift range and the gate
    near[:, 0] = np.round(rng.uniform(-0.4, 0.4, 3000) * 2.0 ** q["ln_L"])
    near[:, 5] = np.round(np.log(0.01) * 2.0 ** q["ln_sigma_L"]) + rng.integers(-3, 4, 3000)
    est = np.concatenate([wide, near])
    taken, TsL, err = IC.run_take(ci, est)
    sentinel = 12345
    for row, t, v in zip(est, taken, TsL):
        out = ctypes.c_int32(sentinel)
        k = take(ctypes.byref(out), (ctypes.c_int32 * n)(*(int(x) for x in row)))
        assert k == t and out.value == (v if t else sentinel), (row[[0, 5]], k, t, out.value, v)
    q_gate = next(nd.q for nd in ci.take.nodes if nd.op == "input" and nd.name == "ln_sigma_L")
    q_c = next(nd.q for nd in ci.take.nodes if nd.op == "const" and nd.label == "ln sigma_L gate")
    gate = round(math.log(0.01) * 2.0 ** q_c) >> (q_c - q_gate)   # the threshold, aligned to the compare
    assert np.array_equal(taken == 1, IC.take_inputs(ci, est)[:, 1] <= gate)
    assert 0 < taken.sum() < len(taken)
    lo, hi = spec.pinn.L_range
    L = spec.converter.L * np.exp(np.clip(est[:, 0] * 2.0 ** -q["ln_L"], np.log(lo), np.log(hi)))
    exact = spec.T_s / L
    lsb = 2.0 ** -ci.take_q
    got = TsL * lsb
    bound = err + ci.exp_error * exact + lsb
    on = taken == 1
    assert np.all(np.abs(got - exact)[on] <= bound[on])
    assert np.max(np.abs(got - exact)[on]) > 0.25 * lsb      # it rounds: the bound is not vacuous
