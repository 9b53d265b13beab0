"""Host build of the generated C with gcc (-Werror and the project's warning set), loaded
back with ctypes, in the habit of CasADi's check_codegen."""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.emit import printer as emit
from codegen.emit.gcc import compile_c
from codegen.errors import PecgenError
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
    floats: tuple[frozenset, frozenset, frozenset, frozenset] = (frozenset(),) * 4   # float fields: in, state, out, params

    def batch(self, inputs: np.ndarray, state: np.ndarray, params: np.ndarray | None = None):
        """Stored values in (ints, or float32 for a float field), the same out: a float field
        travels as its bits."""
        n = inputs.shape[0]
        f_in, f_st, f_out, f_par = self.floats
        inp = _to_words(inputs, self.in_names, f_in)
        st = _to_words(state, self.state_names, f_st)
        par = _to_words(params, self.param_names, f_par) if params is not None else np.zeros((n, 1), dtype=np.int32)
        out = np.zeros((n, self.n_out), dtype=np.int32)
        st_out = np.zeros((n, self.n_state), dtype=np.int32)
        par_out = np.zeros((n, max(1, len(self.param_names))), dtype=np.int32)
        p = ctypes.POINTER(ctypes.c_int32)
        getattr(self.lib, f"{self.name}_batch")(ctypes.c_int32(n), inp.ctypes.data_as(p), st.ctypes.data_as(p),
                                                par.ctypes.data_as(p), out.ctypes.data_as(p), st_out.ctypes.data_as(p),
                                                par_out.ctypes.data_as(p))
        self.params_out = _from_words(par_out, self.param_names, f_par)
        return _from_words(out, self.out_names, f_out), _from_words(st_out, self.state_names, f_st)


def _to_words(values: np.ndarray, names: list[str], floats: frozenset) -> np.ndarray:
    out = np.zeros((values.shape[0], max(1, len(names))), dtype=np.int32)
    for k, name in enumerate(names):
        col = values[:, k]
        out[:, k] = np.asarray(col, dtype=np.float32).view(np.int32) if name in floats else np.asarray(col).astype(np.int32)
    return out


def _from_words(words: np.ndarray, names: list[str], floats: frozenset) -> np.ndarray:
    """int32 words -> int64 columns, or float64 where a float field's bits are (every float32 exactly)."""
    if not floats:
        return words
    out = words.astype(np.float64)
    for k, name in enumerate(names):
        if name in floats:
            out[:, k] = np.ascontiguousarray(words[:, k]).view(np.float32)
    return out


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
    params = emit.param_fields(comp.c_graph)
    lib = ctypes.CDLL(str(lib_path.resolve()))
    floats = tuple(frozenset(f.name for f in fields if f.ctype == "float") for fields in (ins, state, outs, params))
    if any(floats) and not _host_fpenv(lib, name):
        raise PecgenError("this host cannot compute as the float target does (round to nearest even, denormals "
                          "flushed: MXCSR's FTZ and DAZ, an x86-64 host): the float C cannot be verified here")
    return HostController(lib, name, len(ins), len(state), len(outs),
                          [f.name for f in ins], [f.name for f in state], [f.name for f in outs],
                          [f.name for f in params], floats)


def _host_fpenv(lib: ctypes.CDLL, name: str) -> bool:
    """The harness's run-time check that MXCSR took the target's rules (codegen/f32/float32.py)."""
    fn = getattr(lib, f"{name}_host_fpenv")
    fn.restype = ctypes.c_int32
    return fn() == 1
