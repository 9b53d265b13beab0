"""``pecgen new``: a complete starting spec from four numbers (issue 10, item 2).

Every value is derived from V_in, V_o, the rated power and the switching frequency, and the
spec says how in its comments. It is a starting point for a real design: the parasitics are
assumed, and the passives should be checked against the parts that are bought.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import design
from .errors import SpecError
from .spec import Converter, derived_envelope

RIPPLE_I = 0.3          # inductor ripple, peak to peak, as a fraction of the input current
RIPPLE_V = 0.005        # output ripple from the capacitor, as a fraction of V_o
STEP_DEV = 0.01         # v_o deviation for a full-load step, at the outer loop's crossover


@dataclass(frozen=True)
class Design:
    name: str
    V_in: float
    V_o: float
    P: float
    f_s: float
    R_load: float
    D: float
    L: float
    C: float
    L_why: str
    C_why: str


def _round2(x: float) -> float:
    """Two significant digits: what a parts catalogue offers."""
    e = math.floor(math.log10(x))
    return round(x / 10 ** e, 1) * 10 ** e


def derive(name: str, V_in: float, V_o: float, P: float, f_s: float) -> Design:
    for field, v in (("--vin", V_in), ("--vout", V_o), ("--power", P), ("--fsw", f_s)):
        if not v > 0:
            raise SpecError(field, f"{v:g} is not positive", "give a positive value with its unit, e.g. 5V")
    if V_o <= V_in:
        raise SpecError("--vout", f"{V_o:g} V is not above V_in = {V_in:g} V; a boost only steps up", "raise --vout")
    T = 1 / f_s
    D = 1 - V_in / V_o
    I_in, I_o = P / V_in, P / V_o
    L = _round2(V_in * D * T / (RIPPLE_I * I_in))
    f_c = f_s / 150
    C_ripple = I_o * D * T / (RIPPLE_V * V_o)
    C_step = I_o / (2 * math.pi * f_c * STEP_DEV * V_o)
    C = _round2(max(C_ripple, C_step))
    return Design(name, V_in, V_o, P, f_s, V_o ** 2 / P, D, L, C,
                  f"V_in D T / ({RIPPLE_I:g} I_in): {RIPPLE_I * 100:g} % ripple of the {I_in:.3g} A input current",
                  f"the larger of {RIPPLE_V * 100:g} % output ripple ({C_ripple * 1e6:.3g} uF) and a {STEP_DEV * 100:g} % "
                  f"deviation for a full-load step at the {f_c / 1e3:.3g} kHz outer loop ({C_step * 1e6:.3g} uF)")


def render(d: Design) -> str:
    from .emit import template_env
    conv = Converter(V_in=d.V_in, V_o_ref=d.V_o, L=d.L, C=d.C, R_load=d.R_load, R_L=0.02, R_C=0.005)
    env = derived_envelope(conv, 1 / d.f_s)
    _, R_crit = design.ccm_boundary(d.V_in, d.V_o, 1 / d.f_s, d.L)
    return template_env().get_template("new_spec.yaml.j2").render(
        d=d, env=env, R_crit=R_crit, i_peak=env.i_L[1], beta=min(1.0, round((1 / d.f_s) / 1e-3, 6)),
        v_ov=round(1.25 * d.V_o, 3), v_cmax=round(1.5 * d.V_o, 3), uvlo=(round(0.7 * d.V_in, 3), round(0.75 * d.V_in, 3)),
        f_pi=round(design.boost_resonance(d.V_in, d.V_o, d.L, d.C) / 3, 1))
