"""Facts about the TMS320F28379D that the firmware generator relies on (issue 13).

Sources: the F2837xD datasheet (SPRS880) and technical reference manual (SPRUHM8), and
C2000Ware's f2837xd driverlib headers for the enum values. Each table says what it is.
"""
from __future__ import annotations

import math

ADC_MODULES = ("A", "B", "C", "D")

# ADC inputs bonded out on the 176-pin and 337-ball packages (SPRS880, "Analog Signals");
# ADCIN14 and ADCIN15 reach every module.
ADC_INPUTS = {"A": (0, 1, 2, 3, 4, 5, 14, 15), "B": (0, 1, 2, 3, 4, 5, 14, 15),
              "C": (2, 3, 4, 5, 14, 15), "D": (0, 1, 2, 3, 4, 5, 14, 15)}

# The comparator subsystem whose positive (high) input is each pin (SPRUHM8, "Analog
# Subsystem": CMPINnP). ADCIN14 is CMPIN4P on every module.
CMPSS_OF_PIN = {"A2": 1, "A4": 2, "B2": 3, "C4": 5, "C2": 6, "D0": 7, "D2": 8,
                "A14": 4, "B14": 4, "C14": 4, "D14": 4}


def cmpss_of(pin: str) -> int | None:
    return CMPSS_OF_PIN.get(pin)


def xbar_mux_of_cmpss(n: int) -> tuple[int, str]:
    """ePWM X-BAR mux that carries CMPSSn's CTRIPH: MUX(2n - 2), and its config enum name
    (xbar.h: XBAR_EPWM_MUXmm_CMPSSn_CTRIPH = mm << 9)."""
    mux = 2 * (n - 1)
    return mux, f"XBAR_EPWM_MUX{mux:02d}_CMPSS{n}_CTRIPH"


# The ADC's sample-and-hold model (SPRS880, "ADC Input Model", 12-bit single-ended):
# switch resistance, sampling capacitor, and the pin's parasitic capacitance.
ADC_R_ON = 425.0          # ohm
ADC_C_H = 14.5e-12        # F
ADC_C_P = 5.0e-12         # F
ACQPS_MIN_12BIT = 14      # 75 ns at 200 MHz: the datasheet's shortest 12-bit window
ACQPS_MAX = 511
ADC_CONVERSION_ADCCLK = 10.5   # ADCCLK cycles of one 12-bit conversion
ADC_CLOCK_DIVIDER = 4.0        # ADCCLK = SYSCLK / 4 = 50 MHz (ADC_CLK_DIV_4_0)


def acquisition_time(source_impedance: float, bits: int = 12) -> float:
    """The sample window that settles the sampling capacitor to 1/4 LSB through the source
    and the switch: t = tau ln(2^bits * 4), tau = (R_s + R_on) C_h + R_s C_p."""
    tau = (source_impedance + ADC_R_ON) * ADC_C_H + source_impedance * ADC_C_P
    return tau * math.log(2 ** bits * 4)


def acqps(source_impedance: float, sysclk_hz: float, bits: int = 12) -> int:
    """ADC_setupSOC's sampleWindow argument: the window lasts (ACQPS + 1) SYSCLK cycles."""
    n = math.ceil(acquisition_time(source_impedance, bits) * sysclk_hz) - 1
    return min(max(n, ACQPS_MIN_12BIT), ACQPS_MAX)


def adc_latency(acqps_value: int, sysclk_hz: float) -> float:
    """Sampling instant to end of conversion: the window plus one conversion."""
    return (acqps_value + 1) / sysclk_hz + ADC_CONVERSION_ADCCLK * ADC_CLOCK_DIVIDER / sysclk_hz


def slowest(sensors, sysclk_hz: float):
    """(sensor, seconds): the channel whose sample and conversion end last, and when; the
    ISR waits for it."""
    lat = [(adc_latency(acqps(x.source_impedance, sysclk_hz), sysclk_hz), i) for i, x in enumerate(sensors.channels)]
    t, i = max(lat, key=lambda p: (p[0], -p[1]))          # ties: the first channel
    return sensors.channels[i], t


CMPSS_DAC_BITS = 12

# Where the pins come out on the LAUNCHXL-F28379D's BoosterPack headers (its user's guide,
# SPRUI77); pins not listed there have no header pin.
LAUNCHPAD_HEADER = {"GPIO0": "J4-40", "GPIO2": "J4-38", "A2": "J3-29", "B2": "J3-28", "C2": "J3-27", "A3": "J3-26", "B3": "J3-25",
                    "C3": "J3-24", "A14": "J3-23", "B14": "J3-23", "C14": "J3-23", "D14": "J3-23"}


def launchpad_pin(pin: str) -> str:
    return LAUNCHPAD_HEADER.get(pin, "no LaunchPad header pin")
