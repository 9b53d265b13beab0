"""The TMS320F28379D's CPU1 CLA (Type-1, 200 MHz), in IEEE float32: the control law runs as a
CLA task that the ADC's end of conversion starts, and writes the ePWM's compare register
itself. ``cost.yaml`` prices each float32 operation with TI's figures (SPRUHM8's CLA
instruction set, SPRS880); docs/float32.md states the rules the C keeps. The firmware
generator is not written yet (issue 38, section 4): a spec may name the target for the audit
and for generated, verified C."""
from codegen.targets.c28x import ADC
from codegen.targets.target import Target

TARGET = Target(
    name="cla", chip="TMS320F28379D",
    summary="CPU1's CLA at 200 MHz, IEEE float32, started by the ADC (audit and verified C; no firmware yet)",
    package=__name__, clock_hz=200e6, pwm_clock_hz=100e6, number_formats=("f32/newton",), deployable=True,
    word_bits=16,
    adc=ADC,
    # pecgen new's single-rate task (about 1,250 cycles) fits up to about 153 kHz, its multi-rate one
    # (about 1,660) up to about 116 kHz
    design_rates=(140e3, 100e3), spec_note="TMS320F28379D: the CPU1 CLA, float32, started by the ADC",
)
