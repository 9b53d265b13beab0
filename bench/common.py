"""What every benchmark shares: the repository root on sys.path, and its command line
(a spec, default the shipped one, and --json for CI pipelines)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
SHIPPED_SPEC = ROOT / "spec" / "pmlkboostevm.yaml"


def parser(doc: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    ap.add_argument("spec", nargs="?", default=str(SHIPPED_SPEC), help="spec YAML (default: the shipped one)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    return ap


def finish(result: dict, as_json: bool, human) -> int:
    """Print the figures, as JSON (a figure that is undefined, e.g. a settling time of a run
    that does not settle, as null: pecgen's own rule) or for a person."""
    from pecgen.cli import json_safe
    if as_json:
        print(json.dumps(json_safe(result), indent=2, allow_nan=False))
    else:
        human(result)
    return 0
