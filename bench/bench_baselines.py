"""MPC against PI baselines (issue 10, point 5): IAE and ripple on the paper's three load
steps, the large steps (12 <-> 100 ohm), the start-up and the steady states at 12, 200 and
500 ohm, the generated C in the loop, each figure the mean over several ADC noise seeds
(one FCS-MPC run is one dither pattern).

Two PIs: the spec's baseline_pi (for the shipped spec, 'auto': the best PI stable with 45 deg
at every load of the envelope) and a nominal design (--nominal, default 250 Hz / 60 deg at
the nominal load, the paper's style), with each one's worst margin over the envelope. A
second MPC is the spec's with ``controller.esr_compensation`` the other way (the v_o sample
corrected for its ESR drop, or not): ``mpc_esr`` or ``mpc_raw``. Each scenario also counts the
runs that meet its acceptance (settled, in band, no limit cycle, within ratings).

The start-up's figures come with the least IAE that any controller within the current rating
can reach (codegen.spec.formulas.startup_iae_bound), so a ratio target on it can be checked against
physics."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import yaml
from common import add_set_option, apply_sets, finish, parser

from codegen.pipeline import compile_spec
from codegen.spec import formulas as design
from codegen.spec.parse import parse_spec
from sim.loop import run, with_adc_seed
from sim.metrics import acceptance, metrics
from sim.simulate import make_controller
from sim.tuning import pi_margins, scenario_ripple_floor, tune_pi

SCENARIOS = ("step_cc_1a_to_0a2", "step_cc_0a2_to_1a", "step_cr_200_to_500", "step_cr_12_to_100",
             "step_cr_100_to_12", "startup", "steady_12ohm", "steady_200ohm", "steady_500ohm")


def _spec(path: Path, baseline: dict | None = None, esr: bool | None = None, sets: list[str] = ()):
    data = apply_sets(yaml.safe_load(path.read_text()), list(sets))
    if baseline is not None:
        data["baseline_pi"] = baseline
    if esr is not None:
        data["controller"]["esr_compensation"] = esr
    return parse_spec(data, path.stem, path.read_bytes(), str(path.parent))


def _worst(spec) -> dict:
    t = tune_pi(spec)
    rows = pi_margins(spec, t.k_p, t.k_i)
    return {"k_p": t.k_p, "k_i": t.k_i, "unstable_at_ohm": [r["R_ohm"] for r in rows if not r["stable"]],
            "least_phase_margin_deg": min(r["phase_margin_deg"] for r in rows if r["stable"]) if any(
                r["stable"] for r in rows) else None,
            "lowest_crossover_hz": min(r["crossover_hz"] for r in rows)}


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--seeds", type=int, default=3, help="ADC noise seeds per figure (default 3)")
    ap.add_argument("--nominal", default="250 Hz,60 deg", help="the nominal PI's crossover,margin")
    add_set_option(ap)
    a = ap.parse_args()
    path = Path(a.spec)
    fc, pm = a.nominal.split(",")
    nominal = {"crossover": fc.strip(), "phase_margin": pm.strip()}
    spec = _spec(path, sets=a.sets)
    specs = {"pi": spec, "pi_nominal": _spec(path, nominal, sets=a.sets)}
    names = [n for n in SCENARIOS if any(sc.name == n for sc in spec.scenarios)]
    res = {"spec": path.stem, "set": a.sets, "seeds": a.seeds, "baselines": {k: _worst(s) for k, s in specs.items()},
           "scenarios": {}}
    other = not spec.controller.esr_compensation
    alt = res["other_mpc"] = "mpc_esr" if other else "mpc_raw"
    specs[alt] = _spec(path, esr=other, sets=a.sets)
    comps = {"mpc": compile_spec(spec), alt: compile_spec(specs[alt])}
    runs = (("mpc", spec), (alt, specs[alt]), ("pi", spec), ("pi_nominal", specs["pi_nominal"]))
    for name in names:
        acc = {k: {"iae": [], "ripple": [], "accepted": [], "sse": []} for k, _ in runs}
        for k in range(a.seeds):
            for who, s in runs:
                ctl = make_controller(s, "mpc" if who in comps else "pi", comp=comps.get(who))
                noisy = with_adc_seed(s, k)   # the controllers stay the spec's: the PINN's hash covers the seed
                m = metrics(noisy, run(noisy, noisy.scenario(name), ctl))
                acc[who]["iae"].append(m["iae_v_s"])
                acc[who]["ripple"].append(m["ripple_pp_v"])
                acc[who]["sse"].append(m["steady_state_error_v"])
                acc[who]["accepted"].append(float(not acceptance(noisy, name, m)))
        print(f"  {name} done", file=sys.stderr, flush=True)
        row = {k: {m: float(np.mean(v)) for m, v in d.items()} for k, d in acc.items()}
        for mpc, who in (("mpc", "pi"), ("mpc", "pi_nominal"), (alt, "pi"), (alt, "mpc")):
            row[f"{mpc}/{who}"] = {m: row[mpc][m] / row[who][m] if row[who][m] > 0 else math.inf
                                   for m in ("iae", "ripple")}
        floor = scenario_ripple_floor(spec, spec.scenario(name))
        if floor is not None:
            row["floor"] = {**floor.as_dict(), "mpc/floor": row["mpc"]["ripple"] / floor.floor_v,
                            "pi/floor": row["pi"]["ripple"] / floor.floor_v}
        res["scenarios"][name] = row
    if "startup" in res["scenarios"] and spec.scenario("startup").load == "cr":   # the bound is for a resistor
        res["startup_bound"] = _startup_bound(spec, res["scenarios"]["startup"])
    return finish(res, a.json, _human)


def _startup_bound(spec, row: dict) -> dict:
    """The least start-up IAE any controller can reach within the current rating
    (codegen.spec.formulas.startup_iae_bound: lossless, period-average i_L at the limit), at the
    trip level i_L_peak and at the MPC's own i_ref_max, against the measured IAEs."""
    sc = spec.scenario("startup")
    conv = spec.converter
    v0 = max(0.0, conv.V_in - spec.plant.V_F) if sc.start == "precharged" else 0.0
    out = {}
    for key, I_max in (("i_L_peak", spec.ratings.i_L_peak if spec.ratings else None),
                       ("i_ref_max", spec.controller.i_ref_max)):
        if I_max is None:
            continue
        b = design.startup_iae_bound(conv.V_in, v0, conv.V_o_ref, conv.C, sc.value, I_max)
        out[key] = {"I_max_a": I_max, "iae_bound": b, "mpc/bound": row["mpc"]["iae"] / b,
                    "pi/bound": row["pi"]["iae"] / b, "least_mpc/pi": b / row["pi"]["iae"]}
    return out


def _human(res: dict) -> None:
    for who, b in res["baselines"].items():
        print(f"{who}: k_p {b['k_p']:.4g} /V, k_i {b['k_i']:.4g} /(V s); unstable at {b['unstable_at_ohm'] or 'no load'}"
              f"; least phase margin {b['least_phase_margin_deg']:.1f} deg where stable; lowest crossover "
              f"{b['lowest_crossover_hz']:.4g} Hz")
    if res["set"]:
        print("spec changed for this run: " + "; ".join(res["set"]))
    print(f"means over {res['seeds']} ADC seeds; ratios below 1: the MPC is better")
    print(f"{'scenario':20s} {'IAE uV s: mpc':>14s} {'pi':>10s} {'pi_nom':>10s} {'ratio':>7s} {'ratio_nom':>9s} | "
          f"{'ripple mV: mpc':>14s} {'pi':>7s} {'pi_nom':>7s} {'ratio':>6s} {'ratio_nom':>9s}")
    for name, r in res["scenarios"].items():
        print(f"{name:20s} {r['mpc']['iae'] * 1e6:14.2f} {r['pi']['iae'] * 1e6:10.2f} {r['pi_nominal']['iae'] * 1e6:10.2f} "
              f"{r['mpc/pi']['iae']:7.3f} {r['mpc/pi_nominal']['iae']:9.3f} | {r['mpc']['ripple'] * 1e3:14.2f} "
              f"{r['pi']['ripple'] * 1e3:7.2f} {r['pi_nominal']['ripple'] * 1e3:7.2f} {r['mpc/pi']['ripple']:6.2f} "
              f"{r['mpc/pi_nominal']['ripple']:9.2f}")
    for key, b in res.get("startup_bound", {}).items():
        print(f"start-up bound at {key} = {b['I_max_a']:g} A (lossless, i_L at the limit): IAE >= "
              f"{b['iae_bound'] * 1e6:.0f} uV s; mpc {b['mpc/bound']:.3f}x, pi {b['pi/bound']:.3f}x of it; "
              f"no controller within it gets below {b['least_mpc/pi']:.3f}x the pi's")
    floors = {n: r["floor"] for n, r in res["scenarios"].items() if "floor" in r}
    if floors:
        print("ripple floor of the ePWM's tick (sim.tuning.ripple_floor): the least ripple of a controller that holds the "
              "band; the PI's steady-state error beside its ripple")
        for name, f in floors.items():
            r = res["scenarios"][name]
            (nb, eb, _), (na, ea, _) = f["below"], f["above"]
            print(f"  {name:16s} floor {f['floor_v'] * 1e3:6.2f} mV (tick {na}: v_C {ea * 1e3:+.1f} mV, tick {nb}: "
                  f"{eb * 1e3:+.1f} mV; band +-{f['band_v'] * 1e3:.0f} mV) | mpc {f['mpc/floor']:.3f}x, pi "
                  f"{f['pi/floor']:.3f}x | error: mpc {r['mpc']['sse'] * 1e3:.1f} mV, pi {r['pi']['sse'] * 1e3:.1f} mV")
    alt = res["other_mpc"]
    print(f"{alt}: controller.esr_compensation {'on' if alt == 'mpc_esr' else 'off'}; accepted: the share of runs "
          "meeting the scenario's acceptance")
    print(f"{'scenario':20s} {'IAE uV s':>9s} {'/ mpc':>6s} {'/ pi':>6s} | {'ripple mV':>9s} {'/ mpc':>6s} {'/ pi':>6s} | "
          f"{'accepted: mpc':>13s} {alt:>7s} {'pi':>5s}")
    for name, r in res["scenarios"].items():
        e = r[alt]
        print(f"{name:20s} {e['iae'] * 1e6:9.2f} {r[alt + '/mpc']['iae']:6.3f} {r[alt + '/pi']['iae']:6.3f} | "
              f"{e['ripple'] * 1e3:9.2f} {r[alt + '/mpc']['ripple']:6.2f} {r[alt + '/pi']['ripple']:6.2f} | "
              f"{r['mpc']['accepted']:13.2f} {e['accepted']:7.2f} {r['pi']['accepted']:5.2f}")


if __name__ == "__main__":
    sys.exit(main())
