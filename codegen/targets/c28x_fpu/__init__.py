"""The TMS320F28379D's C28x CPU1 with its FPU32 and TMU (200 MHz), in IEEE float32: the same
ISR as ``c28x``, the step in float. ``cost.yaml`` prices each float32 operation with TI's
figures (SPRU430's FPU chapter, SPRS880 for the TMU); docs/float32.md states the rules the C
keeps and the compiler flags it needs. The firmware generator is not written yet (issue 38):
a spec may name the target for the audit and for generated, verified C."""
from codegen.targets.c28x import ADC
from codegen.targets.target import Target

TARGET = Target(
    name="c28x_fpu", chip="TMS320F28379D",
    summary="C28x CPU1 at 200 MHz with FPU32 + TMU, IEEE float32 (audit and verified C; no firmware yet)",
    package=__name__, clock_hz=200e6, pwm_clock_hz=100e6, number_formats=("f32/tmu",), deployable=True,
    word_bits=16,
    adc=ADC,
    # pecgen new's single-rate ISR (about 1,470 cycles) fits up to about 131 kHz, its multi-rate one
    # (about 1,900) up to about 102 kHz
    design_rates=(120e3, 90e3), spec_note="TMS320F28379D: C28x CPU1 with FPU32 + TMU, float32",
)
