# boost_3v3_5v_500khz: a starting spec written by `pecgen new` from V_in = 3.3 V, V_o = 5.0 V,
# P = 10.0 W and f_sw = 500.0 kHz. Every value below is derived from those four
# (codegen/design/new.py); check the passives and the parasitics against the parts you buy.
name: boost_3v3_5v_500khz
description: >-
  3.3 V -> 5.0 V boost, 10.0 W, 500.0 kHz (pecgen new).

converter:
  V_in: 3.3 V
  V_o_ref: 5.0 V
  # L = V_in D T / (0.3 I_in): 30 % ripple of the 3.03 A input current
  L: 2.5 uH
  # C = the larger of 0.5 % output ripple (54.4 uF) and a 1 % deviation for a full-load step at the 0.333 kHz outer loop (1.91e+04 uF)
  C: 19000.0 uF
  R_load: 2.5 ohm   # rated load: V_o^2 / P
  # assumed parasitics: measure or take them from the datasheets
  R_L: 5.45 mohm   # a DCR that loses 0.5 % of the rated power
  R_C: 5.0 mohm   # 5 mohm, or 0.5 % of the rated load

sampling:
  f_sw: 500.0 kHz
  # above 70.0 kHz the ISR cannot decide every switching period: it decides every
  # 10 (50.0 kHz), and the prediction spans those 10 periods (docs/timing.md)
  pwm_periods: 10

controller:
  model: pwm
  current_term: average
  # duty_set derived from the operating range (codegen/spec/formulas.py) on whole ticks of the
  # 200-tick PWM period; a step of one duty moves i_L by V_o dT / L per switching period,
  # 10 times over in one control period: M duties keep that near 2.0 ripples (codegen/design/new.py)
  M: 11
  # trailing-edge PWM only (the ePWM's set at zero, clear at CMPA): M candidates, not the
  # paper's 2M with off-first periods too; about two thirds of the ISR's cycles ('both': 2M)
  patterns: on_first
  # Eq. 28's arg-min: the structured solver evaluates 2 duties of D around the minimiser
  # its locator finds: the smallest window whose decisions equal the enumeration's (within
  # 0.1 % near-ties) on `pecgen verify`'s 100,000 vectors
  solver_window: 2
  # the v_o sample at a period's start carries the ESR drop R_C i_L of the diode's current
  # (the period before ended off): the step corrects it to v_C (docs/simulation.md)
  esr_compensation: true
  # the diode's drop (plant.diode_V_F, 0.45 V) is 13.6 % of V_in: the model carries it, with
  # the diode's and the switch's resistances (without it the step over-predicts the off interval's
  # current, and the start-up stops short of V_o)
  model_diode: true
  # w_v = min(0.25, w_i C / (20 L)): the current term must outweigh the voltage term's pull on
  # the duty (the boost's right half-plane zero, seen in one period) by 10x (codegen/design/new.py)
  # lambda_d: 0.02 for 1 A of input current or more, less with its square below (codegen/design/new.py)
  # lambda_di = w_i / (2 x 10): damps the alternation of the current from one control period to the
  # next; the change it weighs spans 10 switching periods (docs/timing.md)
  weights: {w_v: 0.25, w_i: 0.5, lambda_u: 0.001, lambda_d: 0.02, lambda_di: 0.025}
  load_estimator:
    beta: 0.02         # T_s / 1 ms: the load estimate averages over about 1 ms
    current: diode_average
  voltage_loop:         # gains derived for this C and duty, around the fast MPC current loop
    crossover: 333 Hz   # f_s / 150
    phase_margin: 60 deg
    i_ref_max: 7.8 A    # 0.6 of the envelope's i_L high: room for the ripple under the trip

# operating envelope (range analysis, the current limit, the ratings): V_in +-20 %, loads from
# 5.0 % to 125.0 % of the rated power, i_L up to twice the input current at the heaviest
# load and lowest V_in plus one period's rise, v_C up to 2 V_o. Nominal duty 0.34; the CCM/DCM
# boundary load at nominal V_in is 16.88 ohm
envelope:
  V_in: [2.64 V, 3.96 V]
  i_L: [-1.3 A, 13.0 A]
  v_C: [0.0 V, 10.0 V]
  R_load: [2.0 ohm, 50.0 ohm]

target:
  name: c28x            # TMS320F28379D, 200 MHz CPU, 100 MHz ePWM clock
  unroll: true

# the cheapest partition (DESIGN §8): the load estimate, the outer voltage loop, d_ss and the
# model coefficients run every 10 periods on CPU2; the ISR keeps the prediction and the arg-min
rates:
  update_every: 10

# the simulated plant (sim/): what the controller's model does not know. The switch and the
# diode lose 0.5 % of the rated power each at the input current; the diode's 0.45 V drop and the
# ADC (12 bits, 0.5 LSB of noise, full scales from the envelope) are the defaults
plant:
  R_on: 5.45 mohm
  diode_R_D: 5.45 mohm

ratings:
  i_L_peak: 13.0 A        # the envelope's i_L high
  v_o_max: 6.25 V          # 25 % above V_o
  v_C_max: 7.5 V          # a capacitor rated 1.5 V_o
  uvlo: [2.31 V, 2.475 V]  # 70 % / 75 % of V_in
  retry_after: 1 ms

# the voltage-mode PI the report compares against: the first that a PI (k_p, k_i >= 0) can give
# on this plant, of a crossover at a third of the output filter's resonance, a fifth, a tenth, a
# twentieth, then above it, each with a margin from 85 deg down to 45, then 88 and 89.5 (tuned by
# pecgen new; well below the resonance the plant's phase nears 0 and only a margin near 90 is left)
baseline_pi:
  crossover: 161.0 Hz
  phase_margin: 85 deg

scenarios:              # loads per unit of the rated load
  # each run lasts 8 time constants of the slower loop (outer loop or PI), at least 5 ms, after
  # its start or its load step at 1 ms: the plant's steady state is not quite the controller's
  steady_full: {load: cr, value: 1 pu, duration: 9.0 ms}
  steady_light: {load: cr, value: 0.1 pu, duration: 9.0 ms}
  step_down: {load: cr, value: 1 pu, steps: [[1 ms, 0.2 pu]], duration: 9.0 ms}
  step_up: {load: cr, value: 0.2 pu, steps: [[1 ms, 1 pu]], duration: 9.0 ms}
  # start-up: twice the time to charge C from V_in to V_o at the current limit, plus 3 ms
  startup: {load: cr, value: 1 pu, start: precharged, duration: 21.0 ms}

# The PINN (parameter estimator) needs a trained model: set pinn.enabled: true and run
# `pecgen train SPEC`; without it the step uses the nominal L and C above.
