"""The PINN in fixed point: ONNX import, the generated C vs the emulator (bit for bit) and
vs onnxruntime (within 1e-3 of each output's range), refusals, the tanh kernel."""
import ctypes
import subprocess

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from codegen.emit.gcc import CFLAGS
from codegen.errors import PecgenError
from codegen.estimators.onnx_import import read_onnx
from codegen.estimators.pinn import compile_pinn, output_q, quantise_window, run_emulator, window_bounds
from codegen.fxp import fixed as F

from .conftest import c_network


@pytest.fixture(scope="module")
def compiled(spec):
    return compile_pinn(spec)


@pytest.fixture(scope="module")
def windows(spec):
    from pinn.data import generate
    return generate(spec, 400, seed=99).X


@pytest.fixture(scope="module")
def c_pinn(spec, compiled, tmp_path_factory):
    return c_network(spec, compiled.files, "pinn", 8, tmp_path_factory.mktemp("pinn"))


def test_generated_c_equals_emulator_bit_for_bit(compiled, windows, c_pinn):
    w = quantise_window(compiled, windows)
    emu, _ = run_emulator(compiled, w)
    assert np.array_equal(c_pinn(w), emu)


def test_generated_c_within_bound_of_onnxruntime(spec, compiled, windows, c_pinn):
    import onnxruntime as ort
    w = quantise_window(compiled, windows)
    real = w * 2.0 ** -np.array([n.q for name in compiled.input_names
                                  for n in compiled.graph.nodes if n.op == "input" and n.name == name])
    bounds = window_bounds(spec)                        # the C saturates its inputs to the envelope
    real = np.clip(real, [bounds[n][0] for n in compiled.input_names], [bounds[n][1] for n in compiled.input_names])
    sess = ort.InferenceSession(str(spec.pinn.model_path), providers=["CPUExecutionProvider"])
    want = sess.run(None, {"window": real})[0]
    got = c_pinn(w) * 2.0 ** -output_q(compiled)
    _, bound = run_emulator(compiled, w)
    err = np.abs(got - want)
    span = want.max(axis=0) - want.min(axis=0)
    assert np.all(err <= 1e-3 * span + 1e-300), (err.max(axis=0) / span)
    assert np.all(err <= bound + 1e-9 * (1 + np.abs(want)))      # the proven bound holds


def _tiny_onnx(path, op="Tanh", weight=1.0):
    W = helper.make_tensor("W", TensorProto.DOUBLE, [20, 8], [weight] * 160)
    nodes = [helper.make_node("MatMul", ["x", "W"], ["h"], name="mm"), helper.make_node(op, ["h"], ["y"], name="act")]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.DOUBLE, [1, 20])],
                          [helper.make_tensor_value_info("y", TensorProto.DOUBLE, [1, 8])], [W])
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), str(path))
    return path


def test_unsupported_operator_is_refused_with_its_name(tmp_path):
    with pytest.raises(PecgenError, match=r"node 'act' uses operator Sigmoid"):
        read_onnx(_tiny_onnx(tmp_path / "s.onnx", op="Sigmoid"))


def test_nan_weights_are_refused(tmp_path):
    with pytest.raises(PecgenError, match="NaN or infinite"):
        read_onnx(_tiny_onnx(tmp_path / "n.onnx", weight=float("nan")))


def test_missing_model_says_how_to_fix(spec, tmp_path):
    with pytest.raises(PecgenError, match="pecgen train"):
        compile_pinn(spec, tmp_path / "absent.onnx")


def test_tanh_kernel_in_c_matches_the_emulator_and_its_bound(tmp_path):
    from codegen.emit import printer as emit
    (tmp_path / "pecgen_tanh.h").write_text(emit.render_tanh())
    (tmp_path / "t.c").write_text('#include "pecgen_tanh.h"\nint32_t t(int32_t x, uint16_t s) { return pec_tanh(x, s); }\n')
    subprocess.run(["gcc", *CFLAGS, "-shared", "-fPIC", "-o", str(tmp_path / "t.so"), str(tmp_path / "t.c")], check=True)
    lib = ctypes.CDLL(str(tmp_path / "t.so"))
    lib.t.argtypes = [ctypes.c_int32, ctypes.c_uint16]
    lib.t.restype = ctypes.c_int32
    for q in (12, 24, 28):
        x_max = min(10.0, (2 ** 31 - 1) / 2 ** q)
        xs = np.round(np.linspace(-x_max, x_max, 4001) * 2 ** q).astype(np.int64)
        got = np.array([lib.t(int(x), q - F.TANH_STEP_BITS) for x in xs])
        assert np.array_equal(got, F.tanh(xs, q))
        assert np.max(np.abs(got * 2.0 ** -30 - np.tanh(xs * 2.0 ** -q))) <= F.TANH_ERR


def test_the_network_is_weight_tables_and_one_mac_kernel(spec, compiled):
    """Issue 9: every dense output is one pec_dot over a constant table, no immediate per weight."""
    c = compiled.files[f"{spec.name}_pinn.c"]
    body = c[c.index(f"void {spec.name}_pinn("):].split(f"void {spec.name}_params_from_pinn(")[0]
    # one dot per distinct weight row of each layer (CSE merges identical rows, e.g. zero ones)
    rows = sum(len({tuple(r) for r in layer.W}) for layer in compiled.net.layers
               if layer.kind == "dense" and layer.W is not None)
    assert body.count("pec_dot(") == rows
    assert body.count("static const PEC_TABLE int32_t w_") == rows
    assert "pec_mpy" not in body
    assert len(c.splitlines()) < 1000


def test_the_dot_kernel_has_the_semantics_of_rpt_qmacl(tmp_path):
    """pec_dot on full-range operands: each product's high word (floor), accumulated modulo
    2^32, as RPT || QMACL does; the emulator's dot evaluates the same."""
    from codegen.core.ir import Node
    from codegen.emit import printer as emit
    from codegen.fxp import qformat
    (tmp_path / "pecgen_iq.h").write_text(emit.render_runtime(emit.used_helpers(["pec_dot(w, x, n)"])))
    (tmp_path / "d.c").write_text('#include "pecgen_iq.h"\n'
                                  "int32_t d(const int32_t *w, const int32_t *x, uint16_t n);\n"
                                  "int32_t d(const int32_t *w, const int32_t *x, uint16_t n) { return pec_dot(w, x, n); }\n")
    subprocess.run(["gcc", *CFLAGS, "-shared", "-fPIC", "-o", str(tmp_path / "d.so"), str(tmp_path / "d.c")], check=True)
    lib = ctypes.CDLL(str(tmp_path / "d.so"))
    p = ctypes.POINTER(ctypes.c_int32)
    lib.d.argtypes = [p, p, ctypes.c_uint16]
    lib.d.restype = ctypes.c_int32
    rng = np.random.default_rng(3)
    for n in (1, 7, 32, 64):
        for _ in range(50):
            w = rng.integers(-2 ** 31, 2 ** 31, n, dtype=np.int64)
            x = rng.integers(-2 ** 31, 2 ** 31, n, dtype=np.int64)
            w[0], x[0] = -2 ** 31, -2 ** 31                 # the largest product
            acc = 0
            for wk, xk in zip(w.tolist(), x.tolist()):     # QMACL: ACC += (XT * mem) >> 32, 32-bit ACC
                acc = (acc + ((wk * xk) >> 32)) & 0xFFFFFFFF
            want = acc - (1 << 32) if acc >= 1 << 31 else acc
            wa, xa = w.astype(np.int32), x.astype(np.int32)
            assert lib.d(wa.ctypes.data_as(p), xa.ctypes.data_as(p), n) == want
            node = Node("dot", tuple(range(n)), weights=tuple(0.0 for _ in range(n)), q=0)
            emu = qformat.F.wrap32(qformat._dot_evaluate(node, [np.array([xk]) for xk in x], {"w": w.tolist()}))
            assert int(emu[0]) == want


def test_a_model_trained_for_another_design_is_refused(spec, tmp_path):
    """Issue 10, item 4: the ONNX records the hash of the design it was trained for."""
    import dataclasses

    from codegen.core import contract
    assert dict(read_onnx(spec.pinn.model_path).metadata)[contract.SPEC_HASH_KEY] == contract.training_hash(spec)
    other = dataclasses.replace(spec, converter=dataclasses.replace(spec.converter, L=22e-6, C=470e-6))
    with pytest.raises(PecgenError, match="trained for another design.*fix: pecgen train"):
        compile_pinn(other)
    # the controller's own settings are not the PINN's design: changing them keeps the model
    tuned = dataclasses.replace(spec, controller=dataclasses.replace(spec.controller, k_p=30.0))
    assert contract.training_hash(tuned) == contract.training_hash(spec)
    bare = onnx.load(str(spec.pinn.model_path))
    del bare.metadata_props[:]
    onnx.save(bare, str(tmp_path / "bare.onnx"))
    with pytest.raises(PecgenError, match="records no design"):
        compile_pinn(spec, tmp_path / "bare.onnx")
