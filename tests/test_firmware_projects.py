"""The firmware's two build descriptions (issue 42): the CCS .projectspec and the CMake build
list the same sources per image, from one list (codegen.targets.c28x.firmware.image_sources),
and every function an image's sources call is defined in that image or in driverlib. There is
no cl2000 here: what CMake does with it is checked with a stand-in compiler."""
import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from codegen.emit.gcc import CFLAGS
from codegen.targets.c28x import firmware

from .conftest import ROOT

FAKE = ROOT / "firmware" / "host" / "driverlib"
LIBC = {"memcpy", "memset", "memcmp"}


@pytest.fixture(scope="module")
def tree(comp, tmp_path_factory):
    """The shipped spec's generated files, written out."""
    out = tmp_path_factory.mktemp("fw")
    files = dict(comp.files)
    files.update(firmware.render_firmware(comp))
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    return out


def _projectspec(tree: Path, name: str) -> dict[str, set[str]]:
    root = ET.parse(tree / "firmware" / f"{name}.projectspec").getroot()
    out = {}
    for proj in root.iter("project"):
        paths = [f.get("path") for f in proj.iter("file")]
        out[proj.get("name").removeprefix(f"{name}_")] = {
            p for p in paths if not p.startswith("C2000WARE_ROOT/") and p.endswith(".c")}
    return out


def _cmake(tree: Path, name: str) -> dict[str, set[str]]:
    text = (tree / "firmware" / "CMakeLists.txt").read_text()
    out = {}
    for image, body in re.findall(rf"add_executable\({name}_(\w+)\s+([^)]*)\)", text):
        out[image] = {t.replace("${GEN}/", "../") for t in body.split() if t.endswith(".c")}
    return out


def _expected(comp) -> dict[str, set[str]]:
    return {img: set(src["firmware"]) | {f"../{f}" for f in src["generated"]}
            for img, src in firmware.image_sources(comp).items()}


def test_both_project_descriptions_list_each_images_sources_alike(comp, tree):
    name = comp.spec.c_prefix
    want = _expected(comp)
    assert _projectspec(tree, name) == want
    assert _cmake(tree, name) == want
    assert {f"../{name}_identifier.c", f"../{name}_ident_features.c"} <= want["cpu2"]    # the omission


def _symbols(obj: Path) -> tuple[set[str], set[str]]:
    """(defined, undefined) external symbols of an object file (nm)."""
    res = subprocess.run(["nm", "-g", str(obj)], capture_output=True, text=True, check=True)
    defined, undefined = set(), set()
    for line in res.stdout.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == "U":
            undefined.add(parts[1])
        elif len(parts) == 3 and parts[1] in "TDBRC":
            defined.add(parts[2])
    return defined, undefined


def _compile(src: Path, out: Path, tree: Path) -> Path:
    obj = out / (src.name + ".o")
    subprocess.run(["gcc", *[f for f in CFLAGS if f != "-Werror"], "-fno-pic", "-c", "-I", str(tree), "-I", str(tree / "firmware"),
                    "-I", str(FAKE), "-o", str(obj), str(src)], check=True, capture_output=True, text=True)
    return obj


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs binutils' nm (make test installs it)")
def test_every_function_an_image_calls_is_defined_in_it(comp, tree, tmp_path):
    # what the chip's libraries provide: the functions driverlib.h and device.h declare (the
    # fake's stand-ins for C2000Ware's; fake_control.h's test controls are not among them)
    api = {m for h in ("driverlib.h", "device.h") for m in re.findall(r"\b(\w+)\s*\(", (FAKE / h).read_text())}
    driverlib = _symbols(_compile(FAKE / "fake_driverlib.c", tmp_path, tree))[0] & api
    for image, src in firmware.image_sources(comp).items():
        objs = [_compile(tree / "firmware" / f, tmp_path, tree) for f in src["firmware"]] + \
               [_compile(tree / f, tmp_path, tree) for f in src["generated"]]
        defined, undefined = set(), set()
        for o in objs:
            d, u = _symbols(o)
            defined |= d
            undefined |= u
        missing = undefined - defined - driverlib - LIBC
        assert not missing, f"{image}: called but not defined in the image: {sorted(missing)}"


def test_the_symbol_check_would_catch_a_missing_source(comp, tree, tmp_path):
    """CPU2 without the identifier's sources (the .projectspec before issue 42) calls what no
    source of it defines."""
    src = firmware.image_sources(comp)["cpu2"]
    objs = [_compile(tree / "firmware" / f, tmp_path, tree) for f in src["firmware"]]
    objs += [_compile(tree / f, tmp_path, tree) for f in src["generated"] if "ident" not in f]
    defined = set().union(*(_symbols(o)[0] for o in objs))
    undefined = set().union(*(_symbols(o)[1] for o in objs))
    assert any("identifier" in s for s in undefined - defined)


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake (make test installs it)")
def test_cmake_builds_the_assembly_and_takes_c2000ware_root_from_the_environment(comp, tree, tmp_path):
    """With a stand-in cl2000 on PATH (the real one is TI's), CMake configures, each image
    assembles F2837xD_CodeStartBranch.asm, and C2000WARE_ROOT may come from the environment;
    without it, or pointing elsewhere, the message says what to set."""
    bindir, c2k = tmp_path / "bin", tmp_path / "C2000Ware"
    bindir.mkdir()
    (bindir / "cl2000").write_text("#!/bin/sh\necho 'TMS320C2000 C/C++ Compiler v22.6.1.LTS'\n")
    (bindir / "cl2000").chmod(0o755)
    for f in ("driverlib/f2837xd/driverlib/driverlib.h", "driverlib/f2837xd/driverlib/adc.c",
              "device_support/f2837xd/common/source/device.c",
              "device_support/f2837xd/common/source/F2837xD_CodeStartBranch.asm"):
        (c2k / f).parent.mkdir(parents=True, exist_ok=True)
        (c2k / f).write_text("")
    env = {**os.environ, "PATH": f"{bindir}:{os.environ['PATH']}"}
    name = comp.spec.c_prefix

    def configure(build: str, **extra):
        return subprocess.run(["cmake", "-S", str(tree / "firmware"), "-B", str(tmp_path / build)],
                              capture_output=True, text=True, env={**env, **extra})
    res = configure("ok", C2000WARE_ROOT=str(c2k))
    assert res.returncode == 0, res.stdout + res.stderr
    for image in firmware.image_sources(comp):
        make = (tmp_path / "ok" / "CMakeFiles" / f"{name}_{image}.dir" / "build.make").read_text()
        assert "F2837xD_CodeStartBranch.asm.obj:" in make, image
    missing = configure("none")
    assert missing.returncode != 0 and "C2000WARE_ROOT is not set" in missing.stderr
    wrong = configure("wrong", C2000WARE_ROOT=str(tmp_path))
    assert wrong.returncode != 0 and "holds no driverlib" in wrong.stderr


def test_the_target_configuration_names_the_launchpads_probe_and_chip(tree):
    root = ET.parse(tree / "firmware" / "launchxl_f28379d.ccxml").getroot()
    hrefs = {i.get("href") for i in root.iter("instance")}
    assert "connections/TIXDS100v2_Connection.xml" in hrefs and "devices/f28379d.xml" in hrefs
    assert "drivers/tixds100v2c28x.xml" in hrefs
