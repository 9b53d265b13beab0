"""Any boost design (issue 10): `pecgen new` over a grid of designs, each built with `pecgen
build` (verification, the timing audit, the firmware in the loop, every scenario's
acceptance). Prints each design's verdict, its ISR cycles against the budget, and the
scenarios whose acceptance fails (the MPC's: the verdict's).

Default grid: V_in 3.3, 12 and 48 V; V_o 1.5, 2.5 and 4 times V_in; 5 and 200 W; 50 kHz
(18 designs, about 12 minutes on 2 cores with pecgen build's 100,000 verification vectors).
`pecgen new` sizes each design's solver window on those same vectors; the table gives it."""
from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

from common import finish, parser

from codegen.spec.parse import load_spec
from pecgen.cli import main as pecgen
from sim.metrics import acceptance


def design(tmp: Path, v_in: float, ratio: float, power: float, f_s: float, vectors: int = 100_000) -> dict:
    name = f"d_{v_in:g}v_{ratio:g}x_{power:g}w".replace(".", "p")
    spec = tmp / f"{name}.yaml"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()) as err:
        rc = pecgen(["new", "--vin", f"{v_in:g}V", "--vout", f"{round(v_in * ratio, 3):g}V", "--power", f"{power:g}W",
                     "--fsw", f"{f_s:g}Hz", "-o", str(spec), "--name", name])
    row = {"design": f"{v_in:g} V -> {v_in * ratio:.4g} V, {power:g} W, {f_s / 1e3:g} kHz"}
    if rc != 0:
        return {**row, "passed": False, "failing": ["pecgen new: " + err.getvalue().strip()]}
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        pecgen(["build", str(spec), "-o", str(tmp / f"b_{name}"), "--generated", str(tmp / f"g_{name}"),
                "--vectors", str(vectors), "--json"])
    res = json.loads(out.getvalue())
    isr = next(f for k, f in res["audit"]["functions"].items() if k.endswith("_isr"))
    s = load_spec(spec)
    scen = [f"{name} ({'; '.join(why)})" for name, runs in (res.get("simulation") or {}).items()
            for m in runs if m["controller"] == "mpc" for why in [acceptance(s, name, m)] if why]
    return {**row, "passed": res["passed"], "failing": res["failing"], "isr_cycles": isr["cycles"],
            "solver_window": s.controller.solver_window if s.controller.solver == "structured" else None,
            "isr_budget": isr["budget_cycles"], "failing_scenarios": scen}


def main() -> int:
    ap = parser(__doc__)
    ap.add_argument("--vin", type=float, action="append", help="input voltages (default 3.3, 12, 48)")
    ap.add_argument("--ratio", type=float, action="append", help="V_o / V_in (default 1.5, 2.5, 4)")
    ap.add_argument("--power", type=float, action="append", help="rated powers, W (default 5, 200)")
    ap.add_argument("--fsw", type=float, default=50e3, help="switching frequency, Hz (default 50 kHz)")
    ap.add_argument("--vectors", type=int, default=100_000,
                    help="verification vectors per design (default 100,000, pecgen build's own)")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="pecgen-designs-") as tmp:
        # (a value given twice is one design: dict.fromkeys keeps the first, in order)
        for v_in in dict.fromkeys(a.vin or (3.3, 12.0, 48.0)):
            for ratio in dict.fromkeys(a.ratio or (1.5, 2.5, 4.0)):
                for power in dict.fromkeys(a.power or (5.0, 200.0)):
                    rows.append(design(Path(tmp), v_in, ratio, power, a.fsw, a.vectors))
                    print(f"  {rows[-1]['design']}: {'PASS' if rows[-1]['passed'] else 'FAIL'}", file=sys.stderr)
    result = {"designs": rows, "passed": sum(r["passed"] for r in rows), "total": len(rows)}

    def human(r):
        print(f"pecgen new + pecgen build: {r['passed']} of {r['total']} designs pass")
        for d in r["designs"]:
            isr = (f"window {d['solver_window'] or '-'}  ISR {d['isr_cycles']:,.0f} / {d['isr_budget']:,.0f}"
                   if "isr_cycles" in d else "")
            why = "" if d["passed"] else "  fails: " + ", ".join(d.get("failing_scenarios") or d["failing"])
            print(f"  {d['design']:36s} {'PASS' if d['passed'] else 'FAIL'}  {isr}{why}")
    return finish(result, a.json, human)


if __name__ == "__main__":
    sys.exit(main())
