"""sim/ against an independent circuit simulator: ngspice on `pecgen netlist`'s netlist."""
import shutil
import subprocess

import numpy as np
import pytest

from sim.netlist import netlist
from sim.plant import Load, Plant
from sim.tuning import periodic_steady_state, plant_params

pytestmark = pytest.mark.skipif(shutil.which("ngspice") is None, reason="needs ngspice (make test installs it)")

PERIODS = 300
LAST = 60


def _sim(spec, n_on, R, x0):
    p = plant_params(spec)
    plant = Plant(p, Load("cr", R), *x0)
    T = p.period_ticks * p.tick
    v_avg, ripple = [], []
    for k in range(PERIODS):
        plant.trace = [] if k >= PERIODS - LAST else None
        v0 = plant.x[1]
        i1, v1, _, _ = plant.period(1, n_on)
        if plant.trace is not None:
            v_avg.append(0.5 * (v0 + v1) + p.R_C * p.C * (v1 - v0) / T)
            currents = [c for *_, a, b, _ in plant.trace for c in (a, b)]
            ripple.append(max(currents) - min(currents))     # i_L is monotone within an interval
    return float(np.mean(v_avg)), float(np.mean(ripple)), T


def _ngspice(spec, n_on, R, x0, tmp_path):
    out = tmp_path / "out.txt"
    cir = tmp_path / "boost.cir"
    p = plant_params(spec)
    cir.write_text(netlist(spec, n_on / p.period_ticks, R, periods=PERIODS, i_L0=x0[0], v_C0=x0[1], output=str(out)))
    subprocess.run(["ngspice", "-b", str(cir)], check=True, capture_output=True, timeout=300)
    data = np.loadtxt(out)
    t, v, i = data[:, 0], data[:, 1], data[:, 3]
    T = p.period_ticks * p.tick
    sel = t >= (PERIODS - LAST) * T
    v_avg = np.trapezoid(v[sel], t[sel]) / (t[sel][-1] - t[sel][0])
    period = np.floor(t / T).astype(int)
    ripple = [i[period == k].max() - i[period == k].min() for k in range(PERIODS - LAST, PERIODS)]
    return float(v_avg), float(np.mean(ripple))


@pytest.mark.parametrize("R, n_on, mode", [(12.0, 83, "CCM"), (500.0, 37, "DCM")])
def test_ngspice_agrees_with_sim(spec, tmp_path, R, n_on, mode):
    p = plant_params(spec)
    x0 = periodic_steady_state(p, Load("cr", R), n_on)
    x0 = (x0[0], x0[1] * 0.97)          # start off the steady state: both must follow the same transient
    v_sim, ripple_sim, _ = _sim(spec, n_on, R, x0)
    v_ng, ripple_ng = _ngspice(spec, n_on, R, x0, tmp_path)
    assert abs(v_ng / v_sim - 1) < 0.01, (mode, v_sim, v_ng)
    assert abs(ripple_ng / ripple_sim - 1) < 0.03, (mode, ripple_sim, ripple_ng)


def test_netlist_command_writes_a_netlist(tmp_path, capsys):
    from pecgen.cli import main

    from .conftest import SPEC
    out = tmp_path / "x.cir"
    assert main(["netlist", str(SPEC), "--duty", "0.4", "--load-ohm", "50", "-o", str(out)]) == 0
    text = out.read_text()
    assert "L1 nL sw 1e-05" in text and "Rload out 0 50" in text and ".tran" in text
