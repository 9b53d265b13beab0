"""The windowed identifier's network in fixed point (issue 12, item 5): the generated C vs
the emulator (bit for bit) and vs onnxruntime (within the proven bound), refusals."""
import numpy as np
import onnx
import pytest

from codegen.core import contract
from codegen.errors import PecgenError
from codegen.estimators.identifier import OUTPUTS, compile_identifier, output_q, quantise, run_emulator

from .conftest import c_network


@pytest.fixture(scope="module")
def compiled(spec):
    return compile_identifier(spec)


@pytest.fixture(scope="module")
def features(spec, compiled):
    """Windows of the switching plant's physics (steady, dither and a loop's duties, 256
    periods), and as many with every feature drawn across and beyond its range (the C
    saturates them)."""
    from pinn import identifier as ID
    rng = np.random.default_rng(7)
    X = np.concatenate([ID.windows(spec, rng, 16, 256, kind, physics="plant").X for kind in ID.EXCITATIONS])
    lo = np.array([compiled.bounds[n][0] for n in compiled.feature_names])
    hi = np.array([compiled.bounds[n][1] for n in compiled.feature_names])
    wide = lo + (hi - lo) * rng.uniform(-0.5, 1.5, (len(X), len(lo)))
    return np.concatenate([X, wide])


@pytest.fixture(scope="module")
def c_identifier(spec, compiled, tmp_path_factory):
    return c_network(spec, compiled.files, "identifier", len(OUTPUTS), tmp_path_factory.mktemp("identifier"))


def test_generated_c_equals_emulator_bit_for_bit(compiled, features, c_identifier):
    ints = quantise(compiled, features)
    emu, _ = run_emulator(compiled, ints)
    assert np.array_equal(c_identifier(ints), emu)


def test_generated_c_within_its_bound_of_onnxruntime(spec, compiled, features, c_identifier):
    """On what the C reads (its inputs, saturated to the training ranges) the fixed-point
    outputs are within the running error bound of onnxruntime's float64, and ln(L / L_0)
    within 1e-5: 0.001 % of L, 10x below the identifier's own 0.01 to 0.04 % on a steady window."""
    import onnxruntime as ort
    ints = quantise(compiled, features)
    q_in = np.array([next(n.q for n in compiled.graph.nodes if n.op == "input" and n.name == name)
                     for name in compiled.feature_names])
    lo = np.array([compiled.bounds[n][0] for n in compiled.feature_names])
    hi = np.array([compiled.bounds[n][1] for n in compiled.feature_names])
    real = np.clip(ints * 2.0 ** -q_in, lo, hi)
    sess = ort.InferenceSession(str(spec.pinn.identifier_path), providers=["CPUExecutionProvider"])
    want = sess.run(None, {sess.get_inputs()[0].name: real})[0]
    got = c_identifier(ints) * 2.0 ** -output_q(compiled)
    _, bound = run_emulator(compiled, ints)
    err = np.abs(got - want)
    assert np.all(err <= bound + 1e-12 * (1 + np.abs(want)))
    assert err[:, OUTPUTS.index("ln_L")].max() <= 1e-5
    assert err[:, OUTPUTS.index("ln_R")].max() <= 1e-4


def test_a_model_without_feature_ranges_or_for_another_design_is_refused(spec, tmp_path):
    model = onnx.load(str(spec.pinn.identifier_path))
    props = {p.key: p.value for p in model.metadata_props}
    onnx.helper.set_model_props(model, {contract.SPEC_HASH_KEY: props[contract.SPEC_HASH_KEY]})
    onnx.save(model, str(tmp_path / "no_ranges.onnx"))
    with pytest.raises(PecgenError, match="records no feature ranges.*pecgen train SPEC --identifier"):
        compile_identifier(spec, tmp_path / "no_ranges.onnx")
    onnx.helper.set_model_props(model, {**props, contract.SPEC_HASH_KEY: "0" * 16})
    onnx.save(model, str(tmp_path / "other.onnx"))
    with pytest.raises(PecgenError, match="trained for another design"):
        compile_identifier(spec, tmp_path / "other.onnx")
    with pytest.raises(PecgenError, match="no identifier model"):
        compile_identifier(spec, tmp_path / "absent.onnx")
