# TI PMLKBOOSTEVM boost stage under PINN+FCS-MPC control: the paper's Table I (Section IV).
name: pmlkboostevm
description: >-
  12 V -> 24 V boost, 10 uH / 1030 uF, 600 kHz sampling, M = 10 duties (paper, Table I).

converter:
  V_in: 12 V
  V_o_ref: 24 V
  L: 10 uH
  C: 1030 uF
  R_load: 100 ohm
  # The paper states no parasitics. Assumed: R_L = 20 mohm, a typical DCR of a shielded
  # 10 uH power inductor rated for ~5 A; R_C = 5 mohm, the effective ESR of a 1030 uF
  # bank of parallel aluminium-polymer and ceramic capacitors.
  R_L: 20 mohm
  R_C: 5 mohm

sampling:
  f_s: 600 kHz          # T_s = 1.67 us, one control period per switching period

controller:
  model: pwm            # DESIGN §3.5: the switch is on for d*T_s within each period
  # D, |D| = M = 10 (Eq. 28): covers DCM at 500 ohm (d ~ 0.22) to CCM at 12 ohm (d ~ 0.5).
  duty_set: [0.10, 0.18, 0.26, 0.34, 0.42, 0.50, 0.58, 0.66, 0.74, 0.82]
  weights:              # Eq. 27
    w_v: 1.0            # 1/V^2
    w_i: 0.5            # 1/A^2
    lambda_u: 0.001
    lambda_d: 0.5
  load_estimator:       # Eq. 23-25
    beta: 0.02
    current: diode_average
  voltage_loop:         # i_L,ref = V_o^2 G / V_in + k_p e_v + integral
    k_p: 0.5 A/V
    k_i: 500 A/(V*s)
    integrator_limit: 4 A
    i_ref_max: 12 A

# Operating envelope for range analysis: every input is saturated to it in the C.
envelope:
  V_in: [9 V, 15 V]
  i_L: [-2 A, 16 A]
  v_C: [0 V, 50 V]
  R_load: [10 ohm, 1000 ohm]

target:
  name: c28x            # TMS320F28379D, C28x + FPU32 + TMU, 200 MHz
  clock: 200 MHz
  pwm_clock: 100 MHz    # EPWMCLK: 10 ns counter step
  # Emit the 2M = 20 candidates straight-line (constants inlined) rather than as two
  # bounded loops: ~18 % fewer instructions, ~4x the code (ISR code runs from RAM).
  unroll: true
