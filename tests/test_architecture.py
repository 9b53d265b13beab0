"""The package's shape: layers whose arrows point down, and an install that works without
the source tree."""
import ast
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from .conftest import ROOT, SPEC

# package -> the packages it may import (the compiler at the bottom, the app layer on top)
ALLOWED = {
    "codegen": {"codegen", "pecgen_templates"},
    "sim": {"codegen", "sim"},
    "pinn": {"codegen", "sim", "pinn"},
    "pecgen": {"codegen", "sim", "pinn", "pecgen"},
}
OURS = set(ALLOWED) | {"pecgen_templates"}


def _imports(path: Path) -> set[str]:
    """Top-level packages of ours that a module imports, anywhere in it (function-local too)."""
    tree = ast.parse(path.read_text())
    pkg = path.parent.name
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            found.add(pkg if node.level else (node.module or "").split(".")[0])
    return found & OURS


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_imports_only_point_down(package):
    bad = []
    for path in sorted((ROOT / package).glob("*.py")):
        if package == "codegen" and path.name == "__main__.py":
            continue        # `python -m codegen`: the entry point, which no module imports
        extra = _imports(path) - ALLOWED[package]
        if extra:
            bad.append(f"{path.relative_to(ROOT)} imports {sorted(extra)}")
    assert not bad, bad


def test_codegen_never_imports_sim_or_pinn():
    """The issue's wording, checked directly."""
    for path in (ROOT / "codegen").glob("*.py"):
        if path.name != "__main__.py":
            assert not _imports(path) & {"sim", "pinn", "pecgen"}, path


def test_layer_check_would_catch_an_upward_import(tmp_path):
    pkg = tmp_path / "codegen"
    pkg.mkdir()
    (pkg / "bad.py").write_text("def f():\n    from sim.plant import Plant\n    return Plant\n")
    assert _imports(pkg / "bad.py") - ALLOWED["codegen"] == {"sim"}


@pytest.mark.slow
def test_wheel_installs_and_generates_outside_the_source_tree(tmp_path):
    """Build the wheel, install it (without its dependencies) into a fresh virtual
    environment, and run `pecgen generate` from another directory. The dependencies
    (sympy, CasADi, ...) come from the project's environment through a .pth line, which
    adds that directory to sys.path without running its editable-install hook, so the
    source tree is not importable: only the wheel's files are."""
    wheels = tmp_path / "wheels"
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                          "-w", str(wheels), str(ROOT)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    wheel = next(wheels.glob("pecgen-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    res = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    (Path(site) / "project_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = subprocess.run([str(py), "-c", "import codegen, pecgen_templates; print(codegen.__file__); "
                            "print(pecgen_templates.__file__)"], capture_output=True, text=True, cwd=work, env=env)
    assert where.returncode == 0, where.stderr
    assert all(line.startswith(site) for line in where.stdout.split()), where.stdout
    out = work / "gen"
    res = subprocess.run([str(venv / "bin" / "pecgen"), "generate", str(SPEC), "-o", str(out)],
                         capture_output=True, text=True, cwd=work, env=env)
    assert res.returncode == 0, res.stderr
    gen = ROOT / "generated" / "pmlkboostevm"
    for f in (p for p in gen.rglob("*") if p.is_file()):          # the firmware/ tree included
        rel = f.relative_to(gen)
        assert (out / rel).read_bytes() == f.read_bytes(), rel
