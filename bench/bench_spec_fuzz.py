"""Bad input, field by field (codegen/check/spec_fuzz.py): every field of a spec replaced in turn by
a value of the wrong kind, or left out, and `pecgen check` run on it: the loader, the design
rules and the step's compile. Every answer must be pecgen's one-line error (exit 2) or a
result (exit 0), never a traceback. Prints the mutations tried and each finding.

    python bench/bench_spec_fuzz.py [SPEC] [--json]

About 50 minutes for the shipped spec's 304 fields (3,541 mutations) on one core: most
mutations that load compile the step (not in `make bench`). Its first run found 19, in
converter.R_C, target.name and a scenario's plant_scale (with two more mutations per field)."""
from __future__ import annotations

import contextlib
import io
import shutil
import sys
import tempfile
from pathlib import Path

import yaml
from common import finish, parser
from tqdm import tqdm

from codegen.check import spec_fuzz
from pecgen.cli import main as pecgen


def run(spec_path: Path) -> dict:
    base = yaml.safe_load(spec_path.read_text())
    with tempfile.TemporaryDirectory(prefix="pecgen-spec-fuzz-") as tmp:
        d = Path(tmp)
        for f in spec_path.parent.iterdir():          # the models beside the spec (identifier/PINN paths)
            if f.suffix in (".onnx", ".json"):
                shutil.copy(f, d)
        target = d / spec_path.name

        def check(data: dict) -> None:
            target.write_text(yaml.safe_dump(data))
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
                rc = pecgen(["check", str(target)])
            if rc not in (0, 2) or (rc == 2 and len(err.getvalue().strip().splitlines()) != 1):
                raise RuntimeError(f"exit {rc}: {err.getvalue().strip()[:300]}")

        with tqdm(total=len(list(spec_fuzz.leaves(base))), unit="field", file=sys.stderr) as bar:
            tried, findings = spec_fuzz.fuzz(base, check, bar.update)
    return {"spec": str(spec_path), "fields": len(list(spec_fuzz.leaves(base))), "mutations": tried,
            "findings": findings}


def main() -> int:
    a = parser(__doc__).parse_args()
    r = run(Path(a.spec))

    def human(r):
        print(f"{r['spec']}: {r['fields']} fields, {r['mutations']} mutations through pecgen check: "
              f"{len(r['findings'])} findings")
        for f in r["findings"]:
            print("  " + f)
    finish(r, a.json, human)
    return 1 if r["findings"] else 0


if __name__ == "__main__":
    sys.exit(main())
