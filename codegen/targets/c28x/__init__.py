"""The TMS320F28379D's C28x CPU1 (200 MHz), in Q-format fixed point with IQmath semantics:
the deployment target. ``f28379d.py`` holds the chip's facts (ADC, CMPSS, X-BAR, the
LaunchPad's pins), ``cost.yaml`` the cost model, and ``firmware.py`` the firmware generator
(whose ``check`` the design rules report)."""
from codegen.targets.c28x import f28379d
from codegen.targets.target import Adc, Target

# the chip's four ADCs, as every target on the F28379D reads them (c28x_fpu and cla too)
ADC = Adc(chip="F28379D", modules=f28379d.ADC_MODULES, inputs=f28379d.ADC_INPUTS,
          pin_help="A0-A5, B0-B5, C2-C5, D0-D5, or 14, 15",
          slowest=f28379d.slowest,
          latency=lambda r_s, clk: f28379d.adc_latency(f28379d.acqps(r_s, clk), clk))

TARGET = Target(
    name="c28x", chip="TMS320F28379D", summary="C28x CPU1 + CPU2 at 200 MHz, Q-format fixed point (IQmath), ePWM/ADC/CMPSS firmware",
    package=__name__, clock_hz=200e6, pwm_clock_hz=100e6, number_formats=("q",), deployable=True, word_bits=16,
    adc=ADC,
    # pecgen new's single-rate ISR (about 2,715 cycles) fits up to about 72 kHz, its multi-rate one
    # (about 3,500: more duties, a finer locator) up to about 56 kHz (docs/timing.md)
    design_rates=(70e3, 50e3), spec_note="TMS320F28379D, 200 MHz CPU, 100 MHz ePWM clock",
)
