"""The windowed identifier's network (issue 12, pinn/identifier.py) compiled to fixed-point C
through the same ONNX reader, IR, range analysis, printer and emulator as the PINN.

Input: the window's features (its ONNX metadata names them and gives each one's range over
the training windows; the C saturates each feature to that range, so range analysis holds).
Output: ln(theta / theta_0) and ln sigma for L, C, R, R_L, R_C (contract.IDENTIFIER_OUTPUTS).
The features themselves (means, slopes, the physics guesses: divisions, a square root and
logarithms) are compiled by codegen/estimators/identifier_features.py, from the window's sums."""
from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen import __version__
from codegen.core import contract
from codegen.core.ir import LEAF_OPS, Graph, Node, _Builder, hoist
from codegen.emit import printer as emit
from codegen.errors import PecgenError
from codegen.estimators.identifier_features import FeatureFormats
from codegen.estimators.onnx_import import Network, read_onnx
from codegen.estimators.pinn import emulate, network_graph, outputs_q, quantise_inputs, reader_of_estimate
from codegen.fxp import fixed as F
from codegen.fxp import harden
from codegen.fxp.ranges import analyse
from codegen.spec.schema import Spec

OUTPUTS = contract.IDENTIFIER_OUTPUTS


@dataclass(frozen=True)
class CompiledIdentifier:
    net: Network
    graph: Graph
    files: dict[str, str]
    feature_names: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    features: "FeatureFormats | None" = None   # its features' C (codegen/estimators/identifier_features.py), once the step's
                                               # input formats are known (codegen.pipeline)
    take: "Graph | None" = None                # the gate and hand-over <name>_ident_take (:func:`with_take`)
    take_q: int | None = None                  # the IQ format of the step's T_s/L it writes
    exp_error: float = 0.0                     # the hand-over's truncation bound, relative (:func:`take_graph`)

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


# --- the gate and the hand-over to the step (issue 12, item 3) ----------------------------------
TAKE_INPUTS = ("ln_L", "ln_sigma_L")     # what the hand-over reads of the network's outputs
EXP_TRUNCATION = 2.0 ** -32              # the exponential's series is cut where its remainder is below this


def series_remainder(r: float, n: int) -> float:
    """A bound on |e^y - sum_{k<=n} y^k/k!| / e^y over |y| <= r: the Lagrange remainder
    r^(n+1)/(n+1)! e^r, relative to e^-r at the worst."""
    return r ** (n + 1) / math.factorial(n + 1) * math.exp(2 * r)


def exp_terms(r: float) -> int:
    """The degree n of the Taylor series of e^y whose relative remainder over |y| <= r is at
    most 2^-32 (:func:`series_remainder`)."""
    n = 1
    while series_remainder(r, n) > EXP_TRUNCATION:
        n += 1
    return n


def take_graph(spec: Spec, net: Graph) -> tuple[Graph, float]:
    """The gate and the hand-over of L (contract.IDENTIFIER_GATE; pinn/online.py takes only L):
    ``take`` = 1 where ln sigma_L <= ln of the gate's threshold, and ``TsL`` = T_s / L with
    L = L_0 e^(ln L / L_0), the estimate saturated first to the spec's drift range (as
    <name>_params_from_pinn saturates the PINN's); T_s / L_0 e^(-x) by Horner's rule on the
    series of degree :func:`exp_terms`, so no division and no library call. The inputs carry
    the network outputs' intervals. Returns the analysed graph and the series' bound on
    |TsL - T_s/L| relative to T_s/L (the graph's running error bound comes on top)."""
    c = spec.converter
    lo, hi = contract.drift_ranges(spec)["L"]
    x_lo, x_hi = math.log(lo / c.L), math.log(hi / c.L)
    r = max(abs(x_lo), abs(x_hi))
    n = exp_terms(r)
    b = _Builder()
    leaf = {k: b.add(Node("input", name=k)) for k in TAKE_INPUTS}
    b.binding = "take"
    limit = b.add(Node("const", value=math.log(contract.IDENTIFIER_GATE["L"]), label="ln sigma_L gate"))
    take = b.add(Node("ge", (limit, leaf["ln_sigma_L"]), name="take"))
    b.binding = "TsL"
    x = b.add(Node("sat", (leaf["ln_L"],), lo=x_lo, hi=x_hi, name="ln_L_sat"))
    y = b.add(Node("neg", (x,), name="minus_ln_L"))
    p = b.add(Node("const", value=1.0 / math.factorial(n), label=f"1/{n}!"))
    for k in range(n - 1, -1, -1):                     # e^y = 1 + y (1 + y/2 (1 + y/3 (...)))
        p = b.add(Node("add", (b.add(Node("mul", (p, y))), b.add(Node("const", value=1.0 / math.factorial(k),
                                                                        label=f"1/{k}!")))))
    TsL = b.add(Node("mul", (b.add(Node("const", value=spec.T_s / c.L, label="T_s/L_0")), p), name="TsL_series"))
    # within the range the step's analysis gave params.TsL (T_s over the drift range), rounding included
    TsL = b.add(Node("sat", (TsL,), lo=spec.T_s / hi, hi=spec.T_s / lo, name="TsL_ident"))
    intervals = {k: net.nodes[net.prologue_out[k]].interval for k in TAKE_INPUTS}
    docs = {"take": f"the gate: sigma_L at most {contract.IDENTIFIER_GATE['L']:g} (issue 12)",
            "TsL": f"T_s/L = (T_s/L_0) e^-(ln L/L_0), ln L/L_0 saturated to the drift range; its series to degree {n}"}
    g = Graph(tuple(b.nodes), {"take": take, "TsL": TsL}, {}, (), {}, intervals, docs)
    return harden.apply(analyse(hoist(g))), series_remainder(r, n)


def take_inputs(ci: CompiledIdentifier, estimate: np.ndarray) -> np.ndarray:
    """The network's int32 outputs (one row per window) as <name>_ident_take's inputs: ln L and
    ln sigma_L, each aligned to its leaf's IQ format as the C aligns it."""
    cols = []
    for k in TAKE_INPUTS:
        qf = ci.graph.nodes[ci.graph.prologue_out[k]].q
        qt = next(n.q for n in ci.take.nodes if n.op == "input" and n.name == k)
        x = np.asarray(estimate[:, OUTPUTS.index(k)], dtype=np.int64)
        if qf < qt:
            raise PecgenError(f"the hand-over's {k} is finer than the network's output (IQ{qt} > IQ{qf})")
        cols.append(x >> (qf - qt))
    return np.stack(cols, axis=1)


def run_take(ci: CompiledIdentifier, estimate: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bit-exact evaluation of <name>_ident_take on the network's int32 outputs: (taken 0/1,
    T_s/L in the step's IQ format where taken, its running error bound in SI)."""
    vals, errs = emulate(ci.take, TAKE_INPUTS, ("take", "TsL"), take_inputs(ci, estimate))
    q = ci.take.nodes[ci.take.prologue_out["TsL"]].q
    TsL = F.align(vals[:, 1], q, ci.take_q)
    return (vals[:, 0] != 0).astype(int), TsL, errs[:, 1]


def with_take(spec: Spec, ci: CompiledIdentifier, path: Path, param_q: dict[str, int]) -> CompiledIdentifier:
    """``ci`` with its hand-over ``<name>_ident_take`` where the step takes T_s/L as a parameter
    (``param_q``, the params struct's IQ formats), its files rendered again."""
    if "TsL" not in param_q:
        return ci
    g, bound = take_graph(spec, ci.graph)
    ci = dataclasses.replace(ci, take=g, take_q=param_q["TsL"], exp_error=bound)
    files = render(spec, ci.graph, path, list(ci.feature_names), ci.net.parameters, ci)
    return dataclasses.replace(ci, files=files)


def _take_lines(net: Graph, ci: CompiledIdentifier) -> list[str]:
    """The statements of <name>_ident_take(TsL, estimate)."""
    g = ci.take
    pr, lines = reader_of_estimate(net, g, TAKE_INPUTS, OUTPUTS)
    t = g.nodes[g.prologue_out["TsL"]]
    lines += [f"if ({pr.ref(g.prologue_out['take'])} != 0) {{",
              f"    *TsL = {pr.aligned(pr.ref(g.prologue_out['TsL']), t.q, ci.take_q)};   /* IQ{ci.take_q} */",
              "    taken = 1;", "}"]
    return lines


def render(spec: Spec, g: Graph, path: Path, names: list[str], n_params: int,
           ci: CompiledIdentifier | None = None) -> dict[str, str]:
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
                        for k, o in enumerate(OUTPUTS)],
               take=_take_lines(g, ci) if ci is not None and ci.take is not None else [],
               take_q=ci.take_q if ci is not None else None,
               gate=contract.IDENTIFIER_GATE["L"],
               exp_error=f"{ci.exp_error:.1e}" if ci is not None else "")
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


class HostIdentifier:
    """The identifier's generated C as CPU2 runs it, built for the host and loaded with ctypes:
    ``<name>_ident_observe`` (its features), ``<name>_identifier`` (its network) and, where the
    step takes T_s/L, ``<name>_ident_take`` (the gate and the hand-over). ``comp`` a
    codegen.pipeline.Compiled with an identifier and its features."""

    def __init__(self, comp):
        import tempfile

        from codegen.emit.gcc import compile_c
        from codegen.estimators.identifier_features import CFeatures
        ci = comp.identifier
        if ci is None or ci.features is None:
            raise PecgenError("the spec compiles no identifier; fix: add pinn.identifier and pecgen train SPEC "
                              "--identifier")
        name = comp.spec.c_prefix
        self._tmp = tempfile.TemporaryDirectory(prefix="pecgen-ident-")
        d = Path(self._tmp.name)
        for file, text in comp.files.items():
            if "/" not in file:
                (d / file).write_text(text)
        lib = ctypes.CDLL(str(compile_c([d / f"{name}_ident_features.c", d / f"{name}_identifier.c"],
                                        d / "libidentchain.so")))
        self.features = CFeatures(lib, name, len(ci.feature_names))
        n_out = len(OUTPUTS)
        self._net = getattr(lib, f"{name}_identifier")
        self._net.argtypes = [ctypes.POINTER(ctypes.c_int32 * len(ci.feature_names)),
                              ctypes.POINTER(ctypes.c_int32 * n_out)]
        self._out = (ctypes.c_int32 * n_out)()
        self._take = None
        if ci.take is not None:
            self._take = getattr(lib, f"{name}_ident_take")
            self._take.argtypes = [ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_int32 * n_out)]
            self._take.restype = ctypes.c_int16
        self._TsL = ctypes.c_int32()

    def observe(self, i_L, v_o, v_in: int, n_on: int, period: int) -> list[int] | None:
        """One read, ints in the step's IQ formats: the network's int32 outputs where it closed a
        window, else None."""
        feats = self.features.observe(i_L, v_o, v_in, n_on, period)
        if feats is None:
            return None
        self.last_features = feats           # the network's inputs, in their IQ formats (input_q)
        self._net(ctypes.byref((ctypes.c_int32 * len(feats))(*feats)), ctypes.byref(self._out))
        return list(self._out)

    def take(self, estimate: list[int], TsL: int) -> tuple[bool, int]:
        """``<name>_ident_take`` on the network's outputs: (taken, the T_s/L it leaves, ``TsL``
        where it did not take)."""
        self._TsL.value = TsL
        took = self._take(ctypes.byref(self._TsL), ctypes.byref((ctypes.c_int32 * len(estimate))(*estimate)))
        return bool(took), int(self._TsL.value)
