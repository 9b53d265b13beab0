"""The windowed identifier (pinn/identifier.py, issue 12) against the physical limit and the
baselines: trains it (seeded, timed), exports it to ONNX (checked with onnxruntime), then at the
nominal design, per excitation (steady, dither) and window length, its RMS error over noise
realisations against the Cramér-Rao bound of the same window, the share of windows its gate
takes, and (on the first few of the same noisy windows) the least-squares fit and the EKF.
Four samples per period, the spec's ADC noise, the exact switched model (as the CRLB's).
Then the transfer to sim/'s switching plant (its losses, the tick grid, the ADC's quantiser):
the identifier trained on the controller's circuit and one trained with the plant's losses,
at the nominal parameters and at the drift scenario's (L 80 %, C 70 %)."""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import finish, parser

from codegen.core import contract
from codegen.spec.parse import load_spec
from pinn import identifier as ID
from pinn.train import export_onnx


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--periods", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--trials", type=int, default=200, help="noise realisations per window")
    ap.add_argument("--baseline-trials", type=int, default=3,
                    help="of those, how many the least-squares fit and the EKF also see (0: none)")
    ap.add_argument("--ekf-trials", type=int, default=50,
                    help="of those, how many the EKF sees (at least --baseline-trials; its pass takes about a second)")
    ap.add_argument("--ekf-drift-prior", action="store_true",
                    help="also the EKF with the identifier's own prior (the drift ranges' centre and spread)")
    ap.add_argument("--baseline-max-periods", type=int, default=1024,
                    help="the baselines only on windows up to this long (a 4096-period fit takes minutes)")
    ap.add_argument("--epochs", type=int, default=ID.IdentifierConfig.epochs)
    ap.add_argument("--plant-periods", type=int, default=1024)
    ap.add_argument("--plant-trials", type=int, default=40)
    a = ap.parse_args()
    spec = load_spec(a.spec)
    t0 = time.perf_counter()
    ident = ID.train(spec, ID.IdentifierConfig(epochs=a.epochs), progress=not a.json)
    with tempfile.TemporaryDirectory() as tmp:
        ort_err = export_onnx(ident.model, Path(tmp) / "identifier.onnx",
                              ID.windows(spec, np.random.default_rng(0), 8, 64, "dither").X,
                              contract.training_hash(spec))
    res = {"spec": spec.name, "seconds": ident.seconds, "total_seconds": round(time.perf_counter() - t0, 1),
           "onnx_max_abs_error_vs_torch": ort_err, "val": ident.val, "windows": []}
    for kind in ("steady", "dither"):
        for N in a.periods:
            bt, et = (a.baseline_trials, a.ekf_trials) if N <= a.baseline_max_periods else (0, 0)
            res["windows"].append(ID.against_limit(spec, ident, kind, N, a.trials, baselines_trials=bt,
                                                   ekf_trials=et, ekf_drift_prior=a.ekf_drift_prior))
    with_losses = ID.train(spec, ID.IdentifierConfig(epochs=a.epochs, physics="plant"), progress=not a.json)
    res["plant_seconds"] = with_losses.seconds
    res["plant"] = [ID.on_plant(spec, net, kind, a.plant_periods, a.plant_trials, scale=scale)
                    for net in (ident, with_losses) for scale in (None, {"L": 0.8, "C": 0.7})
                    for kind in ("steady", "dither")]

    def pct(v):
        return f"{100 * v:.3g}%"

    def human(r):
        print(f"identifier: data {r['seconds']['data']} s, training {r['seconds']['training']} s; "
              f"ONNX vs torch {r['onnx_max_abs_error_vs_torch']:.2g}")
        print("held-out windows (drift envelope): RMS " + ", ".join(f"{p} {pct(v / 100)}" for p, v in
                                                                     r["val"]["rms_pct"].items())
              + "; z spread " + ", ".join(f"{p} {v:.2f}" for p, v in r["val"]["z_spread"].items()))
        for w in r["windows"]:
            print(f"\n{w['excitation']}, {w['periods']} periods, {w['trials']} noise realisations (nominal design)")
            print(f"  {'':<5} {'RMS':>9} {'mean':>9} {'sigma':>9} {'taken':>6} {'CRLB':>9} {'RMS/CRLB':>8}"
                  + (f" {'LS RMS':>9} {'EKF RMS':>9}  (same {w['baselines_trials']})" if "ls_rms_rel" in w else ""))
            for p in ID.PARAMS:
                line = (f"  {p:<5} {pct(w['rms_rel'][p]):>9} {pct(w['mean_rel'][p]):>9} {pct(w['sigma_rel'][p]):>9} "
                        f"{100 * w['taken'][p]:>5.0f}% {pct(w['crlb_rel'][p]):>9} {w['rms_over_crlb'][p]:>8.2f}")
                if "ls_rms_rel" in w:
                    line += (f" {pct(w['ls_rms_rel'][p]):>9} {pct(w['ekf_rms_rel'][p]):>9}"
                             f"  (identifier {pct(w['identifier_rms_rel_same_windows'][p])})")
                print(line)
            if "ekf_rms_rel_all" in w:
                print(f"  EKF on {w['ekf_trials']} windows: " + ", ".join(
                    f"{p} {pct(w['ekf_rms_rel_all'][p])} (identifier {pct(w['identifier_rms_rel_ekf_windows'][p])})"
                    for p in ID.PARAMS))
            if "ekf_drift_prior_rms_rel" in w:
                print(f"  EKF with the identifier's prior, same {w['ekf_trials']} windows: " + ", ".join(
                    f"{p} {pct(w['ekf_drift_prior_rms_rel'][p])}" for p in ID.PARAMS))
        print(f"\non sim/'s switching plant through the ADC model ({r['plant'][0]['periods']} periods, "
              f"{r['plant'][0]['trials']} windows each): mean error / RMS, * the gate takes it")
        print(f"  {'trained on':<10} {'plant':<15} {'excitation':<10} " + " ".join(f"{p:>17}" for p in ID.PARAMS))
        for w in r["plant"]:
            cells = [f"{pct(w['mean_rel'][p])} / {pct(w['rms_rel'][p])}{'*' if w['taken'][p] > 0.5 else ' '}"
                     for p in ID.PARAMS]
            scale = ", ".join(f"{k} {100 * v:g} %" for k, v in w["scale"].items()) or "nominal"
            print(f"  {w['physics']:<10} {scale:<15} {w['excitation']:<10} " + " ".join(f"{c:>17}" for c in cells))
    return finish(res, a.json, human)


if __name__ == "__main__":
    sys.exit(main())
