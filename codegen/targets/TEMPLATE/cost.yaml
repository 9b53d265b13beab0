# TEMPLATE cost model: replace every figure with the target's own, each with its source.
# basis: 'sourced' (a figure a document gives) or 'modelled' (composed from per-instruction figures).
target: TEMPLATE
chip: the part number
clock_hz: 100.0e6
sources:
  DOC: "the document each figure comes from"
ops:
  add: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  neg: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  minmax: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  compare: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  select: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  sat: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  mul.iqmpy: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  mul.wide: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  mul.int32: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  shift: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  copy: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  div: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  ratio01: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  ratio01.skip: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  dot: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  tanh: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  table_load: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  immediate: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  store: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  branch: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  argmin: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  loop_iteration: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  mac.int64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  mul.int64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  add.int64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  shift.int64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  compare.int64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  norm_step: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  isqrt_step: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  mul.int64x64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  div.int64: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
  call: {cycles: 0, words: 0, basis: modelled, source: DOC, sequence: "the instructions it compiles to"}
isr: {}              # the ISR's fixed items (see c28x/cost.yaml), where the target has firmware
adc_latency: {cycles: 0, basis: modelled, source: DOC, sequence: "sample window + conversion"}
placement:
  step: {core: CPU1}
  pinn: {core: CPU1}
  params_from_pinn: {core: CPU1}
  update: {core: CPU1}
  health: {core: CPU1}
  ident_features: {core: CPU1}
memory:
  code: {block: "where the step's code runs from", words: 0}
  data: {block: "its data, stack and constants", words: 0}
  registers_int32: 4
  stack_context_words: 0
