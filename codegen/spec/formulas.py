"""Design formulas of the ideal boost, on plain numbers (no spec): what the spec derives
when a field is omitted, and what the design rules check (issue 10).

``steady_state_duty`` also serves the sympy model (Eq. 26): it is plain arithmetic.
"""
from __future__ import annotations

import math


def steady_state_duty(V_in, V_o, R, R_L=0.0, R_C=0.0):
    """d_ss(R) (Eq. 26): the CCM duty with the parasitics."""
    return 1 - (V_in / V_o) * (1 + (R_L + R_C) / R)


def ccm_boundary(V_in: float, V_o: float, T_s: float, L: float) -> tuple[float, float]:
    """The ideal boost's boundary: K = 2L/(R T_s) against K_crit = D(1-D)^2, D = 1 - V_in/V_o.
    Returns (K_crit, R_crit): loads above R_crit run in DCM."""
    D = 1 - V_in / V_o
    K_crit = D * (1 - D) ** 2
    return K_crit, 2 * L / (T_s * K_crit)


def dcm_duty(V_in: float, V_o: float, R: float, L: float, T_s: float) -> float:
    """The duty that holds V_o in DCM: M = V_o / V_in, D = sqrt(K M (M - 1)), K = 2 L / (R T_s)."""
    M = V_o / V_in
    return math.sqrt(2 * L / (R * T_s) * M * (M - 1))


def required_duty_range(V_in: tuple[float, float], V_o: float, R_load: tuple[float, float], L: float,
                        T_s: float, R_L: float = 0.0, R_C: float = 0.0) -> tuple[float, float]:
    """The duties an envelope needs: the largest at the lowest V_in and heaviest load (CCM,
    Eq. 26), the smallest at the highest V_in and lightest load (CCM or DCM, whichever holds)."""
    d_hi = steady_state_duty(V_in[0], V_o, R_load[0], R_L, R_C)
    _, R_crit = ccm_boundary(V_in[1], V_o, T_s, L)
    d_lo = (steady_state_duty(V_in[1], V_o, R_load[1], R_L, R_C) if R_load[1] <= R_crit
            else dcm_duty(V_in[1], V_o, R_load[1], L, T_s))
    return float(d_lo), float(d_hi)


START_DUTY = 0.05   # the derived duty set reaches down to here: at start-up v_o ~ V_in, and any larger duty raises i_L


def derived_duty_set(d_lo: float, d_hi: float, M: int) -> tuple[float, ...]:
    """M duties evenly spaced over the needed range with a margin at each end (at the bottom
    the lightest load's duty less 10 %, or START_DUTY where that is lower: from a precharged
    start, v_o ~ V_in, the off interval barely lowers i_L, and a bottom duty of 0.23 let a
    5 V -> 12 V design's inrush pass its 8 A trip; at the top 10 % of the headroom above
    the largest d_ss),
    rounded to 1e-6: uniform to far better than the structured solver's 1 % of a step
    (1e-3 broke that for a 0.04 step)."""
    lo = max(0.01, min(START_DUTY, 0.9 * d_lo))
    hi = min(0.95, d_hi + 0.1 * (1 - d_hi))
    if M == 1:
        return (round((lo + hi) / 2, 6),)
    return tuple(round(lo + k * (hi - lo) / (M - 1), 6) for k in range(M))


def tick_duty_set(d_lo: float, d_hi: float, M: int, ticks: int) -> tuple[float, ...]:
    """:func:`derived_duty_set`'s range on whole ePWM ticks of a ``ticks``-tick period: M duties
    a whole number of ticks apart (the range over M - 1, rounded), counted down from its top
    (rounded up to a tick), so the bottom lies within half a step per duty of the range's
    (which has its margin below the lightest load's duty). Where they would reach below one
    tick they start at one tick, and the top lies above the range's (`pecgen new` picks an M
    that fits). A uniform set, as the structured solver needs."""
    lo, hi = derived_duty_set(d_lo, d_hi, 2)
    top, bottom = math.ceil(hi * ticks - 1e-9), max(1, math.ceil(lo * ticks - 1e-9))
    if M == 1:
        return (top / ticks,)
    step = max(1, round((top - bottom) / (M - 1)))
    start = max(1, top - (M - 1) * step)
    return tuple((start + j * step) / ticks for j in range(M))


def outer_loop_gains(crossover_hz: float, phase_margin_deg: float, C: float, D: float) -> tuple[float, float]:
    """PI gains of the outer voltage loop around a fast inner current loop: the plant from
    i_L,ref to v_C is (1 - D) / (s C) near crossover, so |L(j w_c)| = 1 and the phase margin
    give k_p = w_c C sin(PM) / (1 - D) and k_i = k_p w_c tan(90 deg - PM)."""
    w = 2 * math.pi * crossover_hz
    pm = math.radians(phase_margin_deg)
    k_p = w * C * math.sin(pm) / (1 - D)
    return k_p, k_p * w * math.tan(math.pi / 2 - pm)


def boost_resonance(V_in: float, V_o: float, L: float, C: float) -> float:
    """The CCM output filter's resonance, f0 = (1 - D) / (2 pi sqrt(L C)), D = 1 - V_in/V_o."""
    return (V_in / V_o) / (2 * math.pi * math.sqrt(L * C))


def startup_iae_bound(V_in: float, v_start: float, V_o: float, C: float, R: float, I_max: float,
                      dt: float = 1e-7) -> float:
    """The least IAE (V s) of a start-up from ``v_start`` to ``V_o`` into ``R`` for any
    controller whose period-average inductor current stays at or below ``I_max``: lossless,
    the input power is at most V_in I_max, so C dv/dt <= V_in I_max / v - v / R; the fastest
    rise follows that bound, and IAE = the integral of V_o - v until v reaches V_o. (The
    switch, the diode and the DCR only slow it.)"""
    if V_in * I_max <= V_o * V_o / R:
        return math.inf              # the rated current cannot carry the load at V_o
    v, iae = v_start, 0.0
    while v < V_o:
        iae += (V_o - v) * dt
        v += (V_in * I_max / v - v / R) / C * dt
    return iae


# --- sizing the passives: pecgen new's rules, and what `pecgen check` compares a spec with ---
RIPPLE_I = 0.3          # inductor ripple, peak to peak, as a fraction of the input current
RIPPLE_V = 0.005        # output ripple from the capacitor, as a fraction of V_o
STEP_DEV = 0.01         # v_o deviation for a full-load step, at the outer loop's crossover


def inductor_for_ripple(V_in: float, V_o: float, P: float, f_sw: float, ripple: float = RIPPLE_I) -> float:
    """L = V_in D T_sw / (ripple I_in): the inductor whose ripple is ``ripple`` of the input
    current in CCM."""
    D = 1 - V_in / V_o
    return V_in * D * (1 / f_sw) / (ripple * (P / V_in))


def capacitor_for(V_in: float, V_o: float, P: float, f_sw: float, f_c: float) -> tuple[float, float]:
    """(C for RIPPLE_V output ripple, C for a STEP_DEV deviation on a full-load step at the
    outer loop's crossover f_c): I_o D T_sw / (RIPPLE_V V_o) and I_o / (2 pi f_c STEP_DEV V_o)."""
    D = 1 - V_in / V_o
    I_o = P / V_o
    return I_o * D * (1 / f_sw) / (RIPPLE_V * V_o), I_o / (2 * math.pi * f_c * STEP_DEV * V_o)

