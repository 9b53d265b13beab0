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
  # Eq. 27's current term tracks the predicted period-AVERAGE inductor current: the
  # reference from power balance is an average current, and in DCM the sampled current
  # is zero whatever d is. 'sample' is the paper's literal form.
  current_term: average
  # D, |D| = M = 10 (Eq. 28): covers DCM at 500 ohm (d ~ 0.22) to CCM at 12 ohm (d ~ 0.5).
  duty_set: [0.10, 0.18, 0.26, 0.34, 0.42, 0.50, 0.58, 0.66, 0.74, 0.82]
  # Eq. 28's arg-min (controller.solver, left out: 'structured' where D allows it): per
  # switch state u, a bisection of D on the slope of a first-order model of J locates the
  # minimiser, one more test of the slope at the located duty says on which side J still
  # falls, and J is evaluated at that duty and its neighbour there (4 candidates, not 20;
  # the default window of 3 around it costs 513 cycles more; docs/timing.md). Measured on
  # 1,064,933 vectors: 0 decisions differ from the enumeration's beyond 0.1 % near-ties.
  # `pecgen verify` compares every decision with the enumeration of all 2M; 'solver:
  # enumerate' evaluates them all.
  solver_window: 2
  # The v_o sample steps by R_C i_L with the pattern the MPC chose (the diode conducts at the
  # sample after an on-first period): 'true' corrects it to v_C (docs/simulation.md). Without
  # it, and without lambda_di below, the MPC held a limit cycle at 12 ohm that failed
  # steady_12ohm and step_cr_100_to_12.
  esr_compensation: true
  # The v_C the outer loop and the prediction start from: the last step's prediction of this
  # sample plus observer_gain times the sample's difference from it. One LSB of v_C is 14.6 mV,
  # and k_p turns each code the sample flips by into 0.65 A of i_L,ref, five times the load
  # current at 200 ohm; 0.25 passes a quarter of it (the noise by sqrt(K / (2 - K)) = 0.38).
  # The load estimator keeps the sample itself. 1: no observer (docs/simulation.md).
  observer_gain: 0.25
  weights:              # Eq. 27
    w_v: 1.0            # 1/V^2
    w_i: 0.5            # 1/A^2
    lambda_u: 0.001
    # Eq. 26's d_ss is the CCM duty; in DCM (here above ~96 ohm) the right duty is far
    # lower, so a strong lambda_d pulls the converter off regulation: keep it a tie-breaker.
    lambda_d: 0.02
    # Not in Eq. 27: lambda_di (i_L^{k+2} - i_L^{k+1})^2, in CCM only. Tracking the period
    # average alone, the end current mirrors the start's error, and at 12 ohm the duty swung
    # across D from one period to the next (docs/simulation.md). w_i / 2 damps it: the 12 ohm
    # IAE halves. It costs the step 170 cycles.
    lambda_di: 0.25     # 1/A^2
  load_estimator:       # Eq. 23-25
    # C/T_s = 618 A/V: one 15 mV ADC step in dv_C/dt is 9 A of "load current", so the
    # filter must average over ~1 ms (beta = T_s / 0.83 ms).
    beta: 0.002
    current: diode_average
  voltage_loop:         # i_L,ref = V_o^2 G / V_in + k_p e_v + integral
    # Outer loop around the (fast) MPC current loop, plant (1-D)/(s C): the gains are derived,
    # k_p = 2 pi f_c C sin(PM)/(1-D) = 44.8 A/V, k_i = k_p 2 pi f_c tan(90 - PM) = 6.5e5.
    # A slower loop passes less of the v_C sample's LSB to i_L,ref, but slows the steps: at
    # 1.5 kHz the steps' IAE is 2.5 to 5 times this one's (docs/simulation.md).
    crossover: 4 kHz
    phase_margin: 60 deg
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
  # With controller.solver: enumerate, emit the 2M = 20 candidates straight-line (constants
  # inlined) rather than as two bounded loops: fewer cycles, ~4x the code (ISR code runs
  # from RAM). The structured solver's window is a loop over run-time indices either way.
  unroll: true

# Ratings the step protects (docs/protection.md): a trip holds the switch off for the
# whole period; the ePWM's own trip zone (CMPSS comparators) comes on top, in hardware.
ratings:
  i_L_peak: 14 A        # over-current trip: above i_L,ref,max = 12 A plus the ~1 A ripple
  v_o_max: 30 V         # over-voltage trip, 25 % above V_o,ref
  v_C_max: 35 V         # the output capacitors' voltage rating
  uvlo: [8 V, 8.5 V]    # under-voltage lockout: off below 8 V, on again above 8.5 V
  retry_after: 1 ms     # after an OC/OV trip: 600 periods off, then a retry
  # a v_C sample unchanged for 128 periods (213 us) is a frozen sensor: the switch is held off
  # while it stays so. With 0.5 LSB of noise a code repeats with p ~ 0.64 (runs of up to 19 in
  # the scenarios): 128 in a row is ~1e-25 per sample; 64 would be ~1e-12, a false trip per
  # ~800 h at 600 kHz. Set it from your ADC's measured noise (docs/protection.md).
  frozen_after: 128

# The measurement front ends (issue 13): V_pin = gain x + offset into the F28379D's 12-bit
# ADCs (VREFHI = 3.0 V), one channel per ADC module so all three sample at one instant.
# The generated firmware scales the counts with these numbers, sets each SOC's acquisition
# window (ACQPS) from the source impedance, and sets the CMPSS hardware trips on the i_L
# and v_C pins; sim/'s ADC model takes the same numbers.
# 'pin: [B2, D2]' would convert v_C on the free fourth module too and add the codes (half the
# noise power, 4 cycles): every IAE falls 10-30 %, but the MPC then holds off-first periods at
# light load (0.1 % on first in drift_l80_c70, against 16 %), and the identifier, which reads
# on-first periods, closes no window there (docs/simulation.md). One conversion is kept.
sensors:
  reference: 3.0 V
  i_L:  {pin: A2, gain: 0.12 V/A, offset: 0.6 V, source_impedance: 100 ohm}   # shunt amplifier, [-5, 20) A; CMPSS1
  v_C:  {pin: B2, gain: 0.05, offset: 0 V, source_impedance: 100 ohm}         # 1:20 divider, buffered, [0, 60) V; CMPSS3
  v_in: {pin: C2, gain: 0.1, offset: 0 V, source_impedance: 100 ohm}          # 1:10 divider, buffered, [0, 30) V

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
    noise_lsb: 0.5        # rms, Gaussian, seeded
    seed: 1

# The output capacitor's end of life (pinn/health.py, `pecgen simulate --controller
# mpc-monitored`; in C, <spec>_health.c): C below 80 % or ESR above 2x of the converter
# section's values, the usual criteria for aluminium-polymer capacitors. The monitor reads the
# four ePWM-triggered samples (start, mid-on, turn-off, mid-off; off first: start, mid-off,
# turn-on, mid-on) of one period in 16: every period would cost the C28x 944 cycles at
# 600 kHz, 2.8 cores; one in 16 is 23 % of CPU2 (pecgen audit, docs/pinn.md). Each estimate takes 64 of
# them (1.7 ms): ESR from its steps at the switching instants, to 11 % (1 sigma) at 24 ohm,
# and the flag trips 3.7 ms after the crossing. C needs a transient: steady windows leave it
# near its prior (sigma 30 %), and its flag is then never raised.
health:
  C_min: 0.8
  ESR_max: 2.0
  every: 16
  window_periods: 64

# The paper's baseline: a voltage-mode PI on v_o. 'auto' (issue 10): the best PI the tuner
# finds that is stable with at least this phase margin at every load of the envelope, on
# the period map linearised at each load (one-sample delay included); the build report
# gives its margins per load. Here the CCM output-filter resonance at heavy load (784 Hz,
# lightly damped) caps k_p, and DCM at light load leaves it a few Hz of crossover. The
# paper-style alternative, 'crossover: 250 Hz, phase_margin: 60 deg' designed at the
# nominal load (f0/3), is unstable at 10 to 46 ohm on the linearised map (its small
# corrections hide inside the ePWM's 10 ns step: a 13 mV limit cycle at 12 ohm).
baseline_pi:
  crossover: auto
  phase_margin: 45 deg

# The board's spread, for `pecgen sweep` (docs/sweep.md): each quantity's bounds in its unit or in
# % of the nominal ('distribution: normal' with 'sigma' for a normal one). A quantity left out
# keeps its default: R_C -30/+100 %, R_L -10/+40 %, R_on -20/+60 %, diode V_F -20/+10 %,
# R_D +-20 %, V_in over envelope.V_in, the loads +-10 %, the sense gains +-1 % and offsets
# +-4 ADC LSB.
tolerances:
  L: {bounds: [-20 %, 20 %]}           # the inductor's tolerance
  C: {bounds: [-20 %, 10 %]}           # the capacitor's tolerance and ageing

metrics:
  settling_band_pct: 0.1  # settled: period-averaged v_o within +-0.1 % (24 mV) of V_o,ref for good
  steady_window: 0.5 ms   # ripple and steady-state error: the last 0.5 ms of a run

# Closed-loop scenarios (`pecgen simulate SPEC --list`). Load values: ohms for 'cr',
# amperes for 'cc'; steps: [time, new value]. 'steady' starts settled at the first load.
scenarios:
  step_cc_1a_to_0a2: {load: cc, value: 1 A, steps: [[1 ms, 0.2 A]], duration: 7 ms,
                      description: "paper Fig. 3(g)-(h): constant-current step down"}
  step_cc_0a2_to_1a: {load: cc, value: 0.2 A, steps: [[1 ms, 1 A]], duration: 7 ms,
                      description: "paper Fig. 3(i)-(j): constant-current step up"}
  step_cr_200_to_500: {load: cr, value: 200 ohm, steps: [[1 ms, 500 ohm]], duration: 7 ms,
                       description: "paper Fig. 3(k)-(l): constant-resistance step"}
  steady_12ohm: {load: cr, value: 12 ohm, duration: 2 ms}
  steady_200ohm: {load: cr, value: 200 ohm, duration: 2 ms}
  steady_500ohm: {load: cr, value: 500 ohm, duration: 2 ms}
  steady_cc_0a6: {load: cc, value: 0.6 A, duration: 2 ms}
  steady_cc_0a4: {load: cc, value: 0.4 A, duration: 2 ms}
  steady_cc_0a3: {load: cc, value: 0.3 A, duration: 2 ms}
  # start-up: the output has charged to V_in - V_F through the diode before the PWM starts
  # ('zero' would begin with the LC inrush through the diode, ~V_in/sqrt(L/C) = 120 A peak)
  startup: {load: cr, value: 100 ohm, start: precharged, duration: 8 ms}
  vin_step_12_to_10: {load: cr, value: 100 ohm, vin_steps: [[1 ms, 10 V]], duration: 7 ms}
  # large steps across the CCM/DCM boundary (96 ohm at 12 V), issue 10's closed-loop comparison
  step_cr_12_to_100: {load: cr, value: 12 ohm, steps: [[1 ms, 100 ohm]], duration: 7 ms,
                      description: "a large step down, CCM to DCM"}
  step_cr_100_to_12: {load: cr, value: 100 ohm, steps: [[1 ms, 12 ohm]], duration: 7 ms,
                      description: "a large step up, DCM to CCM"}
  # an aged converter: the plant's L -20 %, C -30 % against the spec's nominal values,
  # with a load step; compares --controller mpc (PINN updates) with mpc-nominal
  drift_l80_c70: {load: cr, value: 24 ohm, steps: [[1 ms, 100 ohm]], duration: 7 ms,
                  plant_scale: {L: 0.8, C: 0.7}}
  # an ageing output capacitor (issue 12 item 6a, pinn/health.py): from 2 ms its C falls and its
  # ESR rises, linearly, both crossing the end-of-life criteria (C 80 %, ESR 2x) at 15.3 ms.
  # Past its end of life the loop need not hold the band ('protect': within the ratings): at
  # 2.5x ESR the v_o sample carries 2.5x the ESR ripple, and the MPC holds a ~33 mV limit
  # cycle at 24 ohm, with the ESR known to its model or not
  capacitor_ageing: {load: cr, value: 24 ohm, duration: 30 ms, accept: protect,
                     plant_ramp: {C: [[2 ms, 1.0], [22 ms, 0.7]], R_C: [[2 ms, 1.0], [22 ms, 2.5]]},
                     description: "an output capacitor ageing past its end of life"}
  # a saturating inductor (issue 12 item 6b): a powder core whose incremental L falls with the
  # DC bias from the start, to 40 % below nominal at the top of the i_L envelope (16 A); the
  # load steps to 15 ohm: L is 15 % down at the new 3.2 A, and 23 % down at the 6 A transient
  saturation_100_to_15: {load: cr, value: 100 ohm, steps: [[1 ms, 15 ohm]], duration: 7 ms,
                         L_saturation: [[0 A, 10 uH], [2 A, 9 uH], [4 A, 8.2 uH], [8 A, 7.2 uH], [16 A, 6 uH]],
                         description: "a load step into a saturating inductor"}

  # faults (docs/protection.md): what the ratings' protection does, and what it cannot do
  # accept: 'regulate' (settled in band, no limit cycle, within ratings) or 'protect'
  # (within ratings: a fault that does not clear)
  fault_output_short: {load: cr, value: 100 ohm, steps: [[1 ms, 0.05 ohm], [3 ms, 100 ohm]], duration: 8 ms,
                       accept: regulate, description: "output shorted for 2 ms, then released"}
  fault_open_load: {load: cr, value: 24 ohm, steps: [[1 ms, 1000000 ohm]], duration: 6 ms, accept: protect,
                    description: "the load disconnected at full power"}
  fault_vin_loss: {load: cr, value: 100 ohm, vin_steps: [[1 ms, 0 V], [3 ms, 12 V]], duration: 8 ms,
                   accept: regulate, description: "V_in lost for 2 ms, then back"}
  # ratings.frozen_after holds the switch off 128 periods after the freeze; without it v_o
  # runs up to 33 V, and only the firmware's CMPSS trip holds it (at 31.5 V; docs/protection.md)
  fault_stuck_v_C: {load: cr, value: 100 ohm, v_C_stuck: 1 ms, steps: [[2 ms, 24 ohm]], duration: 6 ms,
                    accept: protect, description: "the v_C sensor freezes at 1 ms; the load steps up at 2 ms"}

# The PINN (paper Section III, DESIGN §4): trained by `pecgen train` on sim/ data, its
# ONNX model committed beside this spec; the MPC takes its parameter estimates every
# `update_every` control periods.
pinn:
  enabled: true
  model: pmlkboostevm.pinn.onnx
  hidden: [32, 32]              # tanh hidden layers (Eq. 8), linear output
  samples: 3000                 # split 70:15:15
  seed: 0
  max_epochs: 5000
  batch_size: 64
  patience: 300                 # early stopping on the validation loss
  learning_rate: 0.002
  w_d: 1.0                      # Eq. 14: data term (Eq. 16)
  w_f: 0.05                     # Eq. 14: physics residual (Eq. 18)
  w_u: 0.1                      # weight of the switch-state output in the data term
  synthetic_backward: true      # Eq. 17 bwd step: 2x samples by reverse integration
  update_every: 100             # MPC parameter update every 100 periods (167 us)
  L_range: [0.8, 1.2]           # data envelope: drift factors against the nominal values
  C_range: [0.7, 1.1]
  R_L_range: [0.5, 2.0]
  R_C_range: [0.5, 2.0]
  V_in_range: [10 V, 14 V]
  R_range: [12 ohm, 500 ohm]
  I_cc_range: [0.05 A, 2 A]
  cc_fraction: 0.3
  # The windowed identifier (issue 12, docs/pinn.md): four ADC samples per period, window
  # accumulators, an estimate and a sigma per parameter, a gate that holds the uninformed
  # ones. `pecgen train --identifier` trains it; `pecgen simulate --controller
  # mpc-identified` runs it in SIL. Its network is compiled to C (<spec>_identifier), and so
  # are its features, from the window's accumulators (<spec>_ident_features). In the firmware,
  # CPU2 runs both and hands L to the step where its sigma passes the gate (<spec>_ident_take).
  identifier:
    samples_per_period: 4       # ePWM-triggered SOCs: start, mid-on, turn-off, mid-off
    window_periods: 256         # on-first periods per estimate (427 us)
    # One period in `every` is read. CPU2 (pecgen audit): 257 % at 1, 94 % at 4. 4 is the
    # sparsest that keeps the drift and saturation scenarios' figures (docs/pinn.md).
    every: 4
    physics: plant              # trained with sim/'s R_on, R_D, V_F and the ePWM tick grid
    hidden: [64, 64]
    epochs: 500
    windows: 40000              # 400 operating points x 100 windows
    seed: 0
