"""The PINN's ONNX model compiled to fixed-point C through the same IR, range analysis,
printer and emulator as the controller."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen import __version__
from codegen.core import contract
from codegen.core.emulator import run_straight
from codegen.core.ir import LEAF_OPS, Graph, Node, _Builder, dead_code, evolve, hoist
from codegen.emit import printer as emit
from codegen.errors import PecgenError
from codegen.estimators.onnx_import import Network, lower_network, read_onnx
from codegen.fxp import harden
from codegen.fxp.ranges import analyse
from codegen.spec.schema import Spec

OUTPUTS = contract.PINN_OUTPUTS
PSI = contract.PINN_ESTIMATES_USED


@dataclass(frozen=True)
class CompiledPinn:
    net: Network
    graph: Graph
    files: dict[str, str]
    input_names: tuple[str, ...]
    conversion: Graph | None = None


def window_names() -> list[str]:
    return contract.pinn_window_names()


def _saturated_inputs(g: Graph, bounds: dict[str, tuple[float, float]]) -> Graph:
    """Insert a saturation after every input leaf (the envelope holds inside the network)."""
    nodes = list(g.nodes)
    mapping = {}
    new: list[Node] = []
    for i, n in enumerate(nodes):
        if n.op == "input":
            new.append(n)
            leaf = len(new) - 1
            lo, hi = bounds[n.name]
            new.append(Node("sat", (leaf,), lo=lo, hi=hi, name=f"{n.name}_sat"))
            mapping[i] = len(new) - 1
        else:
            new.append(evolve(n, args=tuple(mapping[a] for a in n.args)))
            mapping[i] = len(new) - 1
    return dead_code(g.remap(new, mapping))


def window_bounds(spec: Spec) -> dict[str, tuple[float, float]]:
    """The envelope each window element is saturated to before the network sees it."""
    env, ctl = spec.envelope, spec.controller
    feat = {"i_L": env.i_L, "v_C": env.v_C, "u": (0.0, 1.0), "d": (min(ctl.duty_set), max(ctl.duty_set)),
            "v_in": env.V_in}
    return {n: feat[n.rsplit("_", 1)[0]] for n in window_names()}


def params_graph(spec: Spec, estimate_intervals: dict[str, tuple[float, float]]) -> Graph:
    """Estimate -> model coefficients (T_s/L, T_s/C, C/T_s, R_L, R_C), each estimate first
    saturated to the spec's drift range, so the step's range analysis holds. The inputs
    carry the PINN outputs' intervals (hence their Q formats)."""
    T = spec.T_s
    b = _Builder()
    sat = {}
    for k, (lo, hi) in contract.drift_ranges(spec).items():
        leaf = b.add(Node("input", name=k))
        sat[k] = b.add(Node("sat", (leaf,), lo=lo, hi=hi, name=f"{k}_sat"))
    Ts = b.add(Node("const", value=T, label="T_s"))
    out = {"TsL": b.add(Node("div", (Ts, sat["L"]), name="TsL")), "TsC": b.add(Node("div", (Ts, sat["C"]), name="TsC")),
           "CTs": b.add(Node("mul", (sat["C"], b.add(Node("const", value=1.0 / T, label="1/T_s"))), name="CTs")),
           "R_L_hat": sat["R_L"], "R_C_hat": sat["R_C"]}
    docs = {f"{k}_sat": f"estimate of {k} saturated to the spec's drift range" for k in sat}
    g = Graph(tuple(b.nodes), out, {}, (), {}, dict(estimate_intervals), docs)
    return harden.apply(analyse(hoist(g)))


def reader_of_estimate(net: Graph, g: Graph, names, outputs) -> tuple[emit.CPrinter, list[str]]:
    """A graph ``g`` whose inputs ``names`` are outputs of the network ``net`` (``estimate[k]``,
    k their index in ``outputs``): its printer, and the C statements that read each into
    ``est_<name>`` aligned to its leaf's format, then ``g``'s own statements."""
    pr = emit.CPrinter(g, inputs={k: f"est_{k}" for k in names})
    lines = []
    for k in names:
        leaf = next(n for n in g.nodes if n.op == "input" and n.name == k)
        src = net.nodes[net.prologue_out[k]]
        lines.append(f"const int32_t est_{k} = {pr.aligned(f'estimate[{list(outputs).index(k)}]', src.q, leaf.q)};")
    lines += pr.block([i for i, n in enumerate(g.nodes) if n.op not in LEAF_OPS], header=False)
    return pr, lines


def render_params_from_pinn(spec: Spec, pinn: Graph, conv: Graph, param_q: dict[str, int]) -> list[str]:
    """C statements of <name>_params_from_pinn(p, estimate)."""
    pr, lines = reader_of_estimate(pinn, conv, PSI, OUTPUTS)
    for name, idx in conv.prologue_out.items():
        lines.append(f"p->{name} = {pr.aligned(pr.ref(idx), conv.nodes[idx].q, param_q[name])};")
    return lines


def network_graph(net: Network, names: list[str], outputs, bounds: dict[str, tuple[float, float]]) -> Graph:
    """A network as the analysed, hardened IR: each input saturated to ``bounds`` first (its
    raw leaf may lie a quarter of the span and 1 beyond), the outputs named ``outputs``."""
    raw = {n: (lo - 0.25 * (hi - lo) - 1, hi + 0.25 * (hi - lo) + 1) for n, (lo, hi) in bounds.items()}
    g = lower_network(net, names, list(outputs), raw)
    return harden.apply(analyse(hoist(_saturated_inputs(g, bounds))))


def compile_pinn(spec: Spec, model_path: Path | None = None, param_q: dict[str, int] | None = None) -> CompiledPinn:
    """The network's C; with ``param_q`` (the step's coefficient Q formats) also the
    estimate -> coefficients conversion <name>_params_from_pinn."""
    path = Path(model_path or spec.pinn.model_path)
    net = read_onnx(path)
    trained_for = dict(net.metadata).get(contract.SPEC_HASH_KEY)
    if trained_for != contract.training_hash(spec):
        why = "it records no design" if trained_for is None else f"{trained_for} != {contract.training_hash(spec)}"
        raise PecgenError(f"{path}: the PINN was trained for another design ({why}); fix: pecgen train SPEC "
                          "(--force to replace the model), or restore the model that belongs to this spec")
    names = window_names()
    g = network_graph(net, names, OUTPUTS, window_bounds(spec))
    conv = None
    if param_q:
        conv = params_graph(spec, {k: g.nodes[g.prologue_out[k]].interval for k in PSI})
    files = render(spec, g, net, path, conv, param_q)
    return CompiledPinn(net, g, files, tuple(names), conv)


def render(spec: Spec, g: Graph, net: Network, path: Path, conv: Graph | None = None,
           param_q: dict[str, int] | None = None) -> dict[str, str]:
    names = window_names()
    pr = emit.CPrinter(g, inputs={n: f"window[{k}]" for k, n in enumerate(names)})
    q_in = {n.name: n.q for n in g.nodes if n.op == "input"}
    body = pr.block([i for i, n in enumerate(g.nodes) if n.op not in LEAF_OPS])
    outputs = [f"estimate[{k}] = {pr.ref(g.prologue_out[o])};   /* {o}, IQ{g.nodes[g.prologue_out[o]].q} */"
               for k, o in enumerate(OUTPUTS)]
    env = emit.template_env()
    name = spec.c_prefix
    ctx = dict(name=name, NAME=name.upper(), version=__version__, spec_sha=spec.source_sha256[:16],
               model_name=path.name, model_sha=hashlib.sha256(path.read_bytes()).hexdigest()[:16],
               n_in=len(names), n_out=len(OUTPUTS), n_params=net.parameters,
               q_in=", ".join(str(q_in[n]) for n in names),
               q_out=", ".join(str(g.nodes[g.prologue_out[o]].q) for o in OUTPUTS), body=body, outputs=outputs,
               conversion=render_params_from_pinn(spec, g, conv, param_q) if conv is not None else [])
    return {
        f"{name}_pinn.h": env.get_template("pinn.h.j2").render(**ctx),
        f"{name}_pinn.c": env.get_template("pinn.c.j2").render(**ctx),
        "pecgen_tanh.h": emit.render_tanh(),
    }


def quantise_inputs(g: Graph, names, X: np.ndarray) -> np.ndarray:
    """Real inputs (one row per call, columns in ``names``' order) as a network's int32 inputs."""
    q = {n.name: n.q for n in g.nodes if n.op == "input"}
    qs = np.array([q[n] for n in names])
    return np.clip(np.round(X * 2.0 ** qs), -(2 ** 31 - 1), 2 ** 31 - 1).astype(np.int64)


def emulate(g: Graph, names, outputs, ints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bit-exact evaluation of a compiled network: (outputs as ints, running error bounds)."""
    vals, errs = run_straight(g, {name: ints[:, k] for k, name in enumerate(names)})
    outs = [g.prologue_out[o] for o in outputs]
    return np.stack([vals[i] for i in outs], axis=1), np.stack([errs[i] for i in outs], axis=1)


def outputs_q(g: Graph, outputs) -> np.ndarray:
    return np.array([g.nodes[g.prologue_out[o]].q for o in outputs])


def run_emulator(cp: CompiledPinn, window_ints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bit-exact evaluation of the compiled PINN; returns (ints, running error bounds)."""
    return emulate(cp.graph, cp.input_names, OUTPUTS, window_ints)


def quantise_window(cp: CompiledPinn, window_si: np.ndarray) -> np.ndarray:
    return quantise_inputs(cp.graph, cp.input_names, window_si)


def output_q(cp: CompiledPinn) -> np.ndarray:
    return outputs_q(cp.graph, OUTPUTS)
