"""drift_l80_c70: IAE of the MPC with PINN updates, with the spec's nominal model, and with
an oracle that knows the drifted L and C exactly (the best any estimator could do), so the
PINN's benefit is read against what is attainable (target: PINN / nominal <= 0.7).

    python bench/bench_drift.py [SPEC] [--json]
"""
from __future__ import annotations

import json
import sys

import common  # noqa: E402  (puts the repository on sys.path)

ROOT = common.ROOT

from codegen import fixed as F  # noqa: E402
from codegen.model import nominal_model_params  # noqa: E402
from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec import load_spec  # noqa: E402
from sim.controllers import GeneratedMPC  # noqa: E402
from sim.loop import run  # noqa: E402
from sim.metrics import metrics  # noqa: E402

SCENARIO = "drift_l80_c70"


class OracleMPC(GeneratedMPC):
    """The generated step with the plant's true (drifted) L and C as its coefficients."""

    def __init__(self, comp, scale: dict[str, float]):
        super().__init__(comp, adaptive=False)
        self.name = "mpc-oracle"
        spec = comp.spec
        true = dict(nominal_model_params(spec))
        T, c = spec.T_s, spec.converter
        L, C = c.L * scale.get("L", 1.0), c.C * scale.get("C", 1.0)
        true.update(TsL=T / L, TsC=T / C, CTs=C / T)
        self.true = true

    def reset(self, v_o: float) -> None:
        super().reset(v_o)
        for k, v in self.true.items():
            setattr(self.P, k, F.quantise(v, self.q_param[k]))


def main() -> int:
    ap = common.parser(__doc__)
    a = ap.parse_args()
    spec = load_spec(a.spec)
    comp = compile_spec(spec)
    sc = spec.scenario(SCENARIO)
    ctls = [GeneratedMPC(comp, adaptive=True), GeneratedMPC(comp, adaptive=False), OracleMPC(comp, dict(sc.plant_scale))]
    ctls[1].name = "mpc-nominal"
    rows = {c.name: metrics(spec, run(spec, sc, c)) for c in ctls}
    iae = {k: m["iae_v_s"] for k, m in rows.items()}
    res = {"scenario": SCENARIO, "iae_v_s": iae, "pinn_over_nominal": round(iae["mpc"] / iae["mpc-nominal"], 3),
           "oracle_over_nominal": round(iae["mpc-oracle"] / iae["mpc-nominal"], 3), "target": 0.7}
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in iae.items():
            print(f"  {k:<12} IAE {v * 1e6:8.3f} uV s")
        print(f"  PINN / nominal = {res['pinn_over_nominal']}   oracle / nominal = {res['oracle_over_nominal']}"
              f"   (target <= {res['target']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
