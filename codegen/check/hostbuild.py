"""Host build of the generated C with gcc (-Werror and the project's warning set), loaded
back with ctypes, in the habit of CasADi's check_codegen."""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.emit import printer as emit
from codegen.emit.gcc import compile_c
from codegen.pipeline import Compiled


@dataclass
class HostController:
    """The generated step compiled for the host; ``batch`` runs it on many vectors."""
    lib: ctypes.CDLL
    name: str
    n_in: int
    n_state: int
    n_out: int
    in_names: list[str]
    state_names: list[str]
    out_names: list[str]
    param_names: list[str]

    def batch(self, inputs: np.ndarray, state: np.ndarray, params: np.ndarray | None = None):
        n = inputs.shape[0]
        inp = np.ascontiguousarray(inputs, dtype=np.int32)
        st = np.ascontiguousarray(state, dtype=np.int32)
        par = np.ascontiguousarray(params if params is not None else np.zeros((n, 1)), dtype=np.int32)
        out = np.zeros((n, self.n_out), dtype=np.int32)
        st_out = np.zeros((n, self.n_state), dtype=np.int32)
        par_out = np.zeros((n, max(1, len(self.param_names))), dtype=np.int32)
        p = ctypes.POINTER(ctypes.c_int32)
        getattr(self.lib, f"{self.name}_batch")(ctypes.c_int32(n), inp.ctypes.data_as(p), st.ctypes.data_as(p),
                                                par.ctypes.data_as(p), out.ctypes.data_as(p), st_out.ctypes.data_as(p),
                                                par_out.ctypes.data_as(p))
        self.params_out = par_out
        return out, st_out


def build_host(comp: Compiled, workdir: Path, extra_cflags: list[str] | None = None) -> HostController:
    """Write the firmware sources and the batch harness to ``workdir``, compile, load.
    ``extra_cflags``: e.g. the C28x branch of pecgen_iq.h against the intrinsics' host model."""
    workdir.mkdir(parents=True, exist_ok=True)
    for fname, text in comp.files.items():
        (workdir / fname).write_text(text)
    name = comp.spec.c_prefix
    harness = workdir / f"{name}_host_batch.c"
    harness.write_text(emit.render_host_batch(comp.spec, comp.c_graph))
    sources = [workdir / f"{name}.c", harness]
    for extra in (f"{name}_pinn.c", f"{name}_health.c"):
        if (workdir / extra).exists():
            sources.append(workdir / extra)
    lib_path = compile_c(sources, workdir / f"lib{name}.so", extra_cflags)
    ins, state, outs = emit.interface(comp.c_graph)
    return HostController(ctypes.CDLL(str(lib_path.resolve())), name, len(ins), len(state), len(outs),
                          [f.name for f in ins], [f.name for f in state], [f.name for f in outs],
                          [f.name for f in emit.param_fields(comp.c_graph)])
