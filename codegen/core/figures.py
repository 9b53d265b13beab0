"""The figures ``pecgen check`` derives from a spec (DESIGN §6)."""
from __future__ import annotations

import math

from codegen.core import contract, model
from codegen.spec.schema import Spec


def derived_figures(spec: Spec) -> dict:
    """The converter's figures are the switching period's, T_pwm = T_s / sampling.pwm_periods:
    the CCM/DCM boundary R_crit = 2 L f_sw / (D (1 - D)^2), the ripple V_in D / (L f_sw) and the
    PWM's frequency. The cycle budget is the control period's (one ISR per T_s)."""
    conv, T_s, T_pwm = spec.converter, spec.T_s, spec.T_pwm
    d_ss = model.steady_state_duty(conv.V_in, conv.V_o_ref, conv.R_load, conv.R_L, conv.R_C)
    K_crit, R_crit = contract.ccm_boundary(conv.V_in, conv.V_o_ref, T_pwm, conv.L)
    D = 1 - conv.V_in / conv.V_o_ref
    K = 2 * conv.L / (conv.R_load * T_pwm)
    period = contract.pwm_period_ticks(spec)
    return {
        "T_s_us": round(T_s * 1e6, 6),
        "T_pwm_us": round(T_pwm * 1e6, 6),
        "pwm_periods": spec.pwm_periods,
        "d_ss_nominal": round(float(d_ss), 6),
        "ideal_duty": round(D, 6),
        "ccm_dcm_boundary_load_ohm": round(float(R_crit), 3),
        "nominal_mode": "CCM" if K > K_crit else "DCM",
        "K_nominal": round(K, 6),
        "K_crit": round(K_crit, 6),
        "inductor_ripple_pp_A": round(conv.V_in * D * T_pwm / conv.L, 6),
        "duty_set_size_M": len(spec.controller.duty_set),
        "candidates_per_period": len(spec.controller.patterns) * len(spec.controller.duty_set),
        "pwm_tbprd": period - 1,
        "duty_set_cmpa_values": len(set(contract.cmpa_table(spec, spec.controller.duty_set))),
        "pwm_frequency_hz": round(contract.pwm_frequency_hz(spec), 3),
        "pwm_frequency_error_pct": round(100 * (spec.target.pwm_clock_hz / period * T_pwm - 1), 4),
        "cycle_budget_per_period": math.floor(spec.target.clock_hz * T_s + 1e-9),   # as the audit counts it
        "envelope": {"derived": spec.envelope.derived, "V_in": spec.envelope.V_in, "i_L": spec.envelope.i_L,
                     "v_C": spec.envelope.v_C, "R_load": spec.envelope.R_load},
    }
