"""The generated firmware in the loop (issue 13): periods per second with the real ISR,
board set-up and CPU2 task against the driverlib fake, beside its SIL twin (the step at
`--impl c`, with what CPU2 hands it: sim.firmware.sil_twin) on the same scenarios in the same
run, and whether the two decided alike in every period.

    python bench/bench_firmware_loop.py [SPEC] [--json]
"""
from __future__ import annotations

import time

import common  # noqa: E402  (puts the repository on sys.path)

from codegen.pipeline import compile_spec  # noqa: E402
from codegen.spec.parse import load_spec  # noqa: E402
from sim.firmware import FirmwareMPC, sil_twin  # noqa: E402
from sim.loop import run  # noqa: E402

SCENARIOS = ("step_cr_200_to_500", "steady_12ohm", "startup", "fault_output_short")


def main() -> int:
    a = common.parser(__doc__).parse_args()
    spec = load_spec(a.spec)
    comp = compile_spec(spec)
    fw = FirmwareMPC(comp)
    sil = sil_twin(fw)          # the SIL step the firmware must equal (the identifier's hand-over, the split plant)
    rows = []
    for name in SCENARIOS:
        sc = spec.scenario(name)
        t0 = time.perf_counter()
        rf = run(spec, sc, fw)
        t1 = time.perf_counter()
        rc = run(spec, sc, sil)
        t2 = time.perf_counter()
        n = len(rf.decision)
        upto = int(rf.hw_trip.argmax()) if rf.hw_trip.any() else n
        rows.append({"scenario": name, "periods": n, "firmware_periods_per_s": round(rf.periods_per_s),
                     "sil_periods_per_s": round(rc.periods_per_s), "wall_ratio_firmware_over_sil": round((t1 - t0) / (t2 - t1), 3),
                     "differing_decisions_before_a_hardware_trip": int((rf.decision[:upto] != rc.decision[:upto]).sum()),
                     "hardware_trips": len(fw.trips)})

    def show(r):
        print(f"{'scenario':<22} {'periods':>8} {'firmware/s':>11} {'SIL/s':>8} {'ratio':>6} {'differing':>9} {'hw trips':>8}")
        for x in r["rows"]:
            print(f"{x['scenario']:<22} {x['periods']:>8} {x['firmware_periods_per_s']:>11,} {x['sil_periods_per_s']:>8,} "
                  f"{x['wall_ratio_firmware_over_sil']:>6.2f} {x['differing_decisions_before_a_hardware_trip']:>9} "
                  f"{x['hardware_trips']:>8}")
    return common.finish({"spec": spec.name, "rows": rows}, a.json, show)


if __name__ == "__main__":
    raise SystemExit(main())
