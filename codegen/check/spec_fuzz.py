"""A spec under attack, field by field: every field of a spec replaced in turn by a value of
the wrong kind (a string, a negative or huge number, nothing, a list, a mapping, a unit of
another quantity, NaN) or left out. Whatever runs on it must answer with a PecgenError, one
line naming the field and the fix, never with a traceback (the guide's "bad input" rule).
``tests/test_spec_fuzz.py`` runs the loader and the design rules on every mutation;
``bench/bench_spec_fuzz.py`` the whole of ``pecgen check``."""
from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator

from codegen.errors import PecgenError

DELETE = "<left out>"
MUTATIONS = ("abc", -1, 0, 1e12, None, [], {}, DELETE, True, [1, 2, 3], "5 kV", math.nan)


def leaves(d, path: tuple = ()) -> Iterator[tuple]:
    """Every field's path: the mappings' keys, and a list of scalars and each of its items."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield from leaves(v, path + (k,))
    elif isinstance(d, list) and d and not isinstance(d[0], dict):
        yield path
        for i, v in enumerate(d):
            yield from leaves(v, path + (i,))
    else:
        yield path


def mutated(data: dict, path: tuple, value) -> dict | None:
    """A copy of ``data`` with the field at ``path`` replaced by ``value`` (DELETE: removed;
    None where an item of a list cannot be removed alone)."""
    out = copy.deepcopy(data)
    parent = out
    for k in path[:-1]:
        parent = parent[k]
    if value == DELETE:
        if isinstance(parent, list):
            return None
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return out


def fuzz(data: dict, run: Callable[[dict], object], progress: Callable[[int], None] | None = None) -> tuple[int, list[str]]:
    """(mutations tried, findings): ``run`` on every mutation of ``data``; a finding is any
    exception but a one-line PecgenError, as 'field = value: Type: message'."""
    tried, findings = 0, []
    for path in leaves(data):
        for value in MUTATIONS:
            spec = mutated(data, path, value)
            if spec is None:
                continue
            tried += 1
            where = f"{'.'.join(map(str, path))} = {value if value == DELETE else repr(value)}"
            try:
                run(spec)
            except PecgenError as e:
                if not str(e).strip() or "\n" in str(e):
                    findings.append(f"{where}: a PecgenError that is not one line: {e!r}")
            except Exception as e:      # noqa: BLE001 -- the finding: anything but a PecgenError
                findings.append(f"{where}: {type(e).__name__}: {e}")
        if progress is not None:
            progress(1)
    return tried, findings
