"""Tolerance sweeps (issue 40): the spec's tolerances, the boards a plan numbers, the board in
the SIL, and the Dask sweep: resumable, deterministic per seed whatever the workers, and
surviving a killed worker."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from codegen.errors import PecgenError, SpecError
from pecgen.cli import main
from sim.loop import run
from sim.sweep import SweepSetup, clopper_pearson, run_sweep, sensitivities
from sim.tolerance import Plan, board, corners, regulated_setpoint

from .conftest import ROOT, SPEC, edited_spec

SHORT = ("steady_200ohm",)          # 2 ms + the 10 ms warm-up: the cheapest scenario


# ---- the spec section ---------------------------------------------------------------------------

@pytest.mark.parametrize("entry, field, words", [
    ({"L": {"distribution": "normal", "sigma": "-5 %"}}, "tolerances.L.sigma", "positive"),
    ({"C": {"bounds": ["2 mF", "3 mF"]}}, "tolerances.C.bounds", "does not contain the nominal"),
    ({"ESR": {"bounds": ["-10 %", "10 %"]}}, "tolerances.ESR", "no such quantity"),
    ({"L": {"distribution": "triangular", "bounds": ["-1 %", "1 %"]}}, "tolerances.L.distribution", "unknown"),
    ({"L": {"bounds": ["10 %", "-10 %"]}}, "tolerances.L.bounds", "not below"),
    ({"L": {"sigma": "1 %", "distribution": "uniform", "bounds": ["-1 %", "1 %"]}}, "tolerances.L.sigma",
     "no sigma"),
    ({"offset_v_C": {"bounds": ["-1 %", "1 %"]}}, "tolerances.offset_v_C.bounds", "nominal of 0"),
    ({"L": {"bound": ["-1 %", "1 %"]}}, "tolerances.L.bound", "unknown key"),
    ({"V_in": {"bounds": ["-5 V", "15 V"]}}, "tolerances.V_in.bounds", "not positive"),
    ({"L": {"bounds": ["-20 %", "20 A"]}}, "tolerances.L.bounds", "needs henries"),
])
def test_bad_tolerances_name_the_field_and_the_fix(entry, field, words):
    with pytest.raises(SpecError) as e:
        edited_spec(tolerances=entry)
    assert e.value.field == field and words in e.value.problem and e.value.fix


def test_bad_tolerance_is_one_line_on_the_command_line(tmp_path, capsys):
    import yaml
    data = yaml.safe_load(SPEC.read_text())
    data["tolerances"] = {"ESR": {"bounds": ["-10 %", "10 %"]}}
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    assert main(["sweep", str(p), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tolerances.ESR" in err[0] and "fix:" in err[0]
    assert not (tmp_path / "o").exists()


def test_tolerances_default_and_given(spec):
    t = spec.tolerances
    assert [x.name for x in t.varying] == [x.name for x in t.items]     # every default spreads
    assert t["L"].lo == pytest.approx(0.8 * spec.converter.L) and t["L"].hi == pytest.approx(1.2 * spec.converter.L)
    assert (t["V_in"].lo, t["V_in"].hi) == spec.envelope.V_in
    lsb = spec.plant.sensors.lsb("v_C")
    assert t["offset_v_C"].hi == pytest.approx(4 * lsb)
    s = edited_spec(tolerances={"L": {"distribution": "normal", "sigma": "5 %"}, "C": {"fixed": True},
                                "V_in": {"bounds": ["11 V", "13 V"]}})
    L = s.tolerances["L"]
    assert L.distribution == "normal" and L.sigma == pytest.approx(0.05 * s.converter.L)
    assert L.lo == pytest.approx(s.converter.L * 0.85)      # truncated at 3 sigma
    assert "C" not in [x.name for x in s.tolerances.varying]
    assert (s.tolerances["V_in"].lo, s.tolerances["V_in"].hi) == (11.0, 13.0)


# ---- the plan -----------------------------------------------------------------------------------

def test_corners_are_a_resolution_iv_design():
    assert corners(3).shape == (8, 3) and len({tuple(r) for r in corners(3)}) == 8       # full factorial
    c = corners(15) * 2 - 1                                                          # 32 runs
    assert c.shape == (32, 15)
    assert np.all(c.sum(0) == 0)                                 # each quantity at both bounds equally
    assert np.all(np.abs(c.T @ c - 32 * np.eye(15)) == 0)        # main effects orthogonal
    three = np.einsum("ki,kj,kl->ijl", c, c, c)                  # no main effect aliased with a 2-factor one
    assert np.max(np.abs(three)) == 0


def test_sample_k_is_the_same_board_whatever_the_sweep_size(spec):
    small, big = Plan(spec.tolerances, n=8, seed=5), Plan(spec.tolerances, n=300, seed=5)
    for k in (0, 7, small.n_corners + 3, len(small) - 1):
        assert small.params(k) == big.params(k)
    other = Plan(spec.tolerances, n=8, seed=6)
    assert small.params(small.n_corners) != other.params(other.n_corners)   # the seed moves the points
    assert small.params(0) == other.params(0)                                # not the corners
    for k in range(len(big)):
        p = big.params(k)
        for t in spec.tolerances.varying:
            assert t.lo <= p[t.name] <= t.hi
    with pytest.raises(PecgenError, match="--sample"):
        small.params(len(small))
    lhs = Plan(spec.tolerances, n=16, seed=5, sampler="lhs", with_corners=False)
    assert lhs.params(3) == Plan(spec.tolerances, n=16, seed=5, sampler="lhs", with_corners=False).params(3)
    u = np.array([lhs.unit(k) for k in range(16)])
    assert np.all(np.sort(np.floor(u * 16), axis=0) == np.arange(16)[:, None])    # one point per stratum


def test_every_quantity_fixed_gives_the_nominal_board():
    from codegen.spec.tolerances import QUANTITIES
    s = edited_spec(tolerances={name: {"fixed": True} for name in QUANTITIES})
    plan = Plan(s.tolerances, n=3, seed=0)
    assert plan.n_corners == 0 and len(plan) == 3
    assert plan.params(2) == {t.name: t.nominal for t in s.tolerances.items}


def test_a_normal_quantity_follows_its_sigma():
    s = edited_spec(tolerances={"L": {"distribution": "normal", "sigma": "4 %"}})
    plan = Plan(s.tolerances, n=1024, seed=1, with_corners=False)
    L = np.array([plan.params(k)["L"] for k in range(len(plan))]) / s.converter.L - 1
    assert abs(np.mean(L)) < 0.002 and np.std(L) == pytest.approx(0.04 * 0.986, rel=0.05)   # 3-sigma truncation


# ---- the board in the SIL -----------------------------------------------------------------------

def test_the_board_is_what_the_loop_runs(spec, comp):
    """A board's sense-chain gain error moves the regulated output, its L the ripple's slope: the
    plant varies, the nominal controller regulates it."""
    from sim.controllers import GeneratedMPC
    plan = Plan(spec.tolerances, n=1, seed=0)
    params = {t.name: t.nominal for t in spec.tolerances.items}
    high = dict(params, gain_v_C=1.01)
    ctl = GeneratedMPC(comp, adaptive=False)
    sc = spec.scenario("steady_200ohm")
    out = {}
    for name, p in (("nominal", params), ("high", high)):
        bspec, bsc = board(spec, sc, p)
        r = run(bspec, bsc, ctl)
        out[name] = float(np.mean(r.v_o_avg[-300:]))
    V = spec.converter.V_o_ref
    assert out["nominal"] == pytest.approx(V, abs=0.03)
    assert out["high"] == pytest.approx(regulated_setpoint(spec, high), abs=0.03)      # 24 / 1.01
    assert out["nominal"] - out["high"] > 0.2
    bspec, bsc = board(spec, spec.scenario("step_cr_200_to_500"), dict(params, load=1.1, L=1.5 * spec.converter.L))
    assert bsc.value == pytest.approx(220.0) and bsc.steps[0][1] == pytest.approx(550.0)
    assert bspec.converter.L == pytest.approx(1.5 * spec.converter.L)
    assert len(plan) == plan.n_corners + 1


def test_yield_interval_and_sensitivities():
    lo, hi = clopper_pearson(64, 64)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 64), rel=1e-9)     # (alpha/2)^(1/n)
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-9)
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(200, 3))
    y = 3 * X[:, 0] - X[:, 2] + 0.01 * rng.standard_normal(200)
    s = sensitivities(X, ["a", "b", "c"], y)
    assert s["r2"] > 0.99 and abs(s["src"]["b"]) < 0.02
    ratio = s["src"]["a"] / -s["src"]["c"]                     # 3 x std(a) / (1 x std(c))
    assert ratio == pytest.approx(3 * X[:, 0].std() / X[:, 2].std(), rel=0.02)


# ---- the sweep on Dask --------------------------------------------------------------------------

def _setup(spec, n=4, seed=2, controllers=("mpc-nominal",)):
    return SweepSetup(spec, Plan(spec.tolerances, n=n, seed=seed, with_corners=False), SHORT, controllers)


def _table(outdir):
    import pyarrow.parquet as pq
    rows = pq.read_table(outdir / "samples.parquet").to_pylist()
    return sorted(((r["sample"], r["scenario"], r["iae_v_s"], r["ripple_pp_v"], r["i_L_peak_a"]) for r in rows))


def test_sweep_resumes_and_matches_simulate_sample(spec, tmp_path, capsys):
    """A local sweep of 2 workers; then with two samples deleted, the rerun runs those two only
    and gives the same table; and `pecgen simulate --sample K --seed S` reproduces a row."""
    out = tmp_path / "sw"
    first = run_sweep(_setup(spec), out, workers=2, progress=False)
    assert first["samples"] == 4 and first["ran"] == 4 and first["workers"] == 2
    assert first["scheduler"] == "local" and 0 <= first["yield"]["ci_low"] <= first["yield"]["value"] <= 1
    table = _table(out)
    assert len(table) == 4 and len({r[0] for r in table}) == 4
    for k in (1, 3):
        (out / "samples" / f"{k:06d}.json").unlink()
    ran = []
    again = run_sweep(_setup(spec), out, workers=1, progress=False, on_result=lambda k, r: ran.append(k))
    assert sorted(ran) == [1, 3] and again["ran"] == 2 and again["resumed"] == 2
    assert _table(out) == table                    # 1 worker or 2: the same values
    json.loads((out / "summary.json").read_text())
    assert (out / "sweep.png").stat().st_size > 10_000
    with pytest.raises(SpecError, match="holds another sweep"):
        run_sweep(_setup(spec, seed=3), out, workers=1, progress=False)
    capsys.readouterr()
    assert main(["simulate", str(SPEC), "--scenario", SHORT[0], "--controller", "mpc-nominal", "--sample", "2",
                 "--seed", "2", "--no-corners", "--json"]) == 0
    one = json.loads(capsys.readouterr().out)
    row = next(r for r in table if r[0] == 2)
    assert (one["iae_v_s"], one["ripple_pp_v"], one["i_L_peak_a"]) == row[2:]
    cmd = _setup(spec).rerun(2, "mpc-nominal", SHORT[0])          # what a failure's line prints
    assert cmd.split()[3:] == ["--scenario", SHORT[0], "--controller", "mpc-nominal", "--sample", "2", "--seed", "2",
                               "--no-corners"]


@pytest.mark.slow
def test_killed_worker_loses_nothing(spec, tmp_path):
    """Two workers; one is killed (SIGKILL) while it runs a sample. Every sample is in the table
    once, with the values of an uninterrupted one-worker sweep of the same seed."""
    from distributed import LocalCluster
    setup = _setup(spec, n=6, controllers=("mpc",))
    clean = tmp_path / "clean"
    run_sweep(setup, clean, workers=1, progress=False)
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        def kill_once(k, res):
            if not killed:
                killed.append(res["pid"])
                os.kill(res["pid"], signal.SIGKILL)      # its next sample is under way
        out = tmp_path / "killed"
        s = run_sweep(setup, out, scheduler=cluster.scheduler_address, progress=False, on_result=kill_once)
    assert killed and s["samples"] == 6
    pids = {json.loads(p.read_text())["pid"] for p in (out / "samples").glob("*.json")}
    assert len(pids) >= 2 and killed[0] in pids
    assert _table(out) == _table(clean)
    assert sorted(p.name for p in (out / "samples").iterdir()) == [f"{k:06d}.json" for k in range(6)]


@pytest.mark.slow
def test_started_scheduler_gives_the_local_results(spec, tmp_path):
    """`dask scheduler` + two `dask worker`s, as the README starts them: the same table."""
    bin_ = os.path.dirname(sys.executable)
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([f"{bin_}/dask", "scheduler", "--port", "0", "--no-dashboard", "--scheduler-file",
                               str(sched_file)], env=env, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)]
    try:
        for _ in range(200):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs += [subprocess.Popen([f"{bin_}/dask", "worker", address, "--nthreads", "1", "--no-dashboard"],
                                   env=env, cwd=ROOT, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
                  for _ in range(2)]
        from distributed import Client
        with Client(address, timeout="60s") as c:          # both workers in before the sweep starts
            c.wait_for_workers(2, timeout=180)
        remote = run_sweep(_setup(spec), tmp_path / "remote", scheduler=address, progress=False)
        assert remote["scheduler"] == address and remote["workers"] == 2
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=30)
    run_sweep(_setup(spec), tmp_path / "local", workers=2, progress=False)
    assert _table(tmp_path / "remote") == _table(tmp_path / "local")


@pytest.mark.slow
def test_ctrl_c_then_rerun_runs_only_the_missing(tmp_path):
    """`pecgen sweep` interrupted (SIGINT) after some samples landed exits 130; the same command
    again runs only the samples that were not written."""
    out = tmp_path / "sw"
    cmd = [os.path.join(os.path.dirname(sys.executable), "pecgen"), "sweep", str(SPEC), "--samples", "8",
           "--no-corners", "--scenarios", SHORT[0], "--controller", "mpc-nominal", "--workers", "1",
           "--no-progress", "-o", str(out)]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    while time.time() < deadline and len(list((out / "samples").glob("*.json"))) < 2:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=120) == 130
    done = len(list((out / "samples").glob("*.json")))
    assert 2 <= done < 8
    r = subprocess.run(cmd + ["--json"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["ran"] == 8 - done and s["resumed"] == done and s["samples"] == 8


# ---- the design-space sweep ---------------------------------------------------------------------

def test_vary_reads_ranges_lists_and_aliases():
    from sim.explore import edited, grid, parse_vary
    a = parse_vary("f_s=200kHz:600kHz:3")
    assert a.path == "sampling.f_s" and a.values == (200e3, 400e3, 600e3)
    m = parse_vary("M=6:10:4")
    assert m.path == "controller.M" and m.values == (6, 7, 9, 10)       # whole, rounded, deduplicated
    t = parse_vary("target=c28x,cla")
    assert t.values == ("c28x", "cla")
    pts = grid([a, m, t])
    assert len(pts) == 24 and pts[0] == {"sampling.f_s": 200e3, "controller.M": 6, "target.name": "c28x"}
    data = edited({"sampling": {"f_s": 1.0, "T_s": 2.0}, "controller": {"duty_set": [0.5]}}, pts[0])
    assert data["sampling"] == {"f_s": 200e3} and data["controller"] == {"M": 6} and data["target"] == {"name": "c28x"}


def test_pareto_front():
    from sim.explore import pareto
    pts = [{"a": 1, "b": 5}, {"a": 2, "b": 2}, {"a": 3, "b": 3}, {"a": 5, "b": 1}, {"a": 1, "b": 5}]
    assert pareto(pts, ("a", "b")) == [0, 1, 3, 4]          # (3, 3) is beaten by (2, 2); ties both stay


@pytest.mark.slow
def test_explore_builds_audits_and_simulates_each_point(tmp_path, capsys):
    """Two rates on the CLA: each point compiled, audited on its target, run in the SIL; the
    slower rate has the larger budget, and a point's cycles are the audit's."""
    assert main(["explore", str(SPEC), "--vary", "f_s=120kHz:600kHz:2", "--vary", "target=cla",
                 "--scenarios", "step_cr_200_to_500", "--workers", "1", "-o", str(tmp_path / "ex"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    slow, fast = s["results"]
    assert slow["valid"] and fast["valid"] and slow["target"] == fast["target"] == "cla"
    assert slow["budget_cycles"] > 4 * fast["budget_cycles"]
    assert fast["fits"] is False and fast["cycles"] > fast["budget_cycles"]        # 600 kHz does not fit (issue 38)
    assert slow["ripple_pp_v"] > 0 and slow["memory_words"] > 0
    assert set(s["pareto"]) <= {r["sample"] for r in s["results"] if r["fits"] and r["regulates"]}
    assert (tmp_path / "ex" / "pareto.png").stat().st_size > 10_000


def test_a_boards_steady_start_is_its_orbit(spec):
    """Board 81 of seed 0 (a saturating inductor at 8.2 uH, V_in 13.3 V): the bisection's Newton,
    started from the previous on-time's orbit, cycles across the DCM kink; the orbit is found
    from the ideal boost's start instead (it once started the run at 162 V, held off by the trip)."""
    from sim.loop import initial_state
    bspec, bsc = board(spec, spec.scenario("saturation_100_to_15"), Plan(spec.tolerances, n=64, seed=0).params(81), 81)
    i0, v0, d0 = initial_state(bspec, bsc)
    assert abs(v0 - spec.converter.V_o_ref) < 0.1 and 0.3 < d0 < 0.5 and i0 < 1.0
