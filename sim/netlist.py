"""A SPICE netlist of the spec's converter (for an independent check with ngspice).

Open loop at a fixed duty: V_in, the inductor with its DCR, a voltage-controlled switch
(R_on), the diode as a near-ideal junction (emission coefficient 0.05) in series with V_F
and R_D, the capacitor with its ESR, and a resistive load. Initial conditions let a run
start at a given state (e.g. the periodic steady state of sim/).
"""
from __future__ import annotations

from codegen.spec.schema import Spec

from .tuning import plant_params


def netlist(spec: Spec, duty: float, R_load: float, periods: int = 400, i_L0: float = 0.0, v_C0: float = 0.0,
            output: str = "pecgen_out.txt") -> str:
    p = plant_params(spec, saturation=())          # a linear inductor (L1 below)
    T = p.period_ticks * p.tick
    t_on = round(duty * p.period_ticks) * p.tick
    step = p.tick / 4
    return "\n".join([
        f"* pecgen netlist: spec '{spec.name}', open loop, d = {duty:g}, R = {R_load:g} ohm",
        f"Vin in 0 DC {p.V_in:.12g}",
        f"RL in nL {max(p.R_L, 1e-9):.12g}",
        f"L1 nL sw {p.L:.12g} IC={i_L0:.12g}",
        "S1 sw 0 gate 0 SWQ",
        f".model SWQ SW(RON={max(p.R_on, 1e-6):.12g} ROFF=1e7 VT=0.5 VH=0.1)",
        f"Vg gate 0 PULSE(0 1 0 1e-10 1e-10 {max(t_on - 2e-10, 1e-10):.12g} {T:.12g})",
        "D1 sw na DIDEAL",
        ".model DIDEAL D(IS=1e-12 N=0.05 RS=0)",
        f"VF na nb DC {p.V_F:.12g}",
        f"RD nb out {max(p.R_D, 1e-9):.12g}",
        f"RC out nc {max(p.R_C, 1e-9):.12g}",
        f"C1 nc 0 {p.C:.12g} IC={v_C0:.12g}",
        f"Rload out 0 {R_load:.12g}",
        ".options method=gear maxord=2 reltol=1e-5 abstol=1e-10 vntol=1e-7",
        f".tran {step:.6g} {periods * T:.12g} 0 {step:.6g} UIC",
        ".control",
        "run",
        f"wrdata {output} v(out) i(L1)",
        "quit",
        ".endc",
        ".end",
        "",
    ])
