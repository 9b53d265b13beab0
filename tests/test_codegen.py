"""The generated C: byte-identical regeneration, warning-free builds, C28x data model."""
import os
import re
import shutil
import subprocess
import sys

import pytest

from codegen.check.selftest import write_selftest_header
from codegen.emit.gcc import CFLAGS

from .conftest import ROOT, SPEC

GEN = ROOT / "generated" / "pmlkboostevm"


def test_generated_matches_fresh_generation(comp):
    on_disk = {p.name: p.read_text() for p in GEN.iterdir() if p.suffix in (".c", ".h")}
    assert on_disk == comp.files, "generated/ is stale: run `make regen` and commit"


def test_generation_is_deterministic_across_processes(tmp_path):
    outs = []
    for seed in ("1", "12345"):
        out = tmp_path / seed
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run([sys.executable, "-m", "pecgen", "generate", str(SPEC), "-o", str(out)],
                       check=True, env=env, capture_output=True, cwd=ROOT)
        outs.append({str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()})
    assert outs[0] == outs[1]


def test_header_carries_version_and_spec_hash_but_no_timestamp(comp, spec):
    h = comp.files["pmlkboostevm.h"]
    assert "pecgen 0.1.0" in h and spec.source_sha256[:16] in h
    for text in comp.files.values():
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b|\d\d:\d\d:\d\d", text)


def compile_spec_files(tmp_path):
    """Copy the committed generated/ sources into tmp_path."""
    files = {p.name: p.read_text() for p in GEN.iterdir() if p.is_file()}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return files


def test_host_build_is_warning_free(tmp_path):
    compile_spec_files(tmp_path)
    for opt in ("-O0", "-O2"):
        res = subprocess.run(["gcc", *CFLAGS, opt, "-c", str(tmp_path / "pmlkboostevm.c"), "-o", str(tmp_path / "x.o")],
                             capture_output=True, text=True)
        assert res.returncode == 0 and res.stderr == "", res.stderr


def test_step_uses_c28x_safe_types_only():
    c = (GEN / "pmlkboostevm.c").read_text()
    h = (GEN / "pmlkboostevm.h").read_text()
    for text in (c, h):
        assert not re.search(r"\b(u?int8_t|float|double|malloc|calloc|free|while|goto)\b", text)
        assert not re.search(r"\b(unsigned|signed|short|long|int|char)\s+\w", text), "only <stdint.h> types"
    # no loop at all (unrolled), or only the bounded candidate loops: over D, or over the
    # structured solver's window of solver_window duties from j_lo
    loops = re.findall(r"for \((.*)\) \{", c)
    assert all(re.fullmatch(r"j = 0; j < PMLKBOOSTEVM_M; \+\+j|j = j_lo; j < \(j_lo \+ \d+\); \+\+j", lp)
               for lp in loops), loops


def test_loop_emission_is_warning_free_and_bit_exact(spec, comp, tmp_path):
    """The other emission mode (two bounded loops over D) from the same IR."""
    import dataclasses

    from codegen.check.verify import verify
    from codegen.emit import printer as emit
    from codegen.pipeline import Compiled
    looped = dataclasses.replace(spec, target=dataclasses.replace(spec.target, unroll=not spec.target.unroll))
    files = emit.with_runtime(emit.render(looped, comp.graph))
    c = files["pmlkboostevm.c"]
    loops = re.findall(r"for \(([^)]*)\)", c)
    assert (len(loops) == 2) != looped.target.unroll
    res = verify(Compiled(looped, comp.program, comp.graph, files), n=20_000, seed=5)
    assert res["mismatch_vs_emulator"] == 0 and res["mismatch_vs_float"] == 0


@pytest.mark.skipif(shutil.which("avr-gcc") is None or shutil.which("simavr") is None,
                    reason="needs gcc-avr and simavr (make test installs them)")
def test_16bit_int_target_runs_the_selftest(comp, tmp_path):
    """avr-gcc has a 16-bit int like the C28x: the step must compile warning-free and give
    the emulator's outputs bit for bit there too (run in simavr)."""
    compile_spec_files(tmp_path)
    write_selftest_header(comp, 24, tmp_path / "pmlkboostevm_vectors.h", seed=7)
    elf = tmp_path / "selftest.elf"
    flags = [f for f in CFLAGS if f not in ("-O2",)] + ["-Os", "-mmcu=atmega2560", f"-I{tmp_path}",
                                                         "-DVECTORS_H=\"pmlkboostevm_vectors.h\"",
                                                         "-DSELFTEST=pmlkboostevm_selftest"] 
    res = subprocess.run(["avr-gcc", *flags, "-o", str(elf), str(ROOT / "firmware" / "avr_selftest.c"),
                          str(tmp_path / "pmlkboostevm.c")], capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr == "", res.stderr
    run = subprocess.run(["simavr", "-m", "atmega2560", "-f", "16000000", str(elf)], capture_output=True,
                         text=True, timeout=120)
    out = run.stdout + run.stderr
    m = re.search(r"selftest failures=(-?\d+)", out)
    assert m, out
    assert m.group(1) == "0", out


def test_selftest_header_passes_on_host(comp, tmp_path):
    compile_spec_files(tmp_path)
    write_selftest_header(comp, 50, tmp_path / "pmlkboostevm_vectors.h", seed=3)
    main = tmp_path / "main.c"
    main.write_text('#include <stdio.h>\n#include "pmlkboostevm_vectors.h"\n'
                    'int main(void) { printf("%d\\n", (int)pmlkboostevm_selftest()); return 0; }\n')
    exe = tmp_path / "st"
    res = subprocess.run(["gcc", *CFLAGS, "-o", str(exe), str(main), str(tmp_path / "pmlkboostevm.c")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert subprocess.run([str(exe)], capture_output=True, text=True).stdout.strip() == "0"


def test_docs_are_rendered_from_the_model(spec):
    from codegen.emit.docs import render_model_md
    assert (ROOT / "docs" / "model.md").read_text() == render_model_md(spec), "run `make docs` and commit"


def test_optional_duty_change_penalty_compiles_and_verifies(tmp_path):
    """controller.weights.lambda_dd (off in the shipped spec) adds lambda_dd (d - d_prev)^2."""
    import yaml

    from codegen.check.verify import verify
    from codegen.pipeline import compile_spec
    from codegen.spec.parse import parse_spec
    data = yaml.safe_load(SPEC.read_text())
    data["controller"]["weights"]["lambda_dd"] = 0.5
    spec = parse_spec(data, spec_dir=str(SPEC.parent))
    comp = compile_spec(spec, with_pinn=False)
    J = next(b.expr for b in comp.program.candidates[1] if b.name == "J")
    assert any(str(sym) == "lambda_dd" for sym in J.free_symbols)
    res = verify(comp, n=5000, seed=9)
    assert res["mismatch_vs_emulator"] == 0 and res["mismatch_vs_float"] == 0 and res["bound_violations"] == 0
