"""Identification baselines against the physical limit (issue 12): a batch least-squares fit
(the maximum-likelihood estimate under the CRLB's noise model) and an extended Kalman filter
on [i_L, v_C, L, C, R, R_L, R_C] (pinn/baselines.py), of the same physics on the same
windows: their RMS errors over noise realisations against the Cramér-Rao bound
(pinn/identifiability.py). A ratio near 1 says the bound is attainable on that window.
Default: a load step, 4 samples per period, 4096 periods (about 80 s per trial on 2 cores)."""
from __future__ import annotations

import sys

from common import finish, parser

from codegen.spec.parse import load_spec
from pinn import baselines, identifiability


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--excitation", choices=identifiability.EXCITATIONS, default="load_step")
    ap.add_argument("--periods", type=int, default=4096)
    ap.add_argument("--samples-per-period", type=int, choices=sorted(identifiability.SAMPLINGS), default=4)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--prior-error", type=float, default=0.1, help="the fit's start: each parameter off by this")
    a = ap.parse_args()
    res = baselines.monte_carlo(load_spec(a.spec), a.excitation, a.periods, a.samples_per_period, a.trials,
                                prior_error=a.prior_error)

    def human(r):
        print(f"least squares vs CRLB: {r['excitation']}, {r['samples_per_period']} samples/period, {r['periods']} "
              f"periods, {r['trials']} noise realisations ({r['converged']} converged), prior off by "
              f"{100 * r['prior_error']:g} %")
        print(f"  {'':<6} {'LS RMS':>10} {'LS mean':>10} {'EKF RMS':>10} {'CRLB':>10} {'LS/CRLB':>8} {'EKF/CRLB':>8}")
        for p in identifiability.PARAMS:
            print(f"  {p:<6} {100 * r['rms_rel'][p]:>9.3g}% {100 * r['mean_rel'][p]:>9.3g}% "
                  f"{100 * r['ekf_rms_rel'][p]:>9.3g}% {100 * r['crlb_rel'][p]:>9.3g}% "
                  f"{r['rms_over_crlb'][p]:>8.2f} {r['ekf_rms_over_crlb'][p]:>8.2f}")
    return finish(res, a.json, human)


if __name__ == "__main__":
    sys.exit(main())
