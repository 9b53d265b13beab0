"""The compiler's stages joined: spec -> step program -> IR (passes) -> C files."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import emit, harden, ir, model, ranges
from .pinn_codegen import CompiledPinn, compile_pinn
from .spec import Spec
from .staging import staged_folder


@dataclass(frozen=True)
class Compiled:
    spec: Spec
    program: model.StepProgram
    graph: ir.Graph          # analysed: every node has interval, Q format and error bound
    files: dict[str, str]    # firmware sources, name -> text
    pinn: CompiledPinn | None = None      # the PINN estimator, where the spec enables it


def compile_spec(spec: Spec, with_pinn: bool = True) -> Compiled:
    """The controller step, and (``pinn.enabled``) the PINN estimator from its ONNX model."""
    prog = model.build_step(spec)
    graph = harden.apply(ranges.analyse(ir.compile_graph(prog)))
    files = emit.render(spec, graph)
    pinn = None
    if with_pinn and spec.pinn is not None and spec.pinn.enabled:
        param_q = {n.name: n.q for n in graph.nodes if n.op == "param"}
        pinn = compile_pinn(spec, param_q=param_q or None)
        files.update(pinn.files)
    return Compiled(spec, prog, graph, emit.with_runtime(files), pinn)


def default_outdir(spec: Spec) -> Path:
    return Path("generated") / spec.name


def write_files(files: dict[str, str], outdir: Path) -> list[Path]:
    """Write the files all or nothing (codegen.staging); a file whose bytes are unchanged is
    not touched."""
    with staged_folder(outdir) as stage:
        for name in sorted(files):
            (stage / name).write_bytes(files[name].encode())
    return [outdir / name for name in sorted(files)]
