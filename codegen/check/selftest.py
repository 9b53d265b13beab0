"""The on-target self-test: test vectors as a C header with a checking function."""
from __future__ import annotations

from pathlib import Path

from codegen import __version__
from codegen.check.verify import emulate, make_vectors, run_c
from codegen.core import contract
from codegen.emit import printer as emit
from codegen.pipeline import Compiled


def write_selftest_header(comp: Compiled, n: int, path: Path, seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_selftest_header(comp, n, path.name, seed))
    return path


def render_selftest_header(comp: Compiled, n: int, file_name: str, seed: int = 0) -> str:
    """The header's text: ``n`` vectors (seeded) with their expected outputs and next state:
    the emulator's; with a rate split (the check runs <spec>_update, then <spec>_step) the host
    build's, which `pecgen verify` proves bit-exact with the emulator."""
    import numpy as np
    vec = make_vectors(comp, n, seed)
    g = comp.c_graph
    if g.update is not None:
        expected = run_c(comp, vec)
    else:
        expected, _, _ = emulate(comp, vec)
    ins, state, outs = emit.interface(g)
    zeros = np.zeros(n, dtype=np.int64)      # params the update computes start as 0, as in verify

    fmt = g.number_format
    value_t = fmt.c_type(contract.VALUE)       # every field travels as a value (a flag or index is exact in it)

    def rows(fields, source):
        return [", ".join(fmt.c_literal(source.get(f.name, zeros)[i].item()) for f in fields) for i in range(n)]
    ctx = emit.context(comp.spec, g)
    text = emit.template_env().get_template("selftest.h.j2").render(
        elem_t=value_t, values_doc=fmt.vectors_doc.format(name=ctx["name"]),
        name=ctx["name"], NAME=ctx["NAME"], file_name=file_name, version=__version__, spec_sha=ctx["spec_sha"], seed=seed, n=n,
        in_fields=ctx["in_fields"], state_fields=ctx["state_fields"], out_fields=ctx["out_fields"],
        param_fields=ctx["param_fields"], rows_params=rows(emit.param_fields(g), vec.ints), update=g.update is not None,
        rows_in=rows(ins, vec.ints), rows_state=rows(state, vec.ints), rows_out=rows(outs, expected),
        rows_next=rows(state, {f.name: expected[f"next_{f.name}"] for f in state}),
    )
    return text
