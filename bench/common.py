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


def add_set_option(ap: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE``: change one field of the spec for this run, e.g. ``--set
    controller.patterns=on_first`` or ``--set "controller.voltage_loop.fine_band=10 mV"``. The
    value is read as YAML; ``null`` (or a quoted ``~``) removes the field (``--set pinn=null``)."""
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="change one spec field for this run (dotted key; the value is YAML; null removes it); "
                         "repeatable")


def apply_sets(data: dict, sets: list[str]) -> dict:
    """The spec's YAML data with each ``--set KEY=VALUE`` applied, in order. A key names a
    path of mappings (``sensors.v_C.pin``); a missing mapping on the way is an error naming it,
    so a typo does not silently add a field that nothing reads."""
    import yaml
    for item in sets:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set {item!r}: give KEY=VALUE, e.g. controller.patterns=on_first")
        *path, leaf = key.split(".")
        node = data
        for i, part in enumerate(path):
            if not isinstance(node.get(part), dict):
                raise SystemExit(f"--set {item!r}: the spec has no section {'.'.join(path[:i + 1])}")
            node = node[part]
        value = yaml.safe_load(text)
        if value is None:
            node.pop(leaf, None)
        else:
            node[leaf] = value
    return data


def finish(result: dict, as_json: bool, human) -> int:
    """Print the figures, as JSON (a figure that is undefined, e.g. a settling time of a run
    that does not settle, as null: pecgen's own rule) or for a person."""
    from pecgen.cli import json_safe
    if as_json:
        print(json.dumps(json_safe(result), indent=2, allow_nan=False))
    else:
        human(result)
    return 0
