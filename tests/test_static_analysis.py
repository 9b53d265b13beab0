"""Static analysis of every generated file: cppcheck (all checks) and gcc -fanalyzer clean.
(MISRA C:2012 through cppcheck's addon is not yet clean: see the reliability issue.)"""
import shutil
import subprocess

import pytest

from .conftest import ROOT

GEN = ROOT / "generated" / "pmlkboostevm"


@pytest.mark.slow
def test_cppcheck_all_checks_clean(tmp_path):
    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck is installed by `make test`")
    for f in GEN.iterdir():
        shutil.copy(f, tmp_path / f.name)
    # unusedFunction: the generated API (init, step, params_nominal, pinn, params_from_pinn) is
    # called by the firmware, which is not part of this translation-unit set
    res = subprocess.run(["cppcheck", "--enable=all", "--std=c99", "--quiet", "--error-exitcode=1",
                          "--suppress=missingIncludeSystem", "--suppress=unusedFunction", str(tmp_path)],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0 and res.stderr.strip() == "", res.stderr


@pytest.mark.slow
@pytest.mark.parametrize("source", ["pmlkboostevm.c", "pmlkboostevm_pinn.c"])
def test_gcc_analyzer_clean(source, tmp_path):
    res = subprocess.run(["gcc", "-std=c99", "-fanalyzer", "-Wall", "-Wextra", "-c", str(GEN / source),
                          "-o", str(tmp_path / "x.o")], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr
