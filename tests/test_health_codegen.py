"""The capacitor health monitor compiled to C (codegen/estimators/health.py): the C, built with
gcc's strict warnings as errors and the undefined-behaviour sanitizer, equals its emulator
bit for bit on every window, and agrees with pinn/health.py's float64 monitor to a small
fraction of the estimate's own sigma."""
import ctypes
import dataclasses
import subprocess

import numpy as np
import pytest

from codegen.emit import printer as emit
from codegen.errors import PecgenError
from codegen.estimators import health as HC
from codegen.pipeline import compile_spec
from codegen.spec.schema import Health
from pinn import health as H
from sim.plant import Load, Plant
from sim.tuning import periodic_steady_state, plant_params

WINDOW = 128
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wshadow", "-pedantic", "-Werror"]


@pytest.fixture(scope="module")
def monitor(spec, tmp_path_factory):
    """(spec with a short window, its formats, the C library built from the generated files)."""
    spec = dataclasses.replace(spec, health=Health(window_periods=WINDOW))
    comp = compile_spec(spec, with_pinn=False)
    d = tmp_path_factory.mktemp("health")
    for name, text in comp.files.items():
        (d / name).write_text(text)
    lib = d / "libhealth.so"
    subprocess.run(["gcc", *STRICT, "-O2", "-shared", "-fPIC", "-fsanitize=undefined", "-fno-sanitize-recover=all",
                    "-o", str(lib), f"{spec.name}_health.c"], cwd=d, check=True, capture_output=True)
    return spec, comp.health, ctypes.CDLL(str(lib))


def _periods(spec, R, d, rng, periods, R_C=1.0, C=1.0, pattern=None):
    """A run of the plant from its on-first orbit at load R and duty d, the switch pattern
    random (or ``pattern``), with the ADC's noise on the four samples: (i_L, v_o, n_on, u) per
    period, the samples as the step's IQ ints."""
    p = plant_params(spec, {"R_C": R_C, "C": C})
    n_on = round(d * p.period_ticks)
    plant = Plant(p, Load("cr", R), *periodic_steady_state(p, Load("cr", R), n_on))
    plant.sampling = plant.sampling_off_first = True
    sigma_i, sigma_v = (float(x) for x in H.adc_sigma(spec))
    q = {f.name: f.q for f in emit.interface(compile_spec(spec, with_pinn=False).c_graph)[0]}
    out = []
    for k in range(periods):
        u = int(rng.random() < 0.5) if pattern is None else pattern
        plant.period(u, n_on)
        i = [int(np.floor((x + rng.normal() * sigma_i) * 2 ** q["i_L"] + 0.5)) for x, _ in plant.samples]
        v = [int(np.floor((y + rng.normal() * sigma_v) * 2 ** q["v_C"] + 0.5)) for _, y in plant.samples]
        out.append((i, v, n_on, u))
    return out, q, p.period_ticks


def _run_c(monitor, periods):
    spec, _, lib = monitor
    c = HC.CMonitor(lib, spec.c_prefix)
    got = [out for out in (c.observe(i, v, n_on, u, u_prev) for i, v, n_on, u, u_prev in _with_prev(periods))
           if out is not None]
    return got, c.state


def _with_prev(periods):
    """Each period with the pattern of the one before it (before the first: off)."""
    prev = [0] + [u for *_, u in periods[:-1]]
    return [(*p, q) for p, q in zip(periods, prev)]


def _run_emulator(f, periods):
    s, got = HC.HealthState.new(), []
    for i, v, n_on, u, u_prev in _with_prev(periods):
        out = HC.observe(f, s, i, v, n_on, u, u_prev)
        if out is not None:
            got.append(out)
    return got, s


def test_the_integer_weights_are_twelve_times_the_inverse_covariances():
    """For each subset of a period's three v_o differences (neighbours share a sample: covariance
    sigma_v^2 tridiag(-1, 2, -1)), 12 times the inverse of the kept block is an integer matrix."""
    T = np.diag([2.0] * 3) - np.diag([1.0] * 2, 1) - np.diag([1.0] * 2, -1)
    for mask in range(1, 8):
        keep = [k for k in range(3) if mask >> k & 1]
        inv = np.zeros((3, 3))
        inv[np.ix_(keep, keep)] = np.linalg.inv(T[np.ix_(keep, keep)])
        assert np.allclose(HC.W12[mask], 12 * inv, atol=1e-12), mask


CASES = [(24.0, 0.55, 1.0, 1.0), (24.0, 0.55, 2.5, 0.7), (12.0, 0.55, 1.0, 1.0), (100.0, 0.30, 1.0, 1.0),
         (200.0, 0.35, 1.0, 1.0)]


@pytest.mark.parametrize("R, d, R_C, C", CASES)
def test_c_equals_its_emulator_bit_for_bit(monitor, R, d, R_C, C):
    """Random switch patterns, CCM and DCM, a healthy and an aged capacitor: every closed
    window's outputs and the running sums after the run are the emulator's, bit for bit."""
    spec, f, _ = monitor
    periods, _, _ = _periods(spec, R, d, np.random.default_rng(int(R)), 3 * WINDOW + 17, R_C, C)
    got_c, s_c = _run_c(monitor, periods)
    got_e, s_e = _run_emulator(f, periods)
    assert len(got_c) == 3 and got_c == got_e
    assert list(s_c.A) == s_e.A and list(s_c.g) == s_e.g and s_c.n == s_e.n == 17


@pytest.mark.parametrize("R, d, R_C, C", CASES)
def test_agrees_with_the_float_monitor(monitor, R, d, R_C, C):
    """The same samples through pinn/health.py's float64 monitor: ESR/ESR_0 and C/C_0 within
    0.05 of the estimate's sigma (measured: at most 0.012 sigma; the differences come from the
    integer grids, the solve agrees with float64 to ~5e-7), the sigmas within 0.5 %, and the
    same steady verdicts and flags."""
    spec, f, _ = monitor
    periods, q, N = _periods(spec, R, d, np.random.default_rng(7 + int(R)), 2 * WINDOW, R_C, C)
    got, _ = _run_emulator(f, periods)
    mon = H.HealthMonitor(spec)
    for k, (i, v, n_on, u) in enumerate(periods):
        mon.observe([(a / 2 ** q["i_L"], b / 2 ** q["v_C"]) for a, b in zip(i, v)], n_on / N, k, u)
    assert len(mon.estimates) == len(got) == 2
    for e, o in zip(mon.estimates, got):
        esr, esr_sigma = o["ESR_ratio"] / 2 ** HC.Q_OUT, o["ESR_sigma"] / 2 ** HC.Q_OUT
        c, c_sigma = o["C_ratio"] / 2 ** HC.Q_OUT, o["C_sigma"] / 2 ** HC.Q_OUT
        assert abs(esr - e.ESR_ratio) <= 0.05 * e.ESR_sigma and esr_sigma == pytest.approx(e.ESR_sigma, rel=5e-3)
        assert abs(c - e.C_ratio) <= 0.05 * e.C_sigma and c_sigma == pytest.approx(e.C_sigma, rel=5e-3)
        assert (o["steady"], o["ESR_high"], o["C_low"]) == (int(e.steady), int(e.ESR_high), int(e.C_low))


def test_aged_capacitor_raises_the_esr_flag_in_c(monitor):
    """ESR at 2.5x, 24 ohm, every period on first: the C's window reads about 2.5 and latches
    ESR_high; a healthy capacitor's does not."""
    spec, _, _ = monitor
    aged, _, _ = _periods(spec, 24.0, 0.55, np.random.default_rng(3), 2 * WINDOW, 2.5, 1.0, pattern=1)
    healthy, _, _ = _periods(spec, 24.0, 0.55, np.random.default_rng(3), 2 * WINDOW, 1.0, 1.0, pattern=1)
    got_aged, s_aged = _run_c(monitor, aged)
    got_healthy, s_healthy = _run_c(monitor, healthy)
    assert abs(got_aged[-1]["ESR_ratio"] / 2 ** HC.Q_OUT - 2.5) < 4 * got_aged[-1]["ESR_sigma"] / 2 ** HC.Q_OUT
    assert s_aged.ESR_high == 1 and got_aged[-1]["ESR_high"] == 1
    assert s_healthy.ESR_high == 0 and s_healthy.C_low == 0


def test_extreme_inputs_stay_defined_and_bit_exact(monitor):
    """Samples anywhere in int32 (the ISR's scaling spans the ADC's full scale, wider than the
    envelope the monitor saturates them to), duties at the ends, both patterns: the sanitized
    C traps nothing and equals the emulator (a window with no ESR step saturates its sigma
    instead of dividing by zero)."""
    spec, f, _ = monitor
    rng = np.random.default_rng(11)
    i_lo, i_hi = -2 ** 31, 2 ** 31 - 1
    v_lo, v_hi = -2 ** 31, 2 ** 31 - 1
    periods = []
    for k in range(3 * WINDOW):
        kind = k % 3
        i = [int(x) for x in rng.integers(i_lo, i_hi, 4)] if kind else [0, 0, 0, 0]
        v = [int(x) for x in rng.integers(v_lo, v_hi, 4)] if kind != 1 else [v_hi] * 4
        periods.append((i, v, int(rng.integers(0, f.ticks + 1)), int(rng.integers(0, 2))))
    periods += [([0] * 4, [v_lo] * 4, f.ticks // 2, 1)] * (2 * WINDOW)     # nothing to see: DCM, a flat v_o
    got_c, _ = _run_c(monitor, periods)
    got_e, _ = _run_emulator(f, periods)
    assert got_c == got_e and len(got_c) >= 2
    assert got_c[-1]["ESR_sigma"] == 2 ** 31 - 1 and not got_c[-1]["ESR_high"]


def test_a_window_that_could_overflow_is_refused(spec):
    spec = dataclasses.replace(spec, health=Health(window_periods=10 ** 6))
    with pytest.raises(PecgenError, match="health.window_periods"):
        compile_spec(spec, with_pinn=False)


def test_the_normalisation_by_halves_equals_one_place_at_a_time(monitor, tmp_path):
    """pec_xf_norm finds its shift by halves (7 tests on the worst path, not 32); it must give
    the emulator's m and e, which shifts one place at a time, at every boundary of both searches
    and on random p over |p| < 2^63."""
    spec, _, _ = monitor
    comp = compile_spec(spec, with_pinn=False)
    (tmp_path / "pecgen_xf.h").write_text(comp.files["pecgen_xf.h"])
    (tmp_path / "norm.c").write_text(
        '#include "pecgen_xf.h"\n'
        "void norm(const int64_t *p, int32_t n, int32_t *m, int32_t *e) {\n"
        "    int32_t k;\n"
        "    for (k = 0; k < n; ++k) { pec_xf_t r = pec_xf_norm(p[k], 3); m[k] = r.m; e[k] = r.e; }\n"
        "}\n")
    lib = tmp_path / "libnorm.so"
    subprocess.run(["gcc", *STRICT, "-O2", "-shared", "-fPIC", "-fsanitize=undefined", "-fno-sanitize-recover=all",
                    "-o", str(lib), "norm.c"], cwd=tmp_path, check=True, capture_output=True)
    edges = [s * (2 ** b + o) for b in range(63) for o in (-1, 0, 1) for s in (1, -1)]
    rng = np.random.default_rng(5)
    rand = [int(x) >> int(k) for x, k in zip(rng.integers(-2 ** 63 + 1, 2 ** 63 - 1, 4000, dtype=np.int64),
                                             rng.integers(0, 63, 4000))]
    p = [x for x in edges + rand + [0, 1, -1] if -2 ** 63 < x < 2 ** 63]
    n = len(p)
    m, e = (ctypes.c_int32 * n)(), (ctypes.c_int32 * n)()
    ctypes.CDLL(str(lib)).norm((ctypes.c_int64 * n)(*p), n, m, e)
    want = [HC.xf_norm(x, 3) for x in p]
    assert [(a, b) for a, b in zip(m, e)] == [(w.m, w.e) for w in want]


def test_the_audit_prices_the_monitor_from_its_c(monitor):
    """`pecgen audit` prices <spec>_health_observe and the window's solve on CPU2, where the
    firmware runs them. The estimate's software-float calls are counted in the C; the observe
    inventory assumes the C written out, without loops: checked here."""
    from codegen.timing.audit import audit
    spec, _, _ = monitor
    spec = dataclasses.replace(spec, health=dataclasses.replace(spec.health, every=16))
    comp = compile_spec(spec, with_pinn=False)
    c = comp.files[f"{spec.name}_health.c"]
    observe = HC._function_text(c, f"int16_t {spec.name}_health_observe(")
    assert observe.count("for (") == 2                 # the four samples and the three differences
    assert observe.count("+= (int64_t)") == 27 and observe.count("W12[mask]") == 27
    calls = HC.xf_calls(c)
    assert calls["mul"] >= 20 and calls["div"] >= 4 and calls["sqrt"] == 2
    a = audit(comp)
    fns = a["functions"]
    obs, est = fns[f"{spec.name}_health_observe"], fns[f"{spec.name}_health_estimate"]
    assert obs["core"] == est["core"] == "CPU2"
    assert obs["budget_cycles"] == spec.health.every * a["period_cycles"]
    assert est["budget_cycles"] == spec.health.every * spec.health.window_periods * a["period_cycles"]
    assert 500 < obs["cycles"] < 2000 and est["cycles"] > obs["cycles"]
    # reading every period instead costs the core accordingly
    every1 = dataclasses.replace(spec, health=dataclasses.replace(spec.health, every=1))
    a1 = audit(compile_spec(every1, with_pinn=False))
    assert a1["cpu_load_fraction"]["CPU2"] > a["cpu_load_fraction"]["CPU2"]
    assert a1["functions"][f"{spec.name}_health_observe"]["fits"] is (obs["cycles"] <= a["period_cycles"]) is False
    assert a1["cpu_load_fraction"]["CPU2"] - a["cpu_load_fraction"]["CPU2"] == pytest.approx(
        (obs["cycles"] * (1 - 1 / 16) + est["cycles"] * (1 - 1 / 16) / WINDOW) / a["period_cycles"])
