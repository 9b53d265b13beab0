"""Static analysis of every generated file: cppcheck (all checks) and gcc -fanalyzer clean.
MISRA C:2012 through cppcheck's addon: only the deviations docs/misra-deviations.md documents."""
import re
import shutil
import subprocess

import pytest

from .conftest import ROOT

GEN = ROOT / "generated" / "pmlkboostevm"


@pytest.mark.slow
def test_cppcheck_all_checks_clean(tmp_path):
    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck is installed by `make test`")
    for f in (p for p in GEN.iterdir() if p.is_file()):     # the step and PINN (firmware/: test_firmware.py)
        shutil.copy(f, tmp_path / f.name)
    # unusedFunction: the generated API (init, step, params_nominal, pinn, params_from_pinn) is
    # called by the firmware, which is not part of this translation-unit set
    res = subprocess.run(["cppcheck", "--enable=all", "--std=c99", "--quiet", "--error-exitcode=1",
                          "--suppress=missingIncludeSystem", "--suppress=unusedFunction", str(tmp_path)],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0 and res.stderr.strip() == "", res.stderr


@pytest.mark.slow
@pytest.mark.parametrize("source", ["pmlkboostevm.c", "pmlkboostevm_pinn.c", "pmlkboostevm_identifier.c",
                                    "pmlkboostevm_health.c"])
def test_gcc_analyzer_clean(source, tmp_path):
    res = subprocess.run(["gcc", "-std=c99", "-fanalyzer", "-Wall", "-Wextra", "-c", str(GEN / source),
                          "-o", str(tmp_path / "x.o")], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr


def _documented_deviations() -> set[str]:
    text = (ROOT / "docs" / "misra-deviations.md").read_text()
    return set(re.findall(r"^\| (\d+\.\d+) \| (?:Required|Advisory) \|", text, flags=re.M))


@pytest.mark.slow
def test_misra_findings_are_only_the_documented_deviations(tmp_path):
    """cppcheck's MISRA C:2012 addon on every generated file: each finding's rule must be a
    deviation documented, with its reason, in docs/misra-deviations.md."""
    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck is installed by `make test`")
    for f in (p for p in GEN.iterdir() if p.is_file()):     # the step and PINN (firmware/: test_firmware.py)
        shutil.copy(f, tmp_path / f.name)
    res = subprocess.run(["cppcheck", "--addon=misra", "--std=c99", "--quiet", str(tmp_path)],
                         capture_output=True, text=True, timeout=900)
    found = re.findall(r"\[misra-c2012-(\d+\.\d+)\]", res.stderr)
    assert found, "the addon ran and reported nothing: check that it is installed"
    undocumented = sorted(set(found) - _documented_deviations())
    assert not undocumented, f"MISRA rules found but not documented as deviations: {undocumented}\n{res.stderr[:3000]}"
    # the rules fixed in the generator stay fixed
    assert not {"10.5", "10.8", "8.9", "10.7", "12.1"} & set(found)
