"""The windowed identifier's network (issue 12, pinn/identifier.py) compiled to fixed-point C
through the same ONNX reader, IR, range analysis, printer and emulator as the PINN.

Input: the window's features (its ONNX metadata names them and gives each one's range over
the training windows; the C saturates each feature to that range, so range analysis holds).
Output: ln(theta / theta_0) and ln sigma for L, C, R, R_L, R_C (contract.IDENTIFIER_OUTPUTS).
The features themselves (means, slopes, the physics guesses: divisions, a square root and
logarithms) are compiled by codegen/identifier_features.py, from the window's sums."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__, contract, emit
from .errors import PecgenError
from .identifier_features import FeatureFormats
from .ir import LEAF_OPS, Graph
from .onnx_import import Network, read_onnx
from .pinn_codegen import emulate, network_graph, outputs_q, quantise_inputs
from .spec import Spec

OUTPUTS = contract.IDENTIFIER_OUTPUTS


@dataclass(frozen=True)
class CompiledIdentifier:
    net: Network
    graph: Graph
    files: dict[str, str]
    feature_names: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    features: "FeatureFormats | None" = None   # its features' C (codegen/identifier_features.py), once the step's
                                               # input formats are known (codegen.pipeline)

    def input_q(self) -> dict[str, int]:
        """Each input, in order, with its IQ format."""
        q = {n.name: n.q for n in self.graph.nodes if n.op == "input"}
        return {n: q[n] for n in self.feature_names}


def feature_bounds(net: Network, path: Path) -> dict[str, tuple[float, float]]:
    """Each feature's training range from the model's metadata, widened by a quarter of its
    span on each side (a window a little outside what training saw is not clipped)."""
    raw = dict(net.metadata).get(contract.FEATURE_BOUNDS_KEY)
    if raw is None:
        raise PecgenError(f"{path}: the identifier records no feature ranges (trained before they were kept); "
                          "fix: pecgen train SPEC --identifier --force")
    out = {}
    for name, lo, hi in json.loads(raw):
        pad = 0.25 * (hi - lo) + 1e-9 * max(1.0, abs(lo), abs(hi))
        out[name] = (lo - pad, hi + pad)
    if len(out) != net.n_in:
        raise PecgenError(f"{path}: {len(out)} feature ranges for a network of {net.n_in} inputs; "
                          "fix: pecgen train SPEC --identifier --force")
    return out


def compile_identifier(spec: Spec, model_path: Path | None = None) -> CompiledIdentifier:
    """The identifier network's C, ``<name>_identifier(features, estimate)``."""
    path = Path(model_path or spec.pinn.identifier_path)
    if not path.exists():
        raise PecgenError(f"{path}: no identifier model; fix: pecgen train SPEC --identifier")
    net = read_onnx(path)
    trained_for = dict(net.metadata).get(contract.SPEC_HASH_KEY)
    if trained_for != contract.identifier_hash(spec):
        raise PecgenError(f"{path}: the identifier was trained for another design ({trained_for} != "
                          f"{contract.identifier_hash(spec)}); fix: pecgen train SPEC --identifier --force")
    bounds = feature_bounds(net, path)
    names = list(bounds)
    g = network_graph(net, names, OUTPUTS, bounds)
    return CompiledIdentifier(net, g, render(spec, g, path, names, net.parameters), tuple(names), bounds)


def render(spec: Spec, g: Graph, path: Path, names: list[str], n_params: int) -> dict[str, str]:
    pr = emit.CPrinter(g, inputs={n: f"features[{k}]" for k, n in enumerate(names)})
    q_in = {n.name: n.q for n in g.nodes if n.op == "input"}
    name = spec.c_prefix
    ctx = dict(name=name, NAME=name.upper(), version=__version__, spec_sha=spec.source_sha256[:16],
               model_name=path.name, model_sha=hashlib.sha256(path.read_bytes()).hexdigest()[:16],
               n_in=len(names), n_out=len(OUTPUTS), n_params=n_params,
               features=[f"{k:2d} {n}: IQ{q_in[n]}" for k, n in enumerate(names)],
               q_in=", ".join(str(q_in[n]) for n in names),
               q_out=", ".join(str(g.nodes[g.prologue_out[o]].q) for o in OUTPUTS),
               body=pr.block([i for i, n in enumerate(g.nodes) if n.op not in LEAF_OPS]),
               outputs=[f"estimate[{k}] = {pr.ref(g.prologue_out[o])};   /* {o}, IQ{g.nodes[g.prologue_out[o]].q} */"
                        for k, o in enumerate(OUTPUTS)])
    env = emit.template_env()
    return {f"{name}_identifier.h": env.get_template("identifier.h.j2").render(**ctx),
            f"{name}_identifier.c": env.get_template("identifier.c.j2").render(**ctx),
            "pecgen_tanh.h": emit.render_tanh()}


def quantise(ci: CompiledIdentifier, X: np.ndarray) -> np.ndarray:
    """Features (SI, one row per window) as the C's int32 inputs."""
    return quantise_inputs(ci.graph, ci.feature_names, X)


def run_emulator(ci: CompiledIdentifier, ints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bit-exact evaluation of the compiled network: (outputs as ints, running error bounds)."""
    return emulate(ci.graph, ci.feature_names, OUTPUTS, ints)


def output_q(ci: CompiledIdentifier) -> np.ndarray:
    return outputs_q(ci.graph, OUTPUTS)
