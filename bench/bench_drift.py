"""Where the estimate pays (issue 12, item 6): on a scenario whose plant is not the spec's
nominal one, drift_l80_c70 (L -20 %, C -30 %: the default) or saturation_100_to_15 (a
saturating inductor, ``--scenario``), the IAE of the MPC with PINN updates, with the spec's
nominal model, with an oracle that knows the plant's L and C exactly (the best any estimator
could do; with a saturating inductor, L at each period's sampled current, from the plant's own
table), and with the
windowed identifier (pinn/identifier.py: the spec's committed model, run with onnxruntime, or
trained with the plant's losses; four ADC samples per on-first period, through its gate:
pinn/online.py), so each estimator's benefit is read against what is attainable (issue
12's target: identified / oracle <= 1.02). Each IAE is the mean over ADC noise seeds: a
finite-control-set loop's IAE moves by a few % with the realisation. Also the identifier's L
estimates and what its gate took (the last seed's run).

    python bench/bench_drift.py [SPEC] [--scenario NAME] [--json] [--no-identifier] [--train] [--seeds N]
                                [--every N] [--compiled] [--firmware]

``--firmware`` adds the generated F28379D firmware in the loop (sim.firmware.FirmwareMPC): its
CPU2 runs the PINN, the identifier's generated C and its gate, and hands the taken L to the step
(<spec>_ident_take), as on the chip.

The oracle's coefficients, like every estimate's, are saturated to the PINN's drift ranges
(pinn.L_range, ...): the step's Q formats are proven for those, so an L below 0.8 L_0 (in
saturation_100_to_15, above 4.8 A) is used as 0.8 L_0.
"""
from __future__ import annotations

import json
import sys

import common  # noqa: E402  (puts the repository on sys.path)
import numpy as np

ROOT = common.ROOT

from codegen.core.model import nominal_model_params  # noqa: E402
from codegen.fxp import fixed as F  # noqa: E402
from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402
from pinn import identifier as ID  # noqa: E402
from pinn.online import IdentifiedMPC  # noqa: E402
from sim.controllers import GeneratedMPC  # noqa: E402
from sim.loop import run, with_adc_seed  # noqa: E402
from sim.metrics import metrics, mid_ripple_current  # noqa: E402
from sim.tuning import plant_params  # noqa: E402

SCENARIO = "drift_l80_c70"


class OracleMPC(GeneratedMPC):
    """The generated step with the plant's true (drifted) L and C as its coefficients; with a
    saturating inductor, T_s/L from L at each period's sampled i_L."""

    def __init__(self, comp, sc):
        super().__init__(comp, adaptive=False)
        self.name = "mpc-oracle"
        self.spec = spec = comp.spec
        scale = dict(sc.plant_scale)
        self.plant = plant_params(spec, scale, saturation=sc.L_saturation)
        true = dict(nominal_model_params(spec))
        T, c = spec.T_s, spec.converter
        L, C = self._L(self.plant.L), c.C * scale.get("C", 1.0)
        true.update(TsL=T / L, TsC=T / C, CTs=C / T)
        self.true = true

    def _L(self, L: float) -> float:
        """L saturated to the drift range the step's Q formats hold (as params_from_pinn does)."""
        lo, hi = self.spec.pinn.L_range
        return min(max(L, lo * self.spec.converter.L), hi * self.spec.converter.L)

    def reset(self, v_o: float) -> None:
        super().reset(v_o)
        for k, v in self.true.items():
            setattr(self.P, k, F.quantise(v, self.q_param[k]))

    def _step_iq(self, i_L: int, v_C: int, v_in: int):
        if self.plant.L_saturation:
            L = self._L(self.plant.L_at(i_L * 2.0 ** -self.q_in["i_L"]))
            self.P.TsL = F.quantise(self.spec.T_s / L, self.q_param["TsL"])
        return super()._step_iq(i_L, v_C, v_in)


def true_L(plant, r, idc) -> list[float]:
    """The plant's L over each identifier window: the scaled nominal L, or, for a saturating
    inductor, its incremental L at the window's mean mid-ripple current
    (sim.metrics.mid_ripple_current; the ripple's slope is the small signal about that bias).
    Windows are counted in periods from the run's start, the warm-up included; a window that
    began in the warm-up (not recorded) counts from the first recorded period."""
    if not plant.L_saturation:
        return [plant.L] * len(idc.at)
    return [plant.L_at(mid_ripple_current(r, max(0, k0 - 1 - r.n_warm), max(1, k1 - r.n_warm)))
            for k0, k1 in zip(idc.since, idc.at)]


def main() -> int:
    ap = common.parser(__doc__)
    ap.add_argument("--no-identifier", action="store_true", help="without the windowed identifier")
    ap.add_argument("--train", action="store_true",
                    help="train the identifier (~3 min) even where the spec's model (pecgen train --identifier) exists")
    ap.add_argument("--window", type=int, default=256, help="the identifier's window, on-first periods")
    ap.add_argument("--compiled", action="store_true",
                    help="the identifier's features and network as their generated C (pinn.online.CompiledChain)")
    ap.add_argument("--every", type=int, default=None,
                    help="the identifier reads one period in this many (default: the spec's pinn.identifier.every)")
    ap.add_argument("--firmware-reads", action="store_true",
                    help="the identifier reads only the periods the firmware can sample (observable duties)")
    ap.add_argument("--firmware", action="store_true",
                    help="also the generated firmware, whose CPU2 hands the identifier's L to the step")
    ap.add_argument("--seeds", type=int, default=3, help="ADC noise realisations the IAE is averaged over")
    ap.add_argument("--scenario", default=SCENARIO, help=f"the scenario (default {SCENARIO}; saturation_100_to_15: "
                    "a saturating inductor)")
    a = ap.parse_args()
    if a.compiled and (a.train or a.no_identifier):
        ap.error("--compiled runs the committed identifier's generated C: drop --train and --no-identifier")
    spec = load_spec(a.spec)
    comp = compile_spec(spec)
    sc = spec.scenario(a.scenario)
    ctls = [GeneratedMPC(comp, adaptive=True), GeneratedMPC(comp, adaptive=False), OracleMPC(comp, sc)]
    ctls[1].name = "mpc-nominal"
    if a.firmware:
        from sim.firmware import FirmwareMPC
        ctls.append(FirmwareMPC(comp))
    if not a.no_identifier:
        path = spec.pinn.identifier_path
        if path is not None and path.exists() and not a.train:
            ident = ID.OnnxIdentifier(spec)           # the committed model, through onnxruntime
        else:
            ident = ID.train(spec, ID.IdentifierConfig(physics="plant"), progress=not a.json)
        ctls.append(IdentifiedMPC(comp, ident, a.window, every=a.every, compiled=a.compiled,
                                  firmware_reads=a.firmware_reads))
    # the IAE of a finite-control-set loop moves by a few % with the noise realisation: mean over ADC seeds
    per_seed = []
    for k in range(a.seeds):
        noisy = with_adc_seed(spec, k)
        runs = {c.name: run(noisy, sc, c) for c in ctls}
        per_seed.append({name: metrics(noisy, r)["iae_v_s"] for name, r in runs.items()})
    iae = {c.name: float(np.mean([s[c.name] for s in per_seed])) for c in ctls}
    res = {"scenario": sc.name, "seeds": a.seeds, "iae_v_s": iae, "iae_v_s_per_seed": per_seed,
           "pinn_over_nominal": round(iae["mpc"] / iae["mpc-nominal"], 3),
           "oracle_over_nominal": round(iae["mpc-oracle"] / iae["mpc-nominal"], 3)}
    if a.firmware:
        fw = ctls[3]
        res.update(firmware_over_oracle=round(iae[fw.name] / iae["mpc-oracle"], 3),
                   firmware_over_oracle_per_seed=[round(s[fw.name] / s["mpc-oracle"], 3) for s in per_seed],
                   firmware_taken=int(fw._from_cpu2.ident_taken), firmware_windows=len(fw.ident_windows),
                   firmware_L_last=fw.ident_windows[-1]["L"] if fw.ident_windows else None)
    if not a.no_identifier:
        idc = ctls[-1]
        true = {"L": true_L(ctls[2].plant, runs[idc.name], idc),
                "C": spec.converter.C * dict(sc.plant_scale).get("C", 1.0)}
        res.update(identified_over_oracle=round(iae["mpc-identified"] / iae["mpc-oracle"], 3),
                   identified_over_oracle_per_seed=[round(s["mpc-identified"] / s["mpc-oracle"], 3) for s in per_seed],
                   identified_over_nominal=round(iae["mpc-identified"] / iae["mpc-nominal"], 3), target=1.02,
                   windows=len(idc.estimates), taken=dict(zip(ID.PARAMS, map(int, idc.gate.taken))),
                   C_held=float(idc.gate.value[1]), C_true=true["C"])
        err = [e[0][0] / L - 1 for e, L in zip(idc.estimates, true["L"])]
        res.update(L_last=float(idc.estimates[-1][0][0]) if err else None, L_true=true["L"][-1] if err else None,
                   L_error_mean=float(np.mean(err)) if err else None,
                   L_error_worst=float(max(err, key=abs)) if err else None)
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in iae.items():
            print(f"  {k:<15} IAE {v * 1e6:8.3f} uV s (mean of {a.seeds} ADC seeds)")
        print(f"  PINN / nominal = {res['pinn_over_nominal']}   oracle / nominal = {res['oracle_over_nominal']}")
        if "firmware_over_oracle" in res:
            print(f"  firmware / oracle = {res['firmware_over_oracle']} (per seed {res['firmware_over_oracle_per_seed']}); "
                  f"CPU2 (last seed): {res['firmware_windows']} windows, {res['firmware_taken']} taken")
        if "identified_over_oracle" in res:
            print(f"  identified / oracle = {res['identified_over_oracle']} (target <= {res['target']}; per seed "
                  f"{res['identified_over_oracle_per_seed']}), "
                  f"identified / nominal = {res['identified_over_nominal']}")
            if res["L_last"] is None:
                print(f"  identifier (last seed): no window closed, taken {res['taken']}; C held at "
                      f"{res['C_held'] * 1e6:.0f} uF")
            else:
                print(f"  identifier (last seed): {res['windows']} windows, taken {res['taken']}; last L "
                      f"{res['L_last'] * 1e6:.4f} uH (true {res['L_true'] * 1e6:.4f}; over the windows mean "
                      f"{100 * res['L_error_mean']:+.2f} %, worst {100 * res['L_error_worst']:+.2f} %); C held at "
                      f"{res['C_held'] * 1e6:.0f} uF (true {res['C_true'] * 1e6:.0f}: not observable in these windows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
