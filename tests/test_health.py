"""Capacitor health (issue 12 item 6a, pinn/health.py): the ESR and C estimates from the four
samples of each period (on first or off first), and the end-of-life flags in the loop."""
import dataclasses

import pytest

from codegen.spec.schema import Health
from pinn.health import HealthMonitor, MonitoredMPC, crossing_time, firmware_twin
from sim.loop import run
from sim.plant import Load, Plant
from sim.tuning import periodic_steady_state, plant_params


def _monitor_on_plant(spec, R_C_factor, C_factor, R, d, periods=256, pattern=lambda k: 1):
    """The monitor on exact samples (no ADC) from an on-first periodic steady state, period k
    run with the switch pattern ``pattern(k)`` (default: every period on first)."""
    spec = dataclasses.replace(spec, health=Health(window_periods=periods))
    p = plant_params(spec, {"R_C": R_C_factor, "C": C_factor})
    n_on = round(d * p.period_ticks)
    x = periodic_steady_state(p, Load("cr", R), n_on)
    plant = Plant(p, Load("cr", R), *x)
    plant.sampling = plant.sampling_off_first = True
    mon = HealthMonitor(spec)
    for k in range(periods):
        plant.period(pattern(k), n_on)
        mon.observe(plant.samples, n_on / p.period_ticks, k, pattern(k))
    return mon.estimates[-1]


@pytest.mark.parametrize("R_C_factor", [1.0, 2.5])
def test_esr_from_the_turn_off_step_on_exact_samples(spec, R_C_factor):
    """Noise-free samples of a CCM steady state at 24 ohm: ESR/ESR_0 within 0.5 % where C is
    nominal (the plant's R_on, V_F and R_D are not in the monitor's model, and need not be;
    0.02 to 0.05 % measured). With C 30 % low, the prior on 1/C mis-scales the capacitor's
    charge over the half off interval, which the mid-off equation carries: +2.0 % at ESR_0
    and +0.8 % at 2.5 ESR_0 measured, so within 3 % and 1.2 % (the flag's threshold is 2x)."""
    assert _monitor_on_plant(spec, R_C_factor, 1.0, 24.0, 0.55).ESR_ratio == pytest.approx(R_C_factor, rel=0.005)
    aged = _monitor_on_plant(spec, R_C_factor, 0.7, 24.0, 0.55).ESR_ratio
    assert aged == pytest.approx(R_C_factor, rel=0.03 / R_C_factor)


@pytest.mark.parametrize("name, pattern", [("off first", lambda k: 0), ("alternating", lambda k: k % 2)])
def test_esr_from_off_first_periods_on_exact_samples(spec, name, pattern):
    """Off-first periods carry the ESR step at the start (the diode takes the current) and at
    the turn-on: on noise-free samples at 24 ohm, every period off first or the patterns
    alternating, ESR/ESR_0 within 0.5 % where C is nominal (0.02 to 0.05 % measured), and at
    C = 0.7 C_0 within the on-first figure's 3 % (+2.0 % and +0.5 % measured at ESR_0)."""
    for R_C_factor in (1.0, 2.5):
        got = _monitor_on_plant(spec, R_C_factor, 1.0, 24.0, 0.55, pattern=pattern).ESR_ratio
        assert got == pytest.approx(R_C_factor, rel=0.005), name
        aged = _monitor_on_plant(spec, R_C_factor, 0.7, 24.0, 0.55, pattern=pattern).ESR_ratio
        assert aged == pytest.approx(R_C_factor, rel=0.03 / R_C_factor), name


def test_off_first_sampling_leaves_the_period_unchanged(spec):
    """Splitting an off-first period at its four instants (start, mid-off, turn-on, mid-on) gives
    the unsplit period's end state, and the turn-on sample is the state after the off interval
    alone; without ``sampling_off_first`` an off-first period records nothing."""
    p = plant_params(spec)
    n_on = round(0.55 * p.period_ticks)
    load = Load("cr", 24.0)
    x = periodic_steady_state(p, load, n_on)
    plain, split = Plant(p, load, *x), Plant(p, load, *x)
    plain.sampling = split.sampling = split.sampling_off_first = True
    end_plain, end_split = plain.period(0, n_on)[:2], split.period(0, n_on)[:2]
    assert plain.samples is None and len(split.samples) == 4
    assert end_split == pytest.approx(end_plain, rel=1e-12, abs=1e-12)
    i_on = Plant(p, load, *x)._off(x[0], x[1], p.period_ticks - n_on, [])[0]
    assert split.samples[2][0] == pytest.approx(i_on, rel=1e-12)


def test_ageing_capacitor_trips_the_esr_flag_within_10_ms_and_nothing_else_does(spec, comp):
    """capacitor_ageing: the ESR flag trips within 10 ms after the plant's ESR crosses
    health.ESR_max times nominal, and not before; the same monitor raises no flag on scenarios
    whose capacitor is healthy (bench/bench_health.py runs every scenario)."""
    sc = spec.scenario("capacitor_ageing")
    crossed = crossing_time(sc, "R_C", spec.health.ESR_max)
    assert crossed == pytest.approx(2e-3 + 20e-3 / 1.5)
    ctl = MonitoredMPC(comp)
    r = run(spec, sc, ctl)
    flagged = (ctl.health.first_flag["ESR_high"] - r.n_warm) * r.T
    assert crossed < flagged <= crossed + 10e-3
    # the compiled monitor (codegen/estimators/health.py) beside it, on the same samples: the same
    # windows, the same flag in the same period, every ESR estimate within 0.05 sigma
    assert ctl.c_first_flag == ctl.health.first_flag
    assert len(ctl.c_windows) == len(ctl.health.estimates)
    for c, e in zip(ctl.c_windows, ctl.health.estimates):
        assert abs(c["ESR_ratio"] / 2 ** 20 - e.ESR_ratio) <= 0.05 * e.ESR_sigma
    # steady_200ohm: light load, where the MPC runs off first in 98 % of periods (the monitor
    # read on-first periods alone before, and closed no window there)
    for name in ("steady_12ohm", "steady_200ohm", "step_cr_100_to_12", "drift_l80_c70"):
        ctl = MonitoredMPC(comp)
        run(spec, spec.scenario(name), ctl)
        assert ctl.health.estimates and not ctl.health.first_flag, name


def test_simulate_mpc_monitored_reports_health(capsys):
    """``pecgen simulate --controller mpc-monitored`` gives the monitor's estimates and flags."""
    import json

    from pecgen.cli import main

    from .conftest import SPEC
    assert main(["simulate", str(SPEC), "--scenario", "steady_12ohm", "--controller", "mpc-monitored", "--json"]) == 0
    h = json.loads(capsys.readouterr().out)["runs"][0]["health"]
    assert h["windows"] >= 1 and not h["C_low"] and not h["ESR_high"]
    assert abs(h["last"]["ESR_ratio"] - 1) < 4 * h["last"]["ESR_sigma"] < 0.25


def test_only_a_window_that_held_its_operating_point_may_flag(spec):
    """ESR at 2.5x on exact samples: a window at one load flags; a window whose second half runs
    at another load (a step inside it, which biases the fit) estimates but raises no flag."""
    spec = dataclasses.replace(spec, health=Health(window_periods=256))
    p = plant_params(spec, {"R_C": 2.5})
    n_on = round(0.55 * p.period_ticks)

    def run_window(loads):
        mon = HealthMonitor(spec)
        for half, R in enumerate(loads):
            plant = Plant(p, Load("cr", R), *periodic_steady_state(p, Load("cr", R), n_on))
            plant.sampling = True
            for k in range(128):
                plant.period(1, n_on)
                mon.observe(plant.samples, n_on / p.period_ticks, 128 * half + k)
        return mon
    held, stepped = run_window((24.0, 24.0)), run_window((24.0, 12.0))
    assert held.estimates[-1].steady and held.ESR_high
    assert not stepped.estimates[-1].steady and stepped.estimates[-1].ESR_ratio > 2.0 and not stepped.ESR_high


def test_the_firmware_runs_the_monitor_on_cpu2_from_its_own_socs(spec, comp):
    """The generated firmware wires the monitor (issue 12 item 6a: the firmware gets the flags):
    ePWM2/ePWM3 compare values from the gate tables fire SOC1-3 at the plant's instants (the fake
    checks every tick), the ISR hands one period in health.every to CPU2 in raw codes, and CPU2's
    monitor closes the same windows, bit for bit, as the SIL monitor beside the same step on the
    same samples; its latched ESR flag trips within 10 ms of the crossing."""
    from codegen.estimators import health as health_codegen
    from sim.firmware import FirmwareMPC
    sc = spec.scenario("capacitor_ageing")
    fw = FirmwareMPC(comp)
    rf = run(spec, sc, fw)
    sil = firmware_twin(comp)          # the monitor beside the firmware's step: the identifier's L handed over
    rs = run(spec, sc, sil)
    assert (rf.decision == rs.decision).all()
    assert fw.instant_mismatches == 0
    got = [{k: v for k, v in w.items() if k in dict(health_codegen.COut._fields_)} for w in fw.health_windows]
    assert len(got) == len(sil.c_windows) >= 10 and got == sil.c_windows
    first = next(k for k, w in enumerate(got) if w["ESR_high"])
    assert all(w["ESR_high"] for w in got[first:]) and not any(w["C_low"] for w in got)
    flagged = (fw.health_windows[first]["period"] - rf.n_warm) * rf.T
    crossed = crossing_time(sc, "R_C", spec.health.ESR_max)
    assert crossed < flagged <= crossed + 10e-3
    # a gate whose instants lie closer than the ADC converts (290 ns = 29 ticks) is never read, and
    # its compare values lie above TBPRD, so its SOCs never fire: the shipped D reads d = 0.42 to 0.58
    from codegen.core import contract
    from codegen.targets.c28x import firmware
    gates = firmware.health_gates(comp)
    tbprd = contract.tbprd(spec)
    assert comp.health.soc_ticks == 29
    assert [g["on"] for g in gates if g["observable"]] == [70, 84, 97] * 2          # u = 0, then u = 1
    assert all(min(g["mid1"], g["switch"], g["mid2"]) > tbprd for g in gates if not g["observable"])
