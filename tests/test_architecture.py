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
PACKAGES = tuple(ALLOWED)

# The layers inside and across the packages, bottom first: a module imports its own layer or
# those below it, never one above (docs/architecture.md draws them). A pattern is a module
# name, or a prefix ending in ".": the first that matches a module places it. A target's
# folder holds its description (the targets layer, which the spec parser asks) and, in
# firmware.py and measure.py, its stages over compiled code (the backends layer).
LAYERS = [
    ("root", ["codegen", "codegen.errors"]),
    ("backends", ["codegen.targets.backends", "codegen.targets.*.firmware", "codegen.targets.*.measure"]),
    ("targets", ["codegen.targets."]),
    ("spec", ["codegen.spec."]),
    ("core", ["codegen.core."]),
    ("formats", ["codegen.fxp.", "codegen.f32."]),     # the number formats: Q format, float32
    ("emit", ["codegen.emit."]),
    ("estimators", ["codegen.estimators."]),
    ("pipeline", ["codegen.pipeline", "codegen.sampling"]),
    ("timing", ["codegen.timing."]),
    ("check", ["codegen.check."]),
    ("design", ["codegen.design."]),
    ("sim", ["sim."]),
    ("pinn", ["pinn."]),
    ("app", ["pecgen.", "codegen.__main__"]),
]
# bottom first (the "backends" entry is listed early only so that it matches before "targets.")
ORDER = ["root", "targets", "spec", "core", "formats", "emit", "estimators", "pipeline", "timing", "check",
         "backends", "design", "sim", "pinn", "app"]
MAX_MODULES = 16           # per folder
TARGET_NAMES = ("c28x", "c28x_fpu", "cla", "avr")    # the registry's (checked against it below)


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _layer(mod: str) -> str:
    for layer, patterns in LAYERS:
        for pat in patterns:
            if "*" in pat:
                head, tail = pat.split("*")
                if mod.startswith(head) and mod.endswith(tail) and mod[len(head):-len(tail)].count(".") == 0:
                    return layer
            elif pat.endswith("."):
                if mod == pat[:-1] or mod.startswith(pat):
                    return layer
            elif mod == pat:
                return layer
    raise AssertionError(f"{mod} is in no layer: add it to LAYERS")


def _edges(mod: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The modules of ours that ``mod`` imports, anywhere in it (inside functions too), and the
    packages whose __init__ that runs (those that do not contain ``mod`` itself)."""
    tree = ast.parse(path.read_text())
    pkg = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(pkg[:len(pkg) - node.level + 1]) if node.level else ""
            m = ".".join(x for x in (base, node.module or "") if x)
            targets = [f"{m}.{a.name}" if f"{m}.{a.name}" in mods else m for a in node.names]
        else:
            continue
        for t in targets:
            parts = t.split(".")
            for k in range(1, len(parts) + 1):       # importing a.b.c runs a's and a.b's __init__
                name = ".".join(parts[:k])
                if name in mods and name != mod and not (k < len(parts) and mod.startswith(name + ".")):
                    found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: _edges(m, p, mods) for m, p in mods.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), and self-imports."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph[v]:
                out.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _upward(graph: dict[str, set[str]]) -> list[str]:
    return [f"{m} ({_layer(m)}) imports {d} ({_layer(d)})" for m in sorted(graph) for d in sorted(graph[m])
            if ORDER.index(_layer(d)) > ORDER.index(_layer(m)) and m != "codegen.__main__"]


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
    for path in sorted((ROOT / package).rglob("*.py")):
        if package == "codegen" and path.name == "__main__.py":
            continue        # `python -m codegen`: the entry point, which no module imports
        top = {_module_name(path).split(".")[0] if n == path.parent.name else n for n in _imports(path)}
        extra = top - ALLOWED[package]
        if extra:
            bad.append(f"{path.relative_to(ROOT)} imports {sorted(extra)}")
    assert not bad, bad


def test_codegen_never_imports_sim_or_pinn():
    """The issue's wording, checked directly."""
    for path in (ROOT / "codegen").rglob("*.py"):
        if path.name != "__main__.py":
            assert not _imports(path) & {"sim", "pinn", "pecgen"}, path


def test_layer_check_would_catch_an_upward_import(tmp_path):
    pkg = tmp_path / "codegen"
    pkg.mkdir()
    (pkg / "bad.py").write_text("def f():\n    from sim.plant import Plant\n    return Plant\n")
    assert _imports(pkg / "bad.py") - ALLOWED["codegen"] == {"sim"}


def test_no_import_cycles_counting_imports_inside_functions():
    assert _cycles(_graph()) == []


def test_the_cycle_check_would_catch_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"a"}}) == [["a"]]


def test_every_module_has_a_layer_and_imports_point_down():
    graph = _graph()
    for m in graph:
        _layer(m)
    assert _upward(graph) == []


def test_the_layer_check_would_catch_an_upward_import_inside_codegen():
    assert _upward({"codegen.core.model": {"codegen.fxp.ranges"}, "codegen.fxp.ranges": set()}) == [
        "codegen.core.model (core) imports codegen.fxp.ranges (formats)"]
    assert _layer("codegen.targets.c28x.f28379d") == "targets"
    assert _layer("codegen.targets.c28x.firmware") == "backends"
    assert _layer("codegen.targets") == "targets"


def test_function_level_imports_count(tmp_path):
    (tmp_path / "codegen" / "x").mkdir(parents=True)
    f = tmp_path / "codegen" / "x" / "a.py"
    f.write_text("def g():\n    from codegen.x import b\n    from . import c\n    return b, c\n")
    mods = {"codegen.x.a": f, "codegen.x.b": f, "codegen.x.c": f, "codegen.x": f, "codegen": f}
    assert _edges("codegen.x.a", f, mods) == {"codegen.x.b", "codegen.x.c"}


def test_no_folder_holds_more_than_16_modules():
    big = {}
    for pkg in PACKAGES:
        for folder in [ROOT / pkg, *(p for p in (ROOT / pkg).rglob("*") if p.is_dir() and p.name != "__pycache__")]:
            n = sum(1 for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
            if n > MAX_MODULES:
                big[str(folder.relative_to(ROOT))] = n
    assert big == {}


def test_target_names_match_the_registry():
    from codegen import targets
    assert set(TARGET_NAMES) == set(targets.names())


def _target_name_uses(path: Path) -> list[str]:
    """Where a module outside codegen/targets/ tests a target's name or imports a target's own
    folder (f28379d, a target's firmware). A name tests when it is compared (also as a member
    of a tuple, list or set), passed to a call, used as a subscript or a dict key, or matched
    in a case; a docstring or help text that mentions one does not."""
    tree = ast.parse(path.read_text())
    out = []

    def named(n) -> bool:
        if isinstance(n, (ast.Tuple, ast.List, ast.Set)):
            return any(named(x) for x in n.elts)
        return isinstance(n, ast.Constant) and n.value in TARGET_NAMES
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare) and any(named(x) for x in [node.left, *node.comparators]):
            out.append(f"line {node.lineno}: compares a target's name")
        elif isinstance(node, ast.Call) and any(named(x) for x in [*node.args, *(k.value for k in node.keywords)]):
            out.append(f"line {node.lineno}: passes a target's name")
        elif isinstance(node, ast.Subscript) and named(node.slice):
            out.append(f"line {node.lineno}: indexes by a target's name")
        elif isinstance(node, ast.Dict) and any(k is not None and named(k) for k in node.keys):
            out.append(f"line {node.lineno}: keys a dict by a target's name")
        elif isinstance(node, ast.MatchValue) and named(node.value):
            out.append(f"line {node.lineno}: matches a target's name")
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [f"{node.module}.{a.name}" for a in node.names]
            for n in names:
                if "f28379d" in n or any(n.startswith(f"codegen.targets.{t}") for t in TARGET_NAMES):
                    out.append(f"line {node.lineno}: imports {n}")
    return out


def test_no_module_outside_targets_names_a_target():
    bad = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT)
            if rel.parts[:2] == ("codegen", "targets"):
                continue
            uses = _target_name_uses(path)
            if uses:
                bad[str(rel)] = uses
    assert bad == {}


def test_the_target_name_check_would_catch_one(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from codegen.targets.c28x import f28379d\n"
                 "def g(spec):\n    return spec.target.name != 'c28x'\n"
                 "def h(a):\n    return a(comp, 'avr')\n"
                 "def i(spec, R):\n    return spec.target.name in ('c28x', 'avr') or R['c28x'] or {'avr': 1}\n"
                 "def j(name):\n    match name:\n        case 'avr':\n            return 1\n"
                 "def k():\n    \"\"\"c28x in a docstring is prose\"\"\"\n    return 'the c28x target'\n")
    assert len(_target_name_uses(f)) == 7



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
