"""The ATmega2560 (16 MHz) under simavr: not a deployment target but the audit's
cycle-accurate check. The same C, built with avr-gcc (16-bit int, like the C28x), runs in
simavr; ``measure.py`` measures each cost class alone and writes ``cost.yaml``, and compares
the audit's composed figures with whole functions timed (bench/bench_audit.py)."""
from codegen.targets.target import Target

TARGET = Target(
    name="avr", chip="ATmega2560 (simavr, 16 MHz)", summary="ATmega2560 in simavr: the audit's cycle-accurate validation, not deployable",
    package=__name__, clock_hz=16e6, pwm_clock_hz=None, number_formats=("q",), deployable=False, word_bits=8,
)
