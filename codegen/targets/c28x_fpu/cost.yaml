# Cost model of the generated float32 C on the TMS320F28379D's C28x CPU1 with FPU32 and TMU
# (200 MHz), per IR operation class (codegen/f32/float32.py: each operation's cost_class). The
# ISR around the step is c28x's (inherited), with the conversion of the codes in float and the
# float registers in the context save. FPU32: MPYF32, ADDF32, SUBF32 issue one a cycle with a
# latency of 2 (one delay slot); a multiply and an add can issue in parallel; eight result
# registers R0H-R7H. The compiled C fills a delay slot about half the time: counted as one
# cycle on top of the instruction for an operand's load, none for the slot. No C28x compiler
# or simulator exists on these machines (docs/float32.md).
inherits: codegen.targets.c28x
target: c28x_fpu
chip: TMS320F28379D
clock_hz: 200.0e6
word_bits: 16
sources:
  FPU: "TMS320C28x Extended Instruction Sets (SPRUHS1), FPU chapter: MPYF32/ADDF32 2p (pipelined, one delay slot), MINF32/MAXF32/CMPF32 1, MOV32 1"
  TMU: "TMS320F2837xD datasheet (SPRS880): TMU, DIVF32 5p"
ops:
  f32.add:     {cycles: 2, words: 4, basis: modelled, source: FPU, sequence: "MOV32 R1H,@y (1) ; ADDF32/SUBF32 R0H,R0H,R1H (2p: the slot half filled)"}
  f32.mul:     {cycles: 2, words: 4, basis: modelled, source: FPU, sequence: "MOV32 R1H,@y (1) ; MPYF32 R0H,R0H,R1H (2p)"}
  f32.neg:     {cycles: 1, words: 2, basis: sourced, source: FPU, sequence: "NEGF32 R0H,R0H (1)"}
  f32.minmax:  {cycles: 2, words: 4, basis: modelled, source: FPU, sequence: "MOV32 R1H,@y (1) ; MINF32/MAXF32 R0H,R1H (1)"}
  f32.sat:     {cycles: 4, words: 8, basis: modelled, source: FPU, sequence: "MOVIZ/MOVXI or MOV32 of each bound ; MAXF32 ; MINF32"}
  f32.compare: {cycles: 5, words: 8, basis: modelled, source: FPU, sequence: "CMPF32 R0H,R1H (1) ; MOVST0 ZF,NF (1) ; MOVIZF32 R2H,#1.0 (1) ; MOV32 R0H,R2H,GEQ (1) ; a load (1)"}
  f32.select:  {cycles: 5, words: 8, basis: modelled, source: FPU, sequence: "CMPF32 R0H,#0.0 ; MOVST0 ZF,NF ; MOV32 R1H,@y ; MOV32 R1H,@x,NEQ ; a load"}
  f32.div:     {cycles: 6, words: 4, basis: sourced, source: TMU, sequence: "MOV32 R1H,@y (1) ; DIVF32 R0H,R0H,R1H (5p, --tmu_support=tmu0)"}
  f32.ratio01: {cycles: 7, words: 6, basis: modelled, source: TMU, sequence: "the division (6) ; MINF32 with 1.0 (1)"}
  f32.dot:     {cycles: 0, per_param: 2, words: 4, basis: modelled, source: FPU, sequence: "per operand: MOV32 load ; MACF32 (product, then sum: two roundings)"}
  none:        {cycles: 0, words: 0, basis: modelled, source: FPU, sequence: "a constant: an operand of the instruction that uses it"}
  immediate:   {cycles: 2, words: 4, basis: modelled, source: FPU, sequence: "MOVIZ ; MOVXI: a 32-bit float immediate"}
isr:
  context:  {cycles: 32, basis: modelled, source: SPRU430, sequence: "compiler ISR prologue/epilogue: c28x's 24, plus R0H-R3H and STF saved and restored (8)"}
  scale:    {cycles: 4, count: 3, basis: modelled, source: FPU, sequence: "counts -> SI: UI16TOF32 (2p) ; MPYF32 by the gain ; ADDF32 of the offset (a parallel MPYF32 || MOV32)"}
