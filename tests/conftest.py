from pathlib import Path

import pytest
import yaml

from codegen.pipeline import compile_spec
from codegen.spec.parse import load_spec, parse_spec

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


@pytest.fixture(scope="session")
def spec():
    return load_spec(SPEC)


@pytest.fixture(scope="session")
def comp(spec):
    return compile_spec(spec)


def edited_spec(**edits):
    """The shipped spec with fields replaced: ``sampling__f_s="400 kHz"`` sets sampling.f_s
    (a missing section on the way is created); a value of None removes the field."""
    data = yaml.safe_load(SPEC.read_text())
    for path, value in edits.items():
        d = data
        keys = path.split("__")
        for k in keys[:-1]:
            d = d.setdefault(k, {})
        if value is None:
            d.pop(keys[-1], None)
        else:
            d[keys[-1]] = value
    return parse_spec(data, spec_dir=str(SPEC.parent))


def pecgen_new(out: Path, capsys, *flags: str):
    """`pecgen new --vin 5V --vout 12V --power 10W <flags> -o out --json`: its JSON line and the
    spec it wrote, loaded."""
    import json

    from pecgen.cli import main
    assert main(["new", "--vin", "5V", "--vout", "12V", "--power", "10W", *flags, "-o", str(out), "--json"]) == 0
    return json.loads(capsys.readouterr().out), load_spec(out)


def mean_ripple(comp, scenario: str, seeds=(0, 1)) -> float:
    """The generated step's v_o ripple (pp, V) on ``scenario``, non-adaptive, the mean over
    ADC noise seeds (one FCS-MPC run is one dither pattern)."""
    import numpy as np

    from sim.controllers import GeneratedMPC
    from sim.loop import run, with_adc_seed
    from sim.metrics import metrics
    out = []
    for k in seeds:
        s = with_adc_seed(comp.spec, k)
        out.append(metrics(s, run(s, s.scenario(scenario), GeneratedMPC(comp, adaptive=False)))["ripple_pp_v"])
    return float(np.mean(out))


def c_network(spec, files: dict, name: str, n_out: int, workdir: Path):
    """A generated network function ``<spec>_<name>(const int32_t in[], int32_t out[n_out])``
    compiled with the project's warning set, loaded, and wrapped: rows of ints in, ints out."""
    import ctypes

    import numpy as np

    from codegen.emit.gcc import compile_c
    files = dict(files)
    files["pecgen_iq.h"] = (ROOT / "generated" / spec.name / "pecgen_iq.h").read_text()
    for k, v in files.items():
        (workdir / k).write_text(v)
    lib = ctypes.CDLL(str(compile_c([workdir / f"{spec.name}_{name}.c"], workdir / f"lib{name}.so")))
    fn = getattr(lib, f"{spec.name}_{name}")
    fn.argtypes = [ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_int32)]

    def run(ints):
        out = np.zeros((len(ints), n_out), dtype=np.int32)
        for k, row in enumerate(ints.astype(np.int32)):
            o = np.zeros(n_out, dtype=np.int32)
            fn(row.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), o.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)))
            out[k] = o
        return out.astype(np.int64)
    return run
