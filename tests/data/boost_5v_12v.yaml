# A second design for the timing audit's check against simavr (tests/test_timing.py,
# bench/bench_audit.py): 5 V -> 12 V at 100 kHz, the controller settings of the shipped spec,
# the envelope derived, no PINN (the model coefficients are compiled into the step).
# Not tuned for closed loop: its gains are the shipped design's.
name: boost_5v_12v
description: >-
  5 V -> 12 V boost, 47 uH / 220 uF, 100 kHz sampling, M = 10 duties (timing-check design).

converter:
  V_in: 5 V
  V_o_ref: 12 V
  L: 47 uH
  C: 220 uF
  R_load: 14.4 ohm
  R_L: 30 mohm
  R_C: 10 mohm

sampling:
  f_s: 100 kHz

controller:
  model: pwm            # DESIGN §3.5: the switch is on for d*T_s within each period
  # Eq. 27's current term tracks the predicted period-AVERAGE inductor current: the
  # reference from power balance is an average current, and in DCM the sampled current
  # is zero whatever d is. 'sample' is the paper's literal form.
  current_term: average
  # D, |D| = M = 10 (Eq. 28): covers DCM at 500 ohm (d ~ 0.22) to CCM at 12 ohm (d ~ 0.5).
  duty_set: [0.10, 0.18, 0.26, 0.34, 0.42, 0.50, 0.58, 0.66, 0.74, 0.82]
  weights:              # Eq. 27
    w_v: 1.0            # 1/V^2
    w_i: 0.5            # 1/A^2
    lambda_u: 0.001
    # Eq. 26's d_ss is the CCM duty; in DCM (here above ~96 ohm) the right duty is far
    # lower, so a strong lambda_d pulls the converter off regulation: keep it a tie-breaker.
    lambda_d: 0.02
  load_estimator:       # Eq. 23-25
    # C/T_s = 618 A/V: one 15 mV ADC step in dv_C/dt is 9 A of "load current", so the
    # filter must average over ~1 ms (beta = T_s / 0.83 ms).
    beta: 0.002
    current: diode_average
  voltage_loop:         # i_L,ref = V_o^2 G / V_in + k_p e_v + integral
    # Outer loop around the (fast) MPC current loop, plant (1-D)/(s C): crossover 4 kHz,
    # 60 deg: k_p = 2 pi f_c C sin(60)/(1-D) = 45 A/V, k_i = k_p 2 pi f_c tan(30) = 6.5e5.
    k_p: 45 A/V
    k_i: 650000 A/(V*s)
    integrator_limit: 4 A
    i_ref_max: 12 A

# envelope: derived from the converter (codegen/spec/parse.py, derived_envelope)

target:
  name: c28x            # TMS320F28379D, C28x + FPU32 + TMU, 200 MHz
  clock: 200 MHz
  pwm_clock: 100 MHz    # EPWMCLK: 10 ns counter step
  # Emit the 2M = 20 candidates straight-line (constants inlined) rather than as two
  # bounded loops: ~18 % fewer instructions, ~4x the code (ISR code runs from RAM).
  unroll: true

# The plant the closed-loop simulations run against (sim/): non-idealities the
# controller's model does not know. Each is switched off by setting it to 0 / false.
plant:
  R_on: 15 mohm           # low-side MOSFET on-resistance
  rectifier: diode        # TPS55340-style asynchronous stage; 'synchronous' uses dead_time
  diode_V_F: 0.45 V       # Schottky forward drop
  diode_R_D: 20 mohm
  dead_time: 0 ns
  computation_delay: true # the decision from sample k is applied in period k+1
  adc:
    enabled: true
    bits: 12
    i_L_range: [-10 A, 60 A]  # covers the derived envelope (design rule: no clipping inside it)
    v_C_range: [0 V, 60 V]
    v_in_range: [0 V, 30 V]
    noise_lsb: 0.5        # rms, Gaussian, seeded
    seed: 1

# The paper's baseline: a voltage-mode PI, tuned on the linearised period map of the
# nominal plant (one-sample delay included) for this crossover and phase margin. A
# conventional voltage-mode type-II design crosses over well below the CCM output-filter
# resonance (f0 = (1-D)/(2 pi sqrt(LC)) = 784 Hz at D = 0.5): f_c = f0/3 ~ 250 Hz.
baseline_pi:
  crossover: 250 Hz
  phase_margin: 60 deg

metrics:
  settling_band_pct: 0.1  # settled: period-averaged v_o within +-0.1 % (24 mV) of V_o,ref for good
  steady_window: 0.5 ms   # ripple and steady-state error: the last 0.5 ms of a run

# Closed-loop scenarios (`pecgen simulate SPEC --list`). Load values: ohms for 'cr',
# amperes for 'cc'; steps: [time, new value]. 'steady' starts settled at the first load.
