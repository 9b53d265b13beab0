# Cost model of the generated float32 C on the TMS320F28379D's Type-1 CLA (CPU1's, at SYSCLK =
# 200 MHz), per IR operation class (codegen/f32/float32.py: each operation's cost_class) and per
# item of the CLA task around the step. Each entry: cycles (worst path), words (16-bit code
# words; a CLA instruction is 32 bits), the instruction sequence, its source and basis:
# 'sourced' (a figure TI documents) or 'modelled' (composed by us from TI's per-instruction
# figures). The CLA issues one instruction a cycle and has four result registers (MR0-MR3):
# the compiled C loads an operand or stores a result about once per operation, counted here as
# one cycle per operation on top of the instruction. No CLA compiler or simulator exists on
# these machines: what cl2000 emits can change each figure (docs/float32.md).
# The functions the CLA does not run (CPU2's, the update on CPU1) are priced with c28x's model:
inherits: codegen.targets.c28x
target: cla
chip: TMS320F28379D
clock_hz: 200.0e6
word_bits: 16
sources:
  CLA: "TMS320F2837xD Technical Reference Manual (SPRUHM8), CLA chapter: instruction set (one cycle per MMPYF32, MADDF32, MSUBF32, MMOV32, MEINVF32), pipeline, delayed branches (3 slots), task triggers, message RAMs"
  SPRU514: "TMS320C28x Optimizing C/C++ Compiler User's Guide (SPRU514), CLA compiler: the CLA C subset, scratchpad locals"
  CLAMATH: "C2000Ware CLA Math Library guide: division by MEINVF32 and Newton steps, 9-13 cycles"
ops:
  f32.add:     {cycles: 2, words: 4, basis: modelled, source: CLA, sequence: "MMOV32 MR1,@y (1, an operand's load) ; MADDF32/MSUBF32 MR0,MR0,MR1 (1)"}
  f32.mul:     {cycles: 2, words: 4, basis: modelled, source: CLA, sequence: "MMOV32 MR1,@y (1) ; MMPYF32 MR0,MR0,MR1 (1)"}
  f32.neg:     {cycles: 1, words: 2, basis: sourced, source: CLA, sequence: "MNEGF32 MR0,MR0 (1)"}
  f32.minmax:  {cycles: 2, words: 4, basis: modelled, source: CLA, sequence: "MMOV32 MR1,@y (1) ; MMINF32/MMAXF32 MR0,MR1 (1)"}
  f32.sat:     {cycles: 4, words: 8, basis: modelled, source: CLA, sequence: "MMOV32 MR1,@lo ; MMAXF32 MR0,MR1 ; MMOV32 MR1,@hi ; MMINF32 MR0,MR1 (1 each)"}
  f32.compare: {cycles: 4, words: 8, basis: modelled, source: CLA, sequence: "MMOV32 MR1,@y ; MCMPF32 MR0,MR1 ; MMOVIZ MR2,#1.0 ; MMOV32 MR0,MR2,GEQ (conditional move, 1 each)"}
  f32.select:  {cycles: 4, words: 8, basis: modelled, source: CLA, sequence: "MMOV32 MR0,@c ; MCMPF32 MR0,#0.0 ; MMOV32 MR1,@y ; MMOV32 MR1,@x,NEQ (conditional load)"}
  f32.div:     {cycles: 10, words: 20, basis: modelled, source: CLAMATH, sequence: "pec_fdiv: MEINVF32 MR1,MR0 (1) ; 2 x (MMPYF32 ; MSUBF32 from 2.0 ; MMPYF32) (6) ; MMPYF32 by x (1) ; 2 loads"}
  f32.ratio01: {cycles: 11, words: 22, basis: modelled, source: CLAMATH, sequence: "pec_fratio01: the division (10) ; MMINF32 with 1.0 (1)"}
  f32.dot:     {cycles: 0, per_param: 2, words: 4, basis: modelled, source: CLA, sequence: "per operand: MMOV32 load ; MMACF32 (product, then sum: two roundings)"}
  none:        {cycles: 0, words: 0, basis: modelled, source: CLA, sequence: "a constant: an operand of the instruction that uses it"}
  table_load:  {cycles: 2, words: 4, basis: modelled, source: CLA, sequence: "MMOV16 MAR0,@j (address) ; MMOV32 MR0,*MAR0[#k]"}
  immediate:   {cycles: 2, words: 4, basis: modelled, source: CLA, sequence: "MMOVIZ ; MMOVXI: a 32-bit float immediate"}
  store:       {cycles: 1, words: 2, basis: sourced, source: CLA, sequence: "MMOV32 @r,MR0"}
  branch:      {cycles: 7, words: 10, basis: modelled, source: CLA, sequence: "if/else on a flag: MCMPF32 4 instructions ahead, MBCNDD with its 3 delay slots unfilled (MNOP), the other arm's MBCNDD"}
  argmin:      {cycles: 12, words: 20, basis: modelled, source: CLA, sequence: "MMOV32 MR0,@J ; MCMPF32 MR0,@best_J ; MBCNDD (3 slots) ; the update taken (worst): best_J, u, j and 3 payloads stored"}
  loop_iteration: {cycles: 7, words: 10, basis: modelled, source: CLA, sequence: "MADD32 j ; MCMP32 with the end ; MBCNDD back (3 delay slots, partly filled)"}
  call:        {cycles: 8, words: 6, basis: modelled, source: SPRU514, sequence: "MCCNDD into the step and MRCNDD back, each with 3 delay slots (the task's C calls the step)"}
isr_own: true       # the CLA task is not the C28x's ISR: none of c28x's items
isr:
  # the CLA task around the step: started by the ADC's end of conversion, no context save
  start:      {cycles: 7, basis: modelled, source: CLA, sequence: "trigger to the task's first instruction: TI gives 4 cycles to the first fetch for the Type-2 CLA and no figure for the F2837xD's Type-1: modelled as 7"}
  adc_read:   {cycles: 1, count: 3, basis: modelled, source: CLA, sequence: "MUI16TOF32 MR0,@ADCxRESULT0: the code read and converted in one instruction, per channel"}
  scale:      {cycles: 3, count: 3, basis: modelled, source: CLA, sequence: "counts -> SI: MMPYF32 by the gain, MADDF32 of the offset, MMOV32 into the step's input"}
  params_copy: {cycles: 2, when: params, basis: modelled, source: CLA, sequence: "the active half of the CPU-to-CLA message RAM: MMOV16 the index, MMOV16 MAR1 (the step reads p through it)"}
  gate_index: {cycles: 4, basis: modelled, source: CLA, sequence: "protect test, u*M + j, clamp to HELD"}
  pwm_write:  {cycles: 2, basis: modelled, source: CLA, sequence: "MMOV16 MR0,*MAR0[#k] from the CMPA table ; MMOV16 @CMPA,MR0 (the CLA owns the ePWM frame: SysCtl_selectSecController)"}
  aq_write:   {cycles: 2, basis: modelled, source: CLA, sequence: "MMOV16 from the AQ table ; MMOV16 @AQCTLA"}
  update_handover: {cycles: 40, when: split, basis: modelled, source: CLA, sequence: "worst path, at a window's end: update_due test (4), the state struct to the CLA-to-CPU message RAM (18 MMOV32 pairs, 36)"}
  hw_trip:    {cycles: 4, when: ratings, basis: modelled, source: CLA, sequence: "TZFLG read and test (the clear and the retry run on the C28x)"}
  heartbeat:  {cycles: 3, basis: modelled, source: CLA, sequence: "the task's counter in the CLA-to-CPU message RAM: MMOV32, MADD32, MMOV32"}
  adc_flag:   {cycles: 2, basis: modelled, source: CLA, sequence: "ADCINTFLGCLR write"}
  return:     {cycles: 4, basis: modelled, source: CLA, sequence: "MSTOP and the pipeline's drain"}
adc_latency: {cycles: 57, basis: sourced, source: DS, sequence: "12-bit: S+H 75 ns (ACQPS 14) + 10.5 ADCCLK conversion"}
placement:
  step: {core: CLA, rate: every_period}
  update: {core: CPU1, rate: rates.update_every}
memory:
  code: {block: "LS4-LS5 RAM as CLA program (copied from flash at boot)", words: 4096}
  data: {block: "LS0-LS1 RAM as CLA data (constants, tables, scratchpad) and the message RAMs", words: 4096}
  # the message RAMs, 128 words each way (SPRUHM8, CLA chapter): 64 floats
  msg_to_task: {block: "CpuToCla1MsgRAM: the params, double-buffered, and the index", words: 128}
  msg_from_task: {block: "Cla1ToCpuMsgRAM: the outputs, heartbeat, overrun count (and the rate split's snapshot)", words: 128}
  registers_int32: 4      # MR0-MR3
  stack_context_words: 0  # a CLA task saves no context
