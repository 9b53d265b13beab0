"""ONNX -> layer list -> IR: the PINN compiled into the same fixed-point pipeline.

Reads the model with ONNX's own protobuf schema; accepts Gemm, MatMul, Add, Tanh and Relu (anything else is
refused with its operator and node name), refuses NaN or infinite weights, and lowers each
dense layer neuron by neuron to IR multiply-adds (zero weights skipped, unit weights
folded), tanh to the interpolated-table op (error bound in :mod:`codegen.fxp.fixed`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.core.ir import Graph, Node, _Builder, cse, evolve, fold_constants
from codegen.errors import PecgenError

SUPPORTED = ("Gemm", "MatMul", "Add", "Tanh", "Relu")


@dataclass(frozen=True)
class Layer:
    kind: str                       # 'dense' (y = W x + b), 'add', 'tanh', 'relu'
    inputs: tuple[str, ...]
    output: str
    W: np.ndarray | None = None     # (out, in)
    b: np.ndarray | None = None


@dataclass(frozen=True)
class Network:
    input: str
    n_in: int
    output: str
    n_out: int
    layers: tuple[Layer, ...]
    metadata: tuple[tuple[str, str], ...] = ()     # the model's metadata_props (e.g. its design's hash)

    @property
    def parameters(self) -> int:
        return sum((l.W.size if l.W is not None else 0) + (l.b.size if l.b is not None else 0) for l in self.layers)


def _onnx_protos():
    """ONNX's generated protobuf classes, loaded from the installed onnx package's
    onnx_ml_pb2.py without running onnx/__init__.py: that import pulls in ml_dtypes and
    costs 1.4 s, most of `pecgen generate`. Needs only google.protobuf."""
    import importlib.util
    import sys
    name = "pecgen_onnx_ml_pb2"
    if name not in sys.modules:
        pkg = importlib.util.find_spec("onnx")
        if pkg is None or pkg.origin is None:
            raise PecgenError("the onnx package is not installed; fix: pip install onnx (make test installs it)")
        spec = importlib.util.spec_from_file_location(name, Path(pkg.origin).parent / "onnx_ml_pb2.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    return sys.modules[name]


_DTYPES = {1: np.float32, 11: np.float64, 6: np.int32, 7: np.int64}


def _to_array(t) -> np.ndarray:
    if t.data_type not in _DTYPES:
        raise PecgenError(f"ONNX initializer '{t.name}' has data type {t.data_type}; pecgen reads float and double")
    dtype = _DTYPES[t.data_type]
    if t.raw_data:
        a = np.frombuffer(t.raw_data, dtype=np.dtype(dtype).newbyteorder("<"))
    else:
        a = np.array({1: t.float_data, 11: t.double_data, 6: t.int32_data, 7: t.int64_data}[t.data_type], dtype=dtype)
    return a.reshape(tuple(t.dims)).astype(np.float64)


def _attributes(node) -> dict:
    return {a.name: (a.f if a.type == 1 else a.i if a.type == 2 else None) for a in node.attribute}


def read_onnx(path: str | Path) -> Network:
    path = Path(path)
    if not path.exists():
        raise PecgenError(f"{path}: ONNX model not found; fix: run `pecgen train SPEC` or set pinn.model")
    model = _onnx_protos().ModelProto()
    try:
        model.ParseFromString(path.read_bytes())
    except Exception as exc:  # noqa: BLE001 - any parse failure is the user's file
        raise PecgenError(f"{path}: not a valid ONNX model ({type(exc).__name__}); "
                          "fix: retrain it with `pecgen train SPEC`, or restore the file") from None
    g = model.graph
    if not g.node:
        raise PecgenError(f"{path}: not a valid ONNX model (no graph nodes); fix: retrain it with `pecgen train SPEC`")
    init = {t.name: _to_array(t) for t in g.initializer}
    for name, arr in init.items():
        if not np.all(np.isfinite(arr)):
            raise PecgenError(f"{path}: initializer '{name}' has NaN or infinite weights; fix: retrain or repair the model")
    if len(g.input) != 1 or len(g.output) != 1:
        raise PecgenError(f"{path}: expected one input and one output, got {len(g.input)} and {len(g.output)}")

    def width(v):
        return v.type.tensor_type.shape.dim[-1].dim_value
    layers = []
    for node in g.node:
        op = node.op_type
        label = node.name or node.output[0]
        if op not in SUPPORTED:
            raise PecgenError(f"{path}: node '{label}' uses operator {op}, which pecgen does not compile; "
                              f"fix: use only {', '.join(SUPPORTED)}")
        attrs = _attributes(node)
        if op == "Gemm":
            x, w_name = node.input[0], node.input[1]
            if attrs.get("transA", 0):
                raise PecgenError(f"{path}: node '{label}': Gemm with transA is not supported")
            W = init[w_name]
            W = W if attrs.get("transB", 0) else W.T
            W = W * attrs.get("alpha", 1.0)
            b = init[node.input[2]] * attrs.get("beta", 1.0) if len(node.input) > 2 and node.input[2] else None
            layers.append(Layer("dense", (x,), node.output[0], W, b))
        elif op == "MatMul":
            x, w_name = node.input
            if w_name not in init:
                raise PecgenError(f"{path}: node '{label}': MatMul needs a constant right operand")
            layers.append(Layer("dense", (x,), node.output[0], init[w_name].T, None))
        elif op == "Add":
            a, b_ = node.input
            if b_ in init:
                layers.append(Layer("dense", (a,), node.output[0], None, init[b_].ravel()))
            else:
                layers.append(Layer("add", (a, b_), node.output[0]))
        else:
            layers.append(Layer(op.lower(), (node.input[0],), node.output[0]))
    return Network(g.input[0].name, width(g.input[0]), g.output[0].name, width(g.output[0]), tuple(layers),
                   tuple((m.key, m.value) for m in model.metadata_props))


def lower_network(net: Network, input_names: list[str], output_names: list[str],
                  intervals: dict[str, tuple[float, float]]) -> Graph:
    """The network as a straight-line IR graph (no loops): inputs are leaves, outputs named."""
    if len(input_names) != net.n_in or len(output_names) != net.n_out:
        raise PecgenError(f"the ONNX model maps {net.n_in} inputs to {net.n_out} outputs; "
                          f"pecgen expects {len(input_names)} -> {len(output_names)}")
    b = _Builder()
    tensors: dict[str, list[int]] = {net.input: [b.add(Node("input", name=n)) for n in input_names]}

    def const(v):
        return b.add(Node("const", value=float(v)))

    def need(name, layer):
        if name not in tensors:
            raise PecgenError(f"ONNX tensor '{name}' used by '{layer.output}' is not produced earlier")
        return tensors[name]

    def element(kind: str, k: int, i: int, build) -> int:
        """One output element of layer k, its nodes stamped with a stable name (dense0_3)."""
        b.binding = f"{kind}{k}_{i}"
        idx = build()
        b.binding = None
        if b.nodes[idx].op not in ("input", "const") and b.nodes[idx].name is None:
            b.nodes[idx] = evolve(b.nodes[idx], name=f"{kind}{k}_{i}")
        return idx

    def dense_row(x, row, bias):
        """One output of a dense layer: a dot over the whole input vector (weight tables and one
        multiply-accumulate kernel, not an immediate per weight), then the bias."""
        acc = b.add(Node("dot", tuple(x), weights=tuple(float(w) for w in row)))
        if bias is not None and bias != 0.0:
            acc = b.add(Node("add", (acc, const(bias))))
        return acc

    for k, layer in enumerate(net.layers):
        if layer.kind == "dense":
            x = need(layer.inputs[0], layer)
            if layer.W is None:                       # Add with a constant vector
                out = [element("bias", k, i, lambda xi=xi, bi=bi: b.add(Node("add", (xi, const(bi)))))
                       for i, (xi, bi) in enumerate(zip(x, layer.b))]
            else:
                if layer.W.shape[1] != len(x):
                    raise PecgenError(f"ONNX layer '{layer.output}': weight shape {layer.W.shape} "
                                      f"does not match its input width {len(x)}")
                out = [element("dense", k, i, lambda row=row, i=i: dense_row(
                    x, row, None if layer.b is None else layer.b[i])) for i, row in enumerate(layer.W)]
            tensors[layer.output] = out
        elif layer.kind == "add":
            x, y = need(layer.inputs[0], layer), need(layer.inputs[1], layer)
            tensors[layer.output] = [element("add", k, i, lambda p=p, q=q: b.add(Node("add", (p, q))))
                                     for i, (p, q) in enumerate(zip(x, y))]
        elif layer.kind == "tanh":
            tensors[layer.output] = [element("tanh", k, i, lambda xi=xi: b.add(Node("tanh", (xi,))))
                                     for i, xi in enumerate(need(layer.inputs[0], layer))]
        elif layer.kind == "relu":
            tensors[layer.output] = [element("relu", k, i, lambda xi=xi: b.add(Node("max", (xi, const(0.0)))))
                                     for i, xi in enumerate(need(layer.inputs[0], layer))]
    outs = need(net.output, Layer("", (), net.output))
    g = Graph(tuple(b.nodes), {name: idx for name, idx in zip(output_names, outs)}, {}, (), {}, dict(intervals))
    return cse(fold_constants(g))
