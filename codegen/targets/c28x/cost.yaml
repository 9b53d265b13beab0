# Cost model of the generated C on the TMS320F28379D's C28x CPU (200 MHz), per IR operation
# class (codegen/core/ops.py: each operation's cost_class) and per fixed cost of the ISR.
# Each entry: cycles (worst path), words (16-bit code words), the instruction sequence the
# generated C compiles to, its source, and basis: 'sourced' (a figure TI documents) or
# 'modelled' (composed by us from TI's per-instruction figures). No cycle-accurate C28x
# simulator exists: these are estimates; the composition method is checked against simavr
# with targets/avr/cost.yaml (tests/test_timing.py, bench/bench_audit.py).
target: c28x
chip: TMS320F28379D
clock_hz: 200.0e6
word_bits: 16
sources:
  SPRU430: "TMS320C28x CPU and Instruction Set Reference Guide (SPRU430): cycles per instruction"
  IQMATH: "C2000Ware IQmath Library quickstart, cycle table (IQ24, call overhead included)"
  DS: "TMS320F2837xD datasheet (SPRS880): interrupt latency, ADC timings"
  TRM: "TMS320F2837xD Technical Reference Manual (SPRUHM8): memory map, RAM blocks"
ops:
  add:      {cycles: 3, words: 4, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@a ; ADDL ACC,@b (SUBL) ; MOVL @r,ACC"}
  neg:      {cycles: 3, words: 3, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@a ; NEG ACC ; MOVL @r,ACC"}
  minmax:   {cycles: 3, words: 4, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@a ; MAXL/MINL ACC,@b ; MOVL @r,ACC"}
  compare:  {cycles: 6, words: 7, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@x ; CMPL ACC,@y ; MOVB ACC,#0 ; MOVL XAR6,#2^30 ; MOVL ACC,XAR6,GEQ (conditional move) ; MOVL @r,ACC"}
  select:   {cycles: 5, words: 6, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@c ; MOVL XAR6,@y ; MOVL XAR6,@x,NEQ (conditional) ; MOVL @r,XAR6"}
  sat:      {cycles: 7, words: 8, basis: sourced, source: IQMATH, sequence: "_IQsat: MOVL ACC,@x ; MINL ACC,@hi ; MAXL ACC,@lo ; MOVL @r,ACC"}
  mul.iqmpy: {cycles: 6, words: 6, basis: sourced, source: IQMATH, sequence: "_IQNmpy, N <= 31: MOVL XT,@a ; IMPYL P,XT,@b ; QMPYL ACC,XT,@b ; LSL64 ACC:P,#(32-N) ; MOVL @r,ACC"}
  mul.wide: {cycles: 5, words: 5, basis: modelled, source: SPRU430, sequence: "N > 31: MOVL XT,@a ; QMPYL ACC,XT,@b (high word) ; SFR ACC,#(N-32) (+1 per 16 bits) ; MOVL @r,ACC"}
  mul.int32: {cycles: 4, words: 4, basis: modelled, source: SPRU430, sequence: "N = 0: MOVL XT,@a ; IMPYL ACC,XT,@b ; MOVL @r,ACC"}
  shift:    {cycles: 1, words: 1, per_16_bits: true, basis: modelled, source: SPRU430, sequence: "SFR/LSL ACC,#k, one per 16 bits of k, on an operand aligned to another Q"}
  copy:     {cycles: 0, words: 0, basis: modelled, source: SPRU430, sequence: "none: the product by 2^e keeps its operand's integer (a name, not an instruction)"}
  div:      {cycles: 63, words: 30, basis: sourced, source: IQMATH, sequence: "pec_div_shl/shr: ABS, LSL64, RPT #31 || SUBCUL ACC,@m, sign fix: the sequence of _IQdiv (63 cycles)"}
  ratio01:  {cycles: 71, words: 34, basis: modelled, source: IQMATH, sequence: "CMPL ACC,@m ; SB (4/7) ; the division (63) when n < m: worst path"}
  ratio01.skip: {cycles: 9, words: 0, basis: modelled, source: SPRU430, sequence: "n >= m: CMPL, SB taken (7), MOVL #2^30: the branch without the division"}
  dot:      {cycles: 12, per_param: 1, words: 12, basis: modelled, source: SPRU430, sequence: "pec_dot(w, x, n): MOVL XAR7,#w ; MOVL XAR6,#x ; ZAPA ; RPT #n-1 || QMACL P,*XAR6++,*XAR7++ (1 cycle per MAC after the pipeline fills) ; ADDL ACC,P ; MOVL @r,ACC (+ call-free inline setup)"}
  tanh:     {cycles: 28, words: 24, basis: modelled, source: SPRU430, sequence: "ABS, index shift, CMP+SB, two table loads *+XAR[idx], SUBL, QMPYL+shift, ADDL, sign fix"}
  table_load: {cycles: 2, words: 2, basis: modelled, source: SPRU430, sequence: "looped candidates: MOVL ACC,*+XAR4[AR0] from a d-only table"}
  immediate: {cycles: 1, words: 3, basis: modelled, source: SPRU430, sequence: "unrolled candidates: a d-only value as MOVL ACC,#imm32 (MOV/MOVH pair)"}
  store:    {cycles: 2, words: 3, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@x ; MOVL *+XAR4[k],ACC: one output or state field"}
  branch:   {cycles: 12, words: 6, basis: modelled, source: SPRU430, sequence: "if/else on a flag (codegen/core/branches.py): MOVL ACC,@c (1) ; SB else,EQ (7 taken, 4 not) ; the then arm ; SB end,UNC (7): the then path's 12 is the worse"}
  argmin:   {cycles: 18, words: 20, basis: modelled, source: SPRU430, sequence: "MOVL ACC,@J ; CMPL ACC,@best_J ; SB (4 not taken) ; the update taken (worst): best_J, u, j, 3 payloads"}
  loop_iteration: {cycles: 11, words: 8, basis: modelled, source: SPRU430, sequence: "d = D[j] (2) ; ADDB AL,#1 ; CMPB AL,#M ; SB taken (7)"}
  # the capacitor health monitor's and the identifier's features' 64-bit integer sums and their
  # software float (pecgen_xf.h; codegen/estimators/health.py, codegen/estimators/identifier_features.py): no IR
  # operation uses these
  mac.int64: {cycles: 9, words: 9, basis: modelled, source: SPRU430, sequence: "MOVL XT,@a ; IMPYL P,XT,@b ; QMPYL ACC,XT,@b (4) ; ADDUL P,@s ; ADDCL ACC,@s+2 ; MOVL @s,P ; MOVL @s+2,ACC: a 32 x 32 -> 64-bit product into an int64 sum"}
  mul.int64: {cycles: 7, words: 7, basis: modelled, source: SPRU430, sequence: "MOVL XT,@a ; IMPYL P,XT,@b ; QMPYL ACC,XT,@b (4) ; MOVL @r,P ; MOVL @r+2,ACC"}
  add.int64: {cycles: 6, words: 6, basis: modelled, source: SPRU430, sequence: "MOVL P,@a ; MOVL ACC,@a+2 ; ADDUL P,@b ; ADDCL ACC,@b+2 ; MOVL @r,P ; MOVL @r+2,ACC"}
  shift.int64: {cycles: 6, words: 6, basis: modelled, source: SPRU430, sequence: "MOVL P,@x ; MOVL ACC,@x+2 ; MOV T,@s ; ASR64 ACC:P,T ; MOVL @r,P ; MOVL @r+2,ACC"}
  compare.int64: {cycles: 9, words: 8, basis: modelled, source: SPRU430, sequence: "MOVL P,@x ; MOVL ACC,@x+2 ; CMP64 ACC:P (after SUBUL P / SUBBL ACC of y) ; SB (4 not taken, 7 taken)"}
  norm_step: {cycles: 18, words: 14, basis: modelled, source: SPRU430, sequence: "one test of pec_xf_norm's search by halves: the shift by s (MOV T,@s ; ASR64 ACC:P,T, or the product by 2^s), the two 64-bit bound tests (SUBUL/SUBBL, SB), the conditional move and the exponent, the loop's counter and branch (7)"}
  isqrt_step: {cycles: 30, words: 22, basis: modelled, source: SPRU430, sequence: "one pass of pec_xf_isqrt: root + bit (add.int64), the compare, the subtract, root / 2 and bit / 4 (ASR64), the loop's counter and branch"}
  mul.int64x64: {cycles: 36, words: 6, basis: modelled, source: SPRU430, sequence: "int64 x int64, low 64 bits (the identifier's exact moments, n s_dy - s_d s_y): the run-time library's LL$$MPY, three 32 x 32 partial products (IMPYL and QMPYL, about 4 each) and their 64-bit sums, with the call (16)"}
  div.int64: {cycles: 420, words: 6, basis: modelled, source: SPRU430, sequence: "int64 / int64: the run-time library's LL$$DIV, a 64-step shift-and-subtract (about 6 cycles a step) with the sign fix and the call"}
  call:     {cycles: 16, words: 8, basis: modelled, source: SPRU430, sequence: "LCR (4) + LRETR (4), frame ADDB/SUBB SP, save/restore XAR1-XAR3"}
isr:
  # the firmware's ISR (templates/firmware/control_isr.c.j2) around the step; 'calls' lists the
  # driverlib functions each item accounts for (a test checks the ISR calls no other), 'when'
  # the spec feature that emits it
  latency:  {cycles: 14, basis: sourced, source: DS, sequence: "interrupt latency, at least 14 SYSCLK cycles (with the automatic context save)"}
  context:  {cycles: 24, basis: modelled, source: SPRU430, sequence: "compiler ISR prologue/epilogue: PUSH/POP of XAR4-XAR7, XT, RPC, AR1H:AR0H (12+12)"}
  adc_read: {cycles: 3, count: 3, calls: [ADC_readResult], basis: modelled, source: TRM, sequence: "ADC_readResult (static inline): MOV AL,@ADCxRESULT0 per channel (i_L, v_C, v_in)"}
  adc_sum:  {cycles: 4, when: summed, calls: [ADC_readResult], basis: modelled, source: SPRU430, sequence: "per extra pin of a channel (sensors.<ch>.pin as a list): ADC_readResult (MOV AL,@ADCxRESULT0, 3) and ADD AL to its channel's code (1)"}
  scale:    {cycles: 14, count: 3, basis: modelled, source: SPRU430, sequence: "counts -> IQ: CMP/SB clamp (4), IMPYL/QMPYL 32x32->64 (4), ADDUL/ADDCL of the 64-bit B (3), ASR64 (3)"}
  params_copy: {cycles: 12, when: params, basis: modelled, source: SPRU430, sequence: "read active (2), 5 MOVL pairs from the GS1 buffer to the stack (10)"}
  gate_index: {cycles: 8, basis: modelled, source: SPRU430, sequence: "protect test (3), u*M + j (3), clamp to HELD (2)"}
  pwm_write: {cycles: 4, calls: [EPWM_setCounterCompareValue], basis: modelled, source: TRM, sequence: "MOVL XAR4,#table ; MOV AL,*+XAR4[k] ; MOV @CMPA,AL (shadow, loads at zero)"}
  aq_write: {cycles: 4, calls: [EPWM_setActionQualifierActionComplete], basis: modelled, source: TRM, sequence: "MOV AL,*+XAR4[k] ; MOV @AQCTLA,AL (shadow, loads at zero)"}
  window:   {cycles: 16, when: pinn, basis: modelled, source: SPRU430, sequence: "the sample's address (4), 5 MOVL stores with the d shift (8), ring slot and fill (4)"}
  handover: {cycles: 22, when: pinn, calls: [IPC_isFlagBusyLtoR, IPC_setFlagLtoR], basis: modelled, source: SPRU430, sequence: "worst path, once every pinn.update_every periods: counter (5), IPC flag test (4), half and head to GS0, seq++ (6), IPC set (3), switch half (4)"}
  update_handover: {cycles: 46, when: split, calls: [IPC_isFlagBusyLtoR, IPC_setFlagLtoR], basis: modelled, source: SPRU430, sequence: "worst path, at a window's end (rates.update_every): update_due test (3), IPC flag test (4), the state struct to GS0 (18 MOVL pairs, 36), IPC set (3)"}
  health_push: {cycles: 48, when: health, calls: [ADC_readResult], basis: modelled, source: SPRU430, sequence: "the capacitor health monitor's period (control_isr.c): worst path, one period in health.every: gate tests and ring indices (10), the SOC set's test (4), 6 ADC result reads and 8 code stores (20), on-time, patterns and head (8); every period: counter, pattern, gate and the two SOC0 codes (6)"}
  ident_push: {cycles: 16, when: ident, basis: modelled, source: SPRU430, sequence: "the windowed identifier's share of the monitor's push (control_isr.c): its test, on first and one period in pinn.identifier.every (6), the entry's V_in code, use and 32-bit period (4), its counter and the period's (5), the V_in code kept (1)"}
  health_cmp: {cycles: 30, when: health, calls: [EPWM_setCounterCompareValue], basis: modelled, source: TRM, sequence: "the next period's three instants in one set of time bases (ePWM2/3 or ePWM4/5), the other set idle: the set test and toggle (6), 3 table loads and 6 MOV @CMPC/CMPD,AL (24), shadowed, load at zero"}
  hw_trip:  {cycles: 12, when: ratings, calls: [EPWM_getTripZoneFlagStatus, EPWM_clearTripZoneFlag], basis: modelled, source: TRM, sequence: "TZFLG read and test (4), the retry counter and clear (8, worst path)"}
  adc_flag: {cycles: 2, calls: [ADC_clearInterruptStatus], basis: modelled, source: TRM, sequence: "ADCINTFLGCLR write"}
  pie_ack:  {cycles: 2, calls: [Interrupt_clearACKGroup], basis: modelled, source: TRM, sequence: "PieCtrlRegs.PIEACK write"}
  profile:  {cycles: 24, calls: [CPUTimer_getTimerCount], basis: modelled, source: SPRU430, sequence: "TIM read at entry and exit (2 x 4), subtract, min/max/sum/count update (16)"}
  return:   {cycles: 8, basis: sourced, source: SPRU430, sequence: "IRET"}
# before the ISR can read its results, the ADC samples and converts: S+H window >= 75 ns
# (15 SYSCLK, 12-bit mode) + conversion 10.5 ADCCLK at ADCCLK = SYSCLK/4 (42 SYSCLK)
adc_latency: {cycles: 57, basis: sourced, source: DS, sequence: "12-bit: S+H 75 ns (ACQPS 14) + 10.5 ADCCLK conversion"}
# where the generated functions run (DESIGN §8)
placement:
  step: {core: CPU1, rate: every_period}
  pinn: {core: CPU2, rate: update_every}
  params_from_pinn: {core: CPU2, rate: update_every}
  update: {core: CPU2, rate: rates.update_every}
  health: {core: CPU2, rate: health.every}
  ident_features: {core: CPU2, rate: "each on-first period read; the features per pinn.identifier.window_periods"}
memory:
  code: {block: "LS0-LS5 RAM (.TI.ramfunc, copied from flash at boot)", words: 12288}
  data: {block: "D0-D1 RAM (locals, stack, constants)", words: 4096}
  pinn_code: {block: "CPU2's LS0-LS5 RAM (the PINN, the slow task, the health monitor: .TI.ramfunc)", words: 12288}
  # the windowed identifier's network and features: GS10-GS15, which CPU1's boot assigns to CPU2
  # (cpu2_flash.cmd runs them there)
  ident_code: {block: "GS10-GS15 RAM for CPU2 (the identifier's network and features)", words: 24576}
  pinn_data: {block: "GS2-GS9 RAM assigned to CPU2 (weight tables, constants, stack; GS0-GS1: the hand-over)", words: 32768}
  registers_int32: 4      # 32-bit values the compiler keeps in registers (ACC, P, XT, XAR): the rest spill to the stack
  stack_context_words: 24 # the ISR's saved registers
