"""`pecgen sweep`: the generated controller on every board the tolerances allow, on Dask (issue 40).

The controller is compiled once, from the nominal spec, on the client; its :class:`Compiled`
(the generated C and its interface) is scattered to every worker, and each worker process builds
that C for the host once and runs its samples with it (:func:`run_sample`). A sample is one board
(:mod:`sim.tolerance`) through the chosen scenarios; its result is written to
``DIR/samples/<k>.json`` atomically as it arrives, so a rerun with the same ``-o`` runs only what is
missing, and a worker that dies loses only its running samples (the scheduler reruns them
elsewhere). A sample's result depends on its index and the seed only, so the table is the same
whatever the number of workers.

The cluster is an in-process :class:`distributed.LocalCluster` of worker processes by default, or
any running scheduler (``--scheduler tcp://HOST:PORT``).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.errors import SpecError
from codegen.spec.schema import Spec

from .tolerance import Plan, judged_run, regulated_setpoint

SWEEP_CONTROLLERS = ("mpc", "mpc-nominal", "pi")
METRICS = ("iae_v_s", "ripple_pp_v", "i_L_peak_a")       # the figures a sweep histograms and explains
CONFIDENCE = 0.95
MANIFEST = "sweep.json"


def default_scenarios(spec: Spec) -> list[str]:
    """The scenarios a sweep runs unless told: every load step the spec's board must regulate
    (accept 'regulate', not a fault, no drift of its own: the sweep's boards are the drift)."""
    names = [sc.name for sc in spec.scenarios if sc.steps and sc.accept == "regulate" and not sc.name.startswith("fault_")
             and not sc.plant_scale and not sc.plant_ramp]
    if not names:
        raise SpecError("--scenarios", "the spec has no load-step scenario to sweep",
                        "name scenarios with --scenarios a,b (`pecgen simulate SPEC --list`)")
    return names


def files_digest(files: dict[str, str]) -> str:
    """One hash of the generated files: the firmware every sample ran."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    return h.hexdigest()


# ---- on the worker ------------------------------------------------------------------------------

_BUILT: dict[tuple[str, str], object] = {}      # (files digest, controller) -> the controller, per process


def _controller(comp, digest: str, name: str):
    """The controller ``name`` of the compiled step whose files hash to ``digest`` (the client's
    files_digest), built on this worker's first sample that asks for it."""
    key = (digest, name)
    if key not in _BUILT:
        from .simulate import make_controller
        _BUILT[key] = make_controller(comp.spec, name, comp=comp)
    return _BUILT[key]


KEPT = ("controller", "scenario", "pass", "why", "dc_error_v", "iae_v_s", "ripple_pp_v", "i_L_peak_a", "settled",
        "settling_time_s", "peak_deviation_v", "steady_state_error_v", "v_o_peak_v", "within_ratings", "periods",
        "periods_per_s")


def run_sample(comp, k: int, params: dict[str, float], scenarios: list[str], controllers: list[str],
               digest: str) -> dict:
    """Sample k on a worker: the board ``params`` through every scenario with every controller
    (:func:`judged_run`), the controllers built once per worker process (``digest``: the
    compiled files' hash, computed once on the client)."""
    runs = []
    for name in controllers:
        ctl = _controller(comp, digest, name)
        for sc_name in scenarios:
            m = judged_run(comp.spec, sc_name, ctl, params, k)
            m["controller"] = name
            runs.append({key: m[key] for key in KEPT})
    return {"sample": k, "params": params, "setpoint_v": regulated_setpoint(comp.spec, params), "runs": runs,
            "pid": os.getpid()}


# ---- on the client ------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepSetup:
    spec: Spec
    plan: Plan
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    spec_path: str = "SPEC"          # as the user gave it: the failures' rerun commands name it

    def rerun(self, k: int, controller: str, scenario: str) -> str:
        """The command that runs sample k's board alone (``pecgen simulate --sample``)."""
        plan = self.plan
        extra = (f" --sampler lhs --samples {plan.n}" if plan.sampler == "lhs" else "") + \
            ("" if plan.with_corners else " --no-corners")
        return (f"pecgen simulate {self.spec_path} --scenario {scenario} --controller {controller} --sample {k} "
                f"--seed {plan.seed}{extra}")

    def manifest(self, digest: str) -> dict:
        """What identifies the sweep's results (a resumed sweep must be the same)."""
        return {"spec": self.spec.name, "spec_sha256": self.spec.source_sha256, "firmware_sha256": digest,
                "seed": self.plan.seed, "sampler": self.plan.sampler, "samples": self.plan.n,
                "corners": self.plan.n_corners, "scenarios": list(self.scenarios),
                "controllers": list(self.controllers),
                "tolerances": [t.describe() for t in self.plan.tolerances.items]}


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _sample_path(outdir: Path, k: int) -> Path:
    return outdir / "samples" / f"{k:06d}.json"


def _prepare(outdir: Path, manifest: dict, write: bool = True) -> None:
    """The output folder: new, or holding this very sweep (resume); anything else is refused.
    ``write=False`` only checks (nothing is written before the cluster answers)."""
    mf = outdir / MANIFEST
    if write:
        (outdir / "samples").mkdir(parents=True, exist_ok=True)
    if mf.exists():
        try:
            old = json.loads(mf.read_text())
        except (OSError, ValueError):
            old = None
        grown = (old is not None and manifest["sampler"] == "sobol"
                 and {k: v for k, v in old.items() if k != "samples"} == {k: v for k, v in manifest.items() if k != "samples"})
        if grown and write:     # more (or fewer) Sobol points of the same sequence: the samples on disk are still these
            _write_atomic(mf, json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        elif old != manifest and not grown:
            diff = sorted(k for k in manifest if old is None or old.get(k) != manifest[k])
            raise SpecError("--output", f"{outdir} holds another sweep (it differs in {', '.join(diff) or 'its manifest'})",
                            "give another -o, or delete that folder to start again")
    elif write:
        _write_atomic(mf, json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def _client(scheduler: str | None, workers: int | None):
    """A Dask client: on the named scheduler, or on an in-process LocalCluster of ``workers``
    single-threaded worker processes (default: one per core). Returns (client, cluster or None)."""
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise SpecError("--scheduler", f"cannot reach {scheduler} ({type(exc).__name__})",
                            "start one with `dask scheduler` and give its address (tcp://HOST:8786)") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster), cluster


def run_sweep(setup: SweepSetup, outdir: Path, scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, on_result=None) -> dict:
    """Run every missing sample of ``setup`` into ``outdir`` and summarise all of them.
    ``on_result(k, result)``: called on the client as each sample lands (tests use it)."""
    from codegen.pipeline import compile_spec
    comp = compile_spec(setup.spec, with_pinn="mpc" in setup.controllers)
    digest = files_digest(comp.files)
    _prepare(outdir, setup.manifest(digest), write=False)
    jobs = {k: (setup.plan.params(k), list(setup.scenarios), list(setup.controllers), digest)
            for k in range(len(setup.plan))}
    n_workers, address, ran = dask_map(run_sample, comp, jobs, outdir, scheduler=scheduler, workers=workers,
                                       progress=progress, desc="sweep", on_result=on_result,
                                       failed=lambda res: not all(r["pass"] for r in res["runs"]),
                                       key=f"pecgen-sample-{digest[:12]}-{setup.plan.seed}",
                                       prepare=lambda: _prepare(outdir, setup.manifest(digest)))
    summary = summarise(setup, outdir)
    summary.update({"workers": n_workers, "scheduler": address, "ran": ran, "resumed": len(setup.plan) - ran})
    _write_atomic(outdir / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary


def dask_map(fn, shared, jobs: dict[int, tuple], outdir: Path, *, scheduler: str | None, workers: int | None,
             progress: bool, desc: str, failed, key: str, prepare, on_result=None) -> tuple[int, str, int]:
    """``fn(shared, k, *jobs[k])`` for every k whose ``outdir/samples/<k>.json`` is missing, on
    Dask, each result written atomically as it lands. ``shared`` (the compiled controller) is
    scattered to every worker once; ``prepare()`` writes the folder once the cluster answers.
    Returns (workers, scheduler address or 'local', runs)."""
    from distributed import as_completed
    missing = [k for k in sorted(jobs) if not _sample_path(outdir, k).exists()]
    if not missing:
        prepare()
        return 0, scheduler or "local", 0
    client, cluster = _client(scheduler, workers)
    try:
        prepare()
        n_workers = len(client.scheduler_info()["workers"])
        shared_f = client.scatter(shared, broadcast=True)
        futures = [client.submit(fn, shared_f, k, *jobs[k], pure=False, retries=2, key=f"{key}-{k}") for k in missing]
        bar = _bar(len(jobs), len(jobs) - len(missing), progress, desc)
        n_failed = 0
        for fut in as_completed(futures):
            res = fut.result()
            _write_atomic(_sample_path(outdir, res["sample"]), json.dumps(res, sort_keys=True) + "\n")
            n_failed += bool(failed(res))
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failures=n_failed, refresh=False)
            if on_result is not None:
                on_result(res["sample"], res)
        if bar is not None:
            bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return n_workers, scheduler or "local", len(missing)


def _bar(total: int, done: int, progress: bool, desc: str):
    if not progress:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=done, unit="sample" if desc == "sweep" else "point", desc=desc,
                dynamic_ncols=True)


def load_results(outdir: Path, n: int) -> list[dict]:
    out = []
    for k in range(n):
        p = _sample_path(outdir, k)
        if not p.exists():
            raise SpecError("--output", f"sample {k} is missing from {outdir}", "run the sweep again (it resumes)")
        out.append(json.loads(p.read_text()))
    return out


def rows(setup: SweepSetup, results: list[dict]) -> list[dict]:
    """The long table: one row per sample, controller and scenario, with the board's values."""
    out = []
    for res in results:
        k = res["sample"]
        for r in res["runs"]:
            out.append({"sample": k, "kind": setup.plan.kind(k), "seed": setup.plan.seed,
                        "setpoint_v": res["setpoint_v"], **{f"p.{n}": v for n, v in res["params"].items()}, **r})
    return out


def clopper_pearson(passed: int, n: int, level: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided interval of a yield of passed/n."""
    from scipy.stats import beta
    a = 1 - level
    lo = 0.0 if passed == 0 else float(beta.ppf(a / 2, passed, n - passed + 1))
    hi = 1.0 if passed == n else float(beta.ppf(1 - a / 2, passed + 1, n - passed))
    return lo, hi


def sensitivities(X: np.ndarray, names: list[str], y: np.ndarray) -> dict:
    """Standardised regression coefficients of y on the board's quantities, and the linear fit's
    R^2 (a low R^2: the effects are not linear, read the coefficients as rough)."""
    ok = np.isfinite(y)
    X, y = X[ok], y[ok]
    if len(y) <= X.shape[1] + 1 or np.std(y) == 0:
        return {"src": {}, "r2": None, "note": f"{len(y)} finite samples for {X.shape[1]} quantities: too few"}
    Xs = (X - X.mean(0)) / np.where(X.std(0) > 0, X.std(0), 1.0)
    ys = (y - y.mean()) / y.std()
    A = np.column_stack([np.ones(len(ys)), Xs])
    coef, *_ = np.linalg.lstsq(A, ys, rcond=None)
    r2 = 1 - float(np.sum((ys - A @ coef) ** 2) / np.sum(ys ** 2))
    return {"src": {n: float(c) for n, c in zip(names, coef[1:])}, "r2": r2}


def summarise(setup: SweepSetup, outdir: Path) -> dict:
    """Yield, failures, sensitivities, the Parquet table and the plots, from the samples on disk."""
    results = load_results(outdir, len(setup.plan))
    table = rows(setup, results)
    names = [t.name for t in setup.plan.quantities]
    X = np.array([[res["params"][n] for n in names] for res in results]) if results else np.zeros((0, len(names)))
    passed = [all(r["pass"] for r in res["runs"]) for res in results]
    n = len(results)
    lo, hi = clopper_pearson(sum(passed), n) if n else (0.0, 1.0)
    failures = [{"sample": res["sample"], "seed": setup.plan.seed, "kind": setup.plan.kind(res["sample"]),
                 "params": res["params"], "controller": r["controller"], "scenario": r["scenario"], "why": r["why"],
                 "rerun": setup.rerun(res["sample"], r["controller"], r["scenario"])}
                for res in results for r in res["runs"] if not r["pass"]]
    per_controller, sens = {}, {}
    for c in setup.controllers:
        agg = _aggregate(results, c)
        ok = [all(r["pass"] for r in res["runs"] if r["controller"] == c) for res in results]
        c_lo, c_hi = clopper_pearson(sum(ok), n) if n else (0.0, 1.0)
        per_controller[c] = {"yield": {"value": sum(ok) / n if n else 0.0, "ci_low": c_lo, "ci_high": c_hi},
                             "worst": {m: _worst(results, agg[m], m) for m in METRICS}}
        sens[c] = {m: sensitivities(X, names, agg[m]) for m in METRICS}
    outputs = _write_outputs(setup, outdir, table, results, sens)
    return {"spec": setup.spec.name, "samples": n, "drawn": setup.plan.n, "corners": setup.plan.n_corners,
            "seed": setup.plan.seed, "sampler": setup.plan.sampler, "scenarios": list(setup.scenarios),
            "controllers": list(setup.controllers), "quantities": names,
            "yield": {"value": sum(passed) / n if n else 0.0, "ci_low": lo, "ci_high": hi, "confidence": CONFIDENCE,
                      "passed": sum(passed)},
            "per_controller": per_controller, "failures": failures, "sensitivities": sens, "outputs": outputs,
            "judged_around": "the setpoint the board's v_C sense chain gives (dc_error_v: its distance from V_o,ref)"}


def _aggregate(results: list[dict], controller: str) -> dict[str, np.ndarray]:
    """Per sample: the IAE summed over the scenarios, the worst ripple and the highest i_L peak."""
    def pick(res, m):
        return [r[m] for r in res["runs"] if r["controller"] == controller]
    return {"iae_v_s": np.array([sum(pick(res, "iae_v_s")) for res in results]),
            "ripple_pp_v": np.array([max(pick(res, "ripple_pp_v")) for res in results]),
            "i_L_peak_a": np.array([max(pick(res, "i_L_peak_a")) for res in results])}


def _worst(results: list[dict], values: np.ndarray, metric: str) -> dict:
    if not len(values):
        return {}
    k = int(np.nanargmax(values))
    return {"sample": results[k]["sample"], "value": float(values[k])}


def limits(spec: Spec) -> dict[str, float | None]:
    """The spec limit each histogram shows: the settling band for the ripple, the rating for the
    i_L peak; the IAE has none (its nominal board's value is drawn instead)."""
    band = spec.metrics.settling_band_pct / 100 * spec.converter.V_o_ref
    return {"iae_v_s": None, "ripple_pp_v": 2 * band,
            "i_L_peak_a": spec.ratings.i_L_peak if spec.ratings is not None else None}


def _write_outputs(setup: SweepSetup, outdir: Path, table: list[dict], results: list[dict], sens: dict) -> dict:
    import pyarrow as pa
    import pyarrow.parquet as pq
    parquet = outdir / "samples.parquet"
    tmp = parquet.with_name(".samples.parquet.tmp")
    pq.write_table(pa.Table.from_pylist(table), tmp)
    os.replace(tmp, parquet)
    from .plots import plot_sweep
    png = outdir / "sweep.png"
    plot_sweep({c: _aggregate(results, c) for c in setup.controllers}, sens, limits(setup.spec), png,
               f"{setup.spec.name}: {len(results)} boards, {', '.join(setup.scenarios)}")
    return {"parquet": str(parquet), "json": str(outdir / "summary.json"), "plots": [str(png)]}


def describe(summary: dict) -> str:
    """The sweep in a few lines, for the terminal."""
    y = summary["yield"]
    lines = [f"{summary['spec']}: {summary['samples']} boards ({summary['corners']} corners + {summary['drawn']} "
             f"{summary['sampler']}, seed {summary['seed']}), {len(summary['scenarios'])} scenarios, "
             f"{summary['workers']} workers on {summary['scheduler']} ({summary['ran']} run, {summary['resumed']} "
             "already done)",
             f"yield {y['value'] * 100:.1f} % ({y['passed']}/{summary['samples']}; {y['confidence'] * 100:.0f} % "
             f"interval {y['ci_low'] * 100:.1f}-{y['ci_high'] * 100:.1f} %)"]
    for c, pc in summary["per_controller"].items():
        worst = ", ".join(f"{m} {w['value']:.4g} (sample {w['sample']})" for m, w in pc["worst"].items() if w)
        lines.append(f"  {c}: yield {pc['yield']['value'] * 100:.1f} %; worst {worst}")
        for m, s in summary["sensitivities"][c].items():
            if s["src"]:
                top = sorted(s["src"].items(), key=lambda kv: -abs(kv[1]))[:3]
                lines.append(f"    {m}: R^2 {s['r2']:.2f}; " + ", ".join(f"{n} {v:+.2f}" for n, v in top))
    shown = summary["failures"][:10]
    for f in shown:
        lines.append(f"  FAIL sample {f['sample']} ({f['kind']}) {f['controller']} {f['scenario']}: {f['why']}  "
                     f"[{f['rerun']}]")
    if len(summary["failures"]) > len(shown):
        lines.append(f"  ... {len(summary['failures']) - len(shown)} more failures in {summary['outputs']['json']}")
    lines.append(f"table {summary['outputs']['parquet']}, plots {', '.join(summary['outputs']['plots'])}")
    return "\n".join(lines)

