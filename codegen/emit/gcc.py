"""The host's gcc, as every check of generated C calls it: -Werror and the project's warning
set (the habit of CasADi's check_codegen), a shared object ctypes can load, and a failure
that names gcc's first error line."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from codegen.errors import PecgenError

# -ffp-contract=off: no fused multiply-add (the F28379D's float units have none; docs/float32.md),
# -fexcess-precision=standard: every float operation rounded to float32, as the target rounds it
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wshadow", "-pedantic", "-Werror", "-O2",
          "-ffp-contract=off", "-fexcess-precision=standard", "-fno-fast-math"]


def compile_c(sources: list[Path], out: Path, extra: list[str] | None = None, cc: str = "gcc") -> Path:
    if shutil.which(cc) is None:
        raise PecgenError(f"{cc} not found: install it (Debian: apt-get install gcc)")
    cmd = [cc, *CFLAGS, *(extra or []), "-shared", "-fPIC", "-o", str(out), *map(str, sources)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise PecgenError(f"generated C failed to compile: {first_diagnostic(res.stderr)}\n" + res.stderr)
    return out


def first_diagnostic(stderr: str) -> str:
    """gcc's first error line (pecgen's errors are one line): not the 'In file included from'
    context that precedes it."""
    lines = stderr.strip().splitlines()
    return next((ln for ln in lines if "error:" in ln), lines[0] if lines else "")
