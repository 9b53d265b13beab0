"""The compiler's stages joined: spec -> step program -> IR (passes) -> C files."""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

from codegen.core import ir, model, rates
from codegen.emit import printer as emit
from codegen.emit.staging import staged_folder
from codegen.errors import RangeError
from codegen.estimators import health as health_codegen
from codegen.estimators import identifier_features
from codegen.estimators.identifier import CompiledIdentifier, compile_identifier, with_take
from codegen.estimators.pinn import CompiledPinn, compile_pinn
from codegen.f32 import float32
from codegen.f32 import ranges as f32_ranges
from codegen.fxp import harden, qformat, ranges
from codegen.spec.schema import Spec

# the number formats a target may name (codegen.targets.<name>: number_formats), by name
NUMBER_FORMATS = {"q": qformat.Q, **{f.name: f for f in float32.FORMATS.values()}}


def number_format(spec: Spec):
    """The format the spec's target computes the step in: the first it names."""
    return NUMBER_FORMATS[spec.target.device.number_formats[0]]


@dataclass(frozen=True)
class Compiled:
    spec: Spec
    program: model.StepProgram
    graph: ir.Graph          # analysed: every node has interval, Q format and error bound
    files: dict[str, str]    # firmware sources, name -> text
    pinn: CompiledPinn | None = None      # the PINN estimator, where the spec enables it
    step_graph: ir.Graph | None = None    # what <spec>_step() computes: the graph, or with rates.update_every > 1
                                          # its fast part, the slow part attached as .update (codegen.core.rates)
    identifier: CompiledIdentifier | None = None   # the windowed identifier's network (pinn.identifier)
    health: health_codegen.HealthFormats | None = None   # the capacitor health monitor (health:)

    @property
    def c_graph(self) -> ir.Graph:
        """The graph whose leaves are the C interface (structs, harnesses, audit)."""
        return self.step_graph if self.step_graph is not None else self.graph


def identifier_runs(comp: Compiled) -> bool:
    """Whether CPU2 runs the windowed identifier (its features and its network): it reads the
    health monitor's four instants, so it needs the monitor (docs/pinn.md). Its estimates are
    published in <spec>_from_cpu2.ident; where the step takes T_s/L as a parameter,
    <spec>_ident_take hands a window's L over when its sigma passes the gate."""
    return comp.identifier is not None and comp.identifier.features is not None and comp.health is not None


def identifier_hands_over(comp: Compiled) -> bool:
    """Whether CPU2 hands the identifier's L to the step (<spec>_ident_take): it runs the
    identifier, and the step takes T_s/L as a parameter. Then only the identifier moves the
    step's parameters; the PINN's estimate is published, not applied (docs/pinn.md)."""
    return identifier_runs(comp) and comp.identifier.take is not None


MAX_COST_SHIFT = 40


def analysed_step(spec: Spec) -> tuple[model.StepProgram, ir.Graph]:
    """The step's program and its analysed, hardened graph. Eq. 27's arg-min does not change
    when every weight is multiplied by the same positive factor. Where the cost, or the
    locator's slope of it, would not fit 32 bits over the envelope (a design of hundreds of
    amperes: w_i (i_ref - i_L)^2 times the DCM slope's s^2), every weight is multiplied by
    2^-k, with k the bits range analysis says are missing. A power of two is exact in every Q
    format, so each cost node keeps its digits, one Q format finer per bit. k = 0 where the
    cost fits, so such a spec compiles as before. A node that does not shrink with the weights
    fails as it would without them.

    In float32 (the target's first format) the cost needs no scaling: float32's range analysis
    (codegen.f32.ranges) proves every node finite."""
    fmt = number_format(spec)
    if fmt is not qformat.Q:
        prog = model.build_step(spec, 0, delta_v=fmt.relative_resolution)
        return prog, f32_ranges.analyse(ir.compile_graph(prog), fmt)
    shift, last = 0, None
    while True:
        prog = model.build_step(spec, shift)
        try:
            return prog, harden.apply(ranges.analyse(ir.compile_graph(prog)))
        except RangeError as e:
            # the same node (its index moves as constants fold) just as far out: it does not scale
            unscaled = last is not None and _label(e.node) == _label(last.node) and e.excess_bits >= last.excess_bits
            if e.excess_bits is None or unscaled or shift + e.excess_bits > MAX_COST_SHIFT:
                raise
            shift, last = shift + e.excess_bits, e


def _label(node: str | None) -> str | None:
    """'node %392 (dJ_u1_0)' -> 'node (dJ_u1_0)'."""
    return re.sub(r"%\d+ ", "", node) if node else node


def compile_spec(spec: Spec, with_pinn: bool = True) -> Compiled:
    """The controller step, and (``pinn.enabled``) the PINN estimator from its ONNX model,
    and (``pinn.identifier``) the windowed identifier's network from its own."""
    prog, graph = analysed_step(spec)
    step = rates.split(graph, prog.slow_state, prog.update_owned).step if prog.update_every > 1 else None
    files = emit.render(spec, step or graph)
    if not graph.number_format.hosts_estimators:
        # the estimators' C is Q format on CPU2; handing their results to a float32 step is not
        # written yet (issue 38): such a step runs on its params (nominal, or what the caller writes)
        return Compiled(spec, prog, graph, emit.with_runtime(files), None, step, None, None)
    pinn = None
    if with_pinn and spec.pinn is not None and spec.pinn.enabled:
        param_q = {f.name: f.q for f in emit.param_fields(step or graph)}
        pinn = compile_pinn(spec, param_q=param_q or None)
        files.update(pinn.files)
    q_in = {f.name: f.q for f in emit.interface(step or graph)[0]}   # the step's input formats
    ident = None
    if (with_pinn and spec.pinn is not None and spec.pinn.enabled and spec.pinn.identifier is not None
            and spec.pinn.identifier.enabled):
        ident = compile_identifier(spec)
        ident = dataclasses.replace(ident, features=identifier_features.formats(spec, q_in, ident.input_q()))
        ident = with_take(spec, ident, Path(spec.pinn.identifier_path),
                          {f.name: f.q for f in emit.param_fields(step or graph)})
        files.update(ident.files)
        files.update(identifier_features.render(spec, ident.features))
    health = None
    if health_codegen.applies(spec):
        health = health_codegen.formats(spec, q_in["i_L"], q_in["v_C"])
        files.update(health_codegen.render(spec, health))
    return Compiled(spec, prog, graph, emit.with_runtime(files), pinn, step, ident, health)


def default_outdir(spec: Spec) -> Path:
    return Path("generated") / spec.name


def write_files(files: dict[str, str], outdir: Path) -> list[Path]:
    """Write the files all or nothing (codegen.emit.staging); a file whose bytes are unchanged is
    not touched."""
    with staged_folder(outdir) as stage:
        for name in sorted(files):
            (stage / name).parent.mkdir(parents=True, exist_ok=True)
            (stage / name).write_bytes(files[name].encode())
    return [outdir / name for name in sorted(files)]
