"""The on-target self-test: test vectors as a C header with a checking function."""
from __future__ import annotations

from pathlib import Path

from . import __version__, emit
from .pipeline import Compiled
from .verify import emulate, make_vectors


def write_selftest_header(comp: Compiled, n: int, path: Path, seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_selftest_header(comp, n, path.name, seed))
    return path


def render_selftest_header(comp: Compiled, n: int, file_name: str, seed: int = 0) -> str:
    """The header's text: ``n`` vectors (seeded) with the emulator's expected outputs."""
    vec = make_vectors(comp, n, seed)
    expected, _, _ = emulate(comp, vec)
    ins, state, outs = emit.interface(comp.graph)

    def rows(fields, source):
        return [", ".join(f"INT32_C({int(source[f.name][i])})" for f in fields) for i in range(n)]
    ctx = emit.context(comp.spec, comp.graph)
    text = emit.template_env().get_template("selftest.h.j2").render(
        name=ctx["name"], NAME=ctx["NAME"], file_name=file_name, version=__version__, spec_sha=ctx["spec_sha"], seed=seed, n=n,
        in_fields=ctx["in_fields"], state_fields=ctx["state_fields"], out_fields=ctx["out_fields"],
        param_fields=ctx["param_fields"], rows_params=rows(emit.param_fields(comp.graph), vec.ints),
        rows_in=rows(ins, vec.ints), rows_state=rows(state, vec.ints), rows_out=rows(outs, expected),
        rows_next=rows(state, {f.name: expected[f"next_{f.name}"] for f in state}),
    )
    return text
