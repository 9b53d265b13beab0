"""`pecgen explore`: a design-space sweep over spec parameters (issue 40 item 3).

Each point of the grid is the spec with some fields changed (``--vary sampling.f_s=200kHz:600kHz:3``,
``--vary controller.M=6:14:3``, ``--vary target.name=c28x,cla``). For each point the worker
parses and checks that spec, compiles its controller, audits it on its target (the ISR's cycles
against its period, and its memory) and runs the scenarios with it in the SIL. The client keeps
the Pareto front of ripple, IAE, cycles and memory among the points that fit their deadline and
regulate, and plots it. Points run on Dask as the tolerance sweep's samples do (sim.sweep.dask_map):
resumable, one result file each.
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen import targets
from codegen.errors import PecgenError, SpecError
from codegen.spec.parse import SCHEMA
from codegen.spec.units import parse_quantity

ALIASES = {"f_s": "sampling.f_s", "f_sw": "sampling.f_sw", "pwm_periods": "sampling.pwm_periods",
           "M": "controller.M", "L": "converter.L", "C": "converter.C", "w_v": "controller.weights.w_v",
           "w_i": "controller.weights.w_i", "lambda_u": "controller.weights.lambda_u", "target": "target.name"}
SHORT = {v: k for k, v in ALIASES.items()}
WHOLE = ("controller.M", "sampling.pwm_periods")
# a field given replaces the others of its group (the spec takes exactly one of them)
EXCLUSIVE = {"sampling.f_s": ("T_s", "f_sw"), "sampling.T_s": ("f_s", "f_sw"), "sampling.f_sw": ("f_s", "T_s"),
             "controller.M": ("duty_set",)}
OBJECTIVES = ("ripple_pp_v", "iae_v_s", "cycles", "memory_words")
MAX_POINTS = 400
EXPLORE_CONTROLLER = "mpc-nominal"     # a point's spec has no PINN trained for it: its step runs the nominal model


def _units(schema: dict, prefix: str = "") -> dict[str, str | None]:
    out = {}
    for k, v in schema.items():
        if isinstance(v, dict):
            out.update(_units(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


UNITS = _units(SCHEMA)


@dataclass(frozen=True)
class Axis:
    path: str
    values: tuple


def parse_vary(text: str) -> Axis:
    """``PARAM=LO:HI[:N]`` (N points, linear, default 3) or ``PARAM=a,b,c``; PARAM a spec path
    (``sampling.f_s``) or its short name (``f_s``, ``M``, ``w_v``, ``target``)."""
    name, eq, rng = text.partition("=")
    if not eq or not rng:
        raise SpecError("--vary", f"{text!r} is not PARAM=LO:HI[:N] or PARAM=a,b,c", "write e.g. --vary f_s=200kHz:600kHz:3")
    path = ALIASES.get(name.strip(), name.strip())
    if path not in UNITS or path in ("name", "description", "scenarios", "tolerances"):
        close = difflib.get_close_matches(path, list(UNITS) + list(ALIASES), n=1)
        raise SpecError("--vary", f"{name!r} is not a spec field",
                        f"did you mean '{close[0]}'?" if close else "give a dotted path such as controller.M")
    unit = UNITS[path]
    if path == "target.name":
        vals = tuple(v.strip() for v in rng.split(","))
        for v in vals:
            if v not in targets.REGISTRY:
                raise SpecError("--vary", f"unknown target {v!r}", f"use {', '.join(targets.REGISTRY)}")
        return Axis(path, vals)
    if unit is None:
        raise SpecError("--vary", f"{path} is not a number", "vary a numeric field (or target.name)")
    if "," in rng:
        vals = [parse_quantity(v.strip(), unit, f"--vary {path}") for v in rng.split(",")]
    else:
        parts = rng.split(":")
        if len(parts) not in (2, 3):
            raise SpecError("--vary", f"{rng!r} is not LO:HI[:N]", f"write e.g. {name}=1:2:3")
        lo, hi = (parse_quantity(p.strip(), unit, f"--vary {path}") for p in parts[:2])
        try:
            n = int(parts[2]) if len(parts) == 3 else 3
        except ValueError:
            raise SpecError("--vary", f"N = {parts[2]!r} is not a whole number", "give 2 to 50 points") from None
        if not 2 <= n <= 50 or not lo < hi:
            raise SpecError("--vary", f"{path} needs LO < HI and 2 <= N <= 50 (got {lo:g}:{hi:g}:{n})",
                            "give e.g. LO:HI:3")
        vals = list(np.linspace(lo, hi, n))
    if path in WHOLE:
        vals = [int(round(v)) for v in vals]
    return Axis(path, tuple(dict.fromkeys(float(v) if path not in WHOLE else v for v in vals)))


def grid(axes: list[Axis]) -> list[dict]:
    paths = [a.path for a in axes]
    if len(set(paths)) != len(paths):
        raise SpecError("--vary", "a field is varied twice", "give each field once")
    points = [dict(zip(paths, combo)) for combo in itertools.product(*(a.values for a in axes))]
    if len(points) > MAX_POINTS:
        raise SpecError("--vary", f"{len(points)} points is more than {MAX_POINTS}", "give fewer values per field")
    return points


def edited(data: dict, point: dict) -> dict:
    """The spec's YAML data with the point's fields set (and the alternatives they replace dropped)."""
    out = copy.deepcopy(data)
    for path, value in point.items():
        *head, key = path.split(".")
        d = out
        for k in head:
            d = d.setdefault(k, {})
        for other in EXCLUSIVE.get(path, ()):
            d.pop(other, None)
        d[key] = value
    return out


def run_point(base: dict, k: int, point: dict, scenarios: list[str]) -> dict:
    """Point k on a worker: parse, check, compile, audit and simulate the spec ``base`` (its YAML
    data and folder) with ``point``'s fields."""
    from codegen.design import rules
    from codegen.pipeline import compile_spec
    from codegen.spec.parse import parse_spec
    from codegen.timing.audit import audit

    from .loop import run
    from .metrics import acceptance, metrics
    from .simulate import make_controller
    out = {"sample": k, "params": point}
    try:
        spec = parse_spec(edited(base["data"], point), default_name=base["name"], source=base["source"],
                          spec_dir=base["spec_dir"])
        errs = rules.errors(rules.check(spec))
        if errs:
            return {**out, "valid": False, "why": f"{errs[0].field}: {errs[0].reason}"}
        comp = compile_spec(spec, with_pinn=False)
        a = audit(comp)
    except PecgenError as exc:
        return {**out, "valid": False, "why": str(exc).splitlines()[0]}
    fn = a["functions"].get(f"{spec.c_prefix}_isr") or a["functions"][f"{spec.c_prefix}_step"]
    memory = sum(int(m["words"]) for key, m in a["memory"].items() if key in ("code", "data"))
    ctl = make_controller(spec, EXPLORE_CONTROLLER, comp=comp)
    runs = []
    for name in scenarios:
        m = metrics(spec, run(spec, spec.scenario(name), ctl))
        why = acceptance(spec, name, m)
        runs.append({"scenario": name, "pass": not why, "why": "; ".join(why), "iae_v_s": m["iae_v_s"],
                     "ripple_pp_v": m["ripple_pp_v"]})
    return {**out, "valid": True, "target": spec.target.name, "f_s_hz": spec.f_s, "M": len(spec.controller.duty_set),
            "cycles": float(fn["cycles"]), "budget_cycles": float(fn["budget_cycles"]), "fits": bool(a["fits"]),
            "memory_words": memory, "iae_v_s": float(sum(r["iae_v_s"] for r in runs)),
            "ripple_pp_v": float(max(r["ripple_pp_v"] for r in runs)), "regulates": all(r["pass"] for r in runs),
            "runs": runs, "why": "; ".join(f"{r['scenario']}: {r['why']}" for r in runs if not r["pass"])}


def pareto(points: list[dict], objectives=OBJECTIVES) -> list[int]:
    """Indices of the points no other point beats on every objective (minimised) and on one strictly."""
    v = np.array([[p[o] for o in objectives] for p in points], dtype=float)
    front = []
    for i in range(len(v)):
        beaten = np.any(np.all(v <= v[i], axis=1) & np.any(v < v[i], axis=1))
        if not beaten:
            front.append(i)
    return front


def explore(spec_path: Path, axes: list[Axis], scenarios: list[str], outdir: Path, scheduler: str | None = None,
            workers: int | None = None, progress: bool = True) -> dict:
    import yaml

    from .sweep import _prepare, _write_atomic, dask_map, load_results
    source = spec_path.read_bytes()
    base = {"data": yaml.safe_load(source), "name": spec_path.stem, "source": source,
            "spec_dir": str(spec_path.resolve().parent)}
    points = grid(axes)
    manifest = {"spec_sha256": hashlib.sha256(source).hexdigest(), "vary": [[a.path, list(a.values)] for a in axes],
                "scenarios": scenarios, "controller": EXPLORE_CONTROLLER}
    _prepare(outdir, manifest, write=False)
    jobs = {k: (p, scenarios) for k, p in enumerate(points)}
    n_workers, address, ran = dask_map(run_point, base, jobs, outdir, scheduler=scheduler, workers=workers,
                                       progress=progress, desc="explore",
                                       failed=lambda r: not (r["valid"] and r["fits"] and r["regulates"]),
                                       key=f"pecgen-explore-{manifest['spec_sha256'][:12]}",
                                       prepare=lambda: _prepare(outdir, manifest))
    results = load_results(outdir, len(points))
    feasible = [r for r in results if r["valid"] and r["fits"] and r["regulates"]]
    front = [feasible[i]["sample"] for i in pareto(feasible)] if feasible else []
    from .plots import plot_pareto
    png = plot_pareto([r for r in results if r["valid"]], set(front), outdir / "pareto.png",
                      f"{base['name']}: " + ", ".join(a.path for a in axes))
    summary = {"spec": base["name"], "points": len(points), "vary": manifest["vary"], "scenarios": scenarios,
               "controller": EXPLORE_CONTROLLER, "workers": n_workers, "scheduler": address, "ran": ran,
               "objectives": list(OBJECTIVES), "pareto": front,
               "results": [{k_: v for k_, v in r.items() if k_ != "runs"} for r in results],
               "outputs": {"json": str(outdir / "summary.json"), "plots": [str(png)]}}
    _write_atomic(outdir / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary


def describe(s: dict) -> str:
    lines = [f"{s['spec']}: {s['points']} points over {', '.join(p for p, _ in s['vary'])} ({s['controller']}; "
             f"{s['workers']} workers on {s['scheduler']}, {s['ran']} run)",
             f"  {'point':>5}  {'params':<40} {'target':<9} {'cycles':>7} {'budget':>7} {'fits':<5} {'memory':>7} "
             f"{'ripple mV':>9} {'IAE uVs':>8}  verdict"]
    for r in s["results"]:
        params = ", ".join(f"{SHORT.get(k, k)}={v:g}" if isinstance(v, (int, float)) else f"{SHORT.get(k, k)}={v}"
                           for k, v in r["params"].items())
        if not r["valid"]:
            lines.append(f"  {r['sample']:>5}  {params:<40} invalid: {r['why']}")
            continue
        verdict = ("PARETO" if r["sample"] in s["pareto"] else "ok") if r["fits"] and r["regulates"] else (
            "over budget" if not r["fits"] else "does not regulate")
        lines.append(f"  {r['sample']:>5}  {params:<40} {r['target']:<9} {r['cycles']:>7.0f} {r['budget_cycles']:>7.0f} "
                     f"{str(r['fits']):<5} {r['memory_words']:>7} {r['ripple_pp_v'] * 1e3:>9.2f} "
                     f"{r['iae_v_s'] * 1e6:>8.2f}  {verdict}")
    lines.append(f"plot {s['outputs']['plots'][0]}, table {s['outputs']['json']}")
    return "\n".join(lines)
