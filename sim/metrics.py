"""Closed-loop figures of merit (defined in docs/simulation.md).

All act on the period-averaged output voltage v̄_o (one value per PWM period, the
switching ripple averaged out) against V_o,ref, except the ripple, which uses the extremes
of v_o over every interval boundary.
"""
from __future__ import annotations

import numpy as np

from codegen.design.rules import scenario_short_circuit
from codegen.spec.schema import Spec

from .loop import RunResult


def step_time(spec: Spec, scenario_name: str) -> float:
    sc = spec.scenario(scenario_name)
    times = [t for t, _ in sc.steps + sc.vin_steps]
    return min(times) if times else 0.0


def _peak_deviation(spec: Spec, r: RunResult, e_after: np.ndarray, band: float) -> float:
    """max |v_o - V_o,ref| after the step. A run that starts away from regulation (start-up
    from a precharged or empty output) counts it from the first period inside the band, so
    the figure is the overshoot of the rise, not the initial distance (the same for every
    controller); a run that never reaches the band counts from its closest approach."""
    if not e_after.size:
        return 0.0
    if spec.scenario(r.scenario).start != "steady":
        inside = np.flatnonzero(np.abs(e_after) <= band)
        first = inside[0] if inside.size else int(np.argmin(np.abs(e_after)))    # never in band: its closest approach
        e_after = e_after[first:]
    return float(np.max(np.abs(e_after)))


def _within_ratings(spec: Spec, r: RunResult) -> dict:
    if spec.ratings is None:
        return {}
    rt = spec.ratings
    return {"within_ratings": bool(np.max(r.i_L_peak) <= rt.i_L_peak and np.max(r.v_o_max) <= rt.v_o_max
                                   and np.max(r.v_C) <= rt.v_C_max)}


def steady_window(spec: Spec, r: RunResult) -> np.ndarray:
    """The periods of the run's last ``metrics.steady_window``: where ripple and steady-state
    error are taken."""
    return r.t >= r.t[-1] + r.T - spec.metrics.steady_window


def metrics(spec: Spec, r: RunResult) -> dict:
    V = spec.converter.V_o_ref
    band = spec.metrics.settling_band_pct / 100 * V
    t0 = step_time(spec, r.scenario)
    after = r.t >= t0
    err = r.v_o_avg - V
    e_after = err[after]
    outside = np.nonzero(np.abs(e_after) > band)[0]
    t_after = r.t[after]
    if outside.size == 0:
        settling = 0.0
    else:
        last = outside[-1]
        settling = (t_after[last] + r.T - t0) if last + 1 < len(t_after) else float("nan")
    window = steady_window(spec, r)
    avg_window = r.v_o_avg[window]
    return {
        "scenario": r.scenario,
        "controller": r.controller,
        "step_time_s": t0,
        "settling_band_v": band,
        "settling_time_s": settling,
        "settled": bool(outside.size == 0 or outside[-1] + 1 < len(t_after)),
        "peak_deviation_v": _peak_deviation(spec, r, e_after, band),
        "iae_v_s": float(np.sum(np.abs(e_after)) * r.T),
        "ripple_pp_v": float(np.max(r.v_o_max[window]) - np.min(r.v_o_min[window])),
        "avg_pp_v": float(np.max(avg_window) - np.min(avg_window)),
        "steady_state_error_v": float(abs(np.mean(avg_window) - V)),
        "i_L_min_a": r.min_i_L,
        # the ratings (issue 11): true peaks over the whole run, and the time held off by a trip
        "i_L_peak_a": float(np.max(r.i_L_peak)),
        "v_o_peak_v": float(np.max(r.v_o_max)),
        "v_C_peak_v": float(np.max(r.v_C)),
        "held_off_s": float(np.count_nonzero(r.protect) * r.T),
        **_within_ratings(spec, r),
        "periods": int(len(r.t)),
        "periods_per_s": round(r.periods_per_s, 1),
    }


def _shorted(spec: Spec, sc) -> bool:
    """The scenario loads the output so hard that the boost cannot limit i_L (codegen.design.rules: the
    design rule on scenarios.<name>)."""
    return scenario_short_circuit(spec, sc) is not None


def acceptance(spec: Spec, scenario_name: str, m: dict) -> list[str]:
    """Why a run fails its scenario's acceptance (empty: it passes). 'regulate': settled,
    steady-state error within the settling band, no limit cycle (the period-averaged v_o's
    peak-to-peak in the steady window within the band), and within the ratings; 'protect'
    (a fault that does not clear): within the ratings."""
    sc = spec.scenario(scenario_name)
    band = m["settling_band_v"]
    why = []
    if sc.accept == "regulate":
        if not m["settled"]:
            why.append("not settled")
        if m["steady_state_error_v"] > band:
            why.append(f"steady-state error {m['steady_state_error_v'] * 1e3:.1f} mV > {band * 1e3:.0f} mV")
        if m["avg_pp_v"] > band:
            why.append(f"limit cycle: period-averaged v_o swings {m['avg_pp_v'] * 1e3:.1f} mV pp > {band * 1e3:.0f} mV")
    if spec.ratings is None:
        if sc.accept == "protect":
            why.append("no ratings: a 'protect' scenario needs the spec's ratings")
    elif not m.get("within_ratings", True):
        r = spec.ratings
        over = [f"i_L {m['i_L_peak_a']:.1f} A > {r.i_L_peak:g} A" if m["i_L_peak_a"] > r.i_L_peak else "",
                f"v_o {m['v_o_peak_v']:.1f} V > {r.v_o_max:g} V" if m["v_o_peak_v"] > r.v_o_max else "",
                f"v_C {m['v_C_peak_v']:.1f} V > {r.v_C_max:g} V" if m["v_C_peak_v"] > r.v_C_max else ""]
        why.append("beyond the ratings: " + ", ".join(x for x in over if x)
                   + (" (the input's, through the diode: no gate pattern limits it; see `pecgen check`)"
                      if m["i_L_peak_a"] > r.i_L_peak and _shorted(spec, sc) else ""))
    return why


def mid_ripple_current(r: RunResult, k0: int, k1: int) -> float:
    """The mean i_L at mid-ripple over recorded periods [k0, k1): (start + peak) / 2 of the
    on-first periods, whose start is the ripple's valley (the periods an identifier reads; an
    off-first period starts at its peak). All periods where none is on-first. A saturating
    inductor's incremental L at this current is the one the ripple's slopes see."""
    start, peak, u = (np.asarray(a[k0:k1], dtype=float) for a in (r.i_L, r.i_L_peak, r.u))
    mid = 0.5 * (start + peak)
    on_first = u == 1
    return float(np.mean(mid[on_first] if on_first.any() else mid))
