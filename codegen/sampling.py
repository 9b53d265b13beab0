"""The sampled-data interface between the ADC and the step, as any target's ISR forms it:
raw ADC codes -> the step's IQ inputs (:func:`adc_scales`, one multiply-add per channel with
its range proven), the codes of one sample (:func:`n_codes`, :func:`channel_sums`), and the
PINN window's features from the step's integers (:func:`window_features`). The firmware
generator prints them; ``sim/``'s SIL applies the same integers."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.core import contract
from codegen.emit import printer as emit
from codegen.errors import SpecError
from codegen.pipeline import Compiled

SCALE_SHIFT_MAX = 24


@dataclass(frozen=True)
class AdcScale:
    """x_IQ = (code * k + b) >> shift, code clamped to [code_lo, code_hi] first: code * LSB +
    the full scale's low end, in the step input's IQ format, rounded to nearest."""
    channel: str
    q: int
    k: int
    b: int
    shift: int
    code_lo: int
    code_hi: int
    conversions: int = 1        # the code is the sum of this many modules' conversions

    def iq(self, code: int) -> int:
        code = min(max(int(code), self.code_lo), self.code_hi)
        return (code * self.k + self.b) >> self.shift


@dataclass(frozen=True)
class FloatScale:
    """x = fl(fl(code * lsb) + lo) in float32: the code (exact as a float) times one count's
    value, plus the full scale's low end, each rounded to nearest (a float step's ISR or CLA
    task: MUI16TOF32, MMPYF32, MADDF32)."""
    channel: str
    lsb: float                  # float32
    lo: float                   # float32
    conversions: int = 1

    def iq(self, code: int) -> float:
        """The step's input (the name is AdcScale's: the stored value, here a float32)."""
        p = np.float32(int(code)) * np.float32(self.lsb)
        return float(np.float32(p + np.float32(self.lo)))


def adc_scales(comp: Compiled, summed: bool = False) -> list:
    """The three channels' scalings of one conversion's code (``summed``: of the sum of the
    codes of every module that converts the channel, sensors.<ch>.pin as a list: the step's
    input, one count of the sum 1/n of a conversion's). Q format (AdcScale): ``k`` stays below
    2^31 (a 32 x 32 -> 64-bit multiply on the C28x); codes whose value would leave int32 are
    clamped away (proven here). A float32 step (FloatScale): a multiply and an add."""
    spec = comp.spec
    sensors = spec.plant.sensors
    q_in = {f.name: f.q for f in emit.interface(comp.c_graph)[0]}
    out = []
    for ch in ("i_L", "v_C", "v_in"):
        n = sensors[ch].conversions if summed else 1
        top = n * (2 ** sensors.bits - 1)
        q = q_in[ch]
        lsb = sensors.lsb(ch) / n
        lo = sensors.full_scale(ch)[0]
        if q is None:                # no per-input format: float32
            out.append(FloatScale(ch, float(np.float32(lsb)), float(np.float32(lo)), n))
            continue
        shift = max(s for s in range(SCALE_SHIFT_MAX + 1) if round(lsb * 2.0 ** (q + s)) < 2 ** 31)
        k = round(lsb * 2.0 ** (q + shift))
        b = round(lo * 2.0 ** (q + shift)) + (1 << shift >> 1)
        if k <= 0:
            raise SpecError(f"sensors.{ch}.gain", f"one ADC count is below one LSB of the step's IQ{q} input",
                            "lower the gain (a count must be a representable step of the input)")
        fits = [c for c in range(top + 1) if -2 ** 31 <= (c * k + b) >> shift < 2 ** 31]
        out.append(AdcScale(ch, q, k, b, shift, min(fits), max(fits), n))
    return out


def n_codes(sensors) -> int:
    """The codes of one sample: a conversion per pin (sensors.<ch>.pin as a list)."""
    return 3 + sum(len(x.extra_pins) for x in sensors.channels)


def codes_error(sensors, given: int) -> ValueError:
    """A sample of ``given`` codes where :func:`n_codes` are due: a missing extra pin's code
    would be read as the result register's 0 and halve the channel."""
    pins = ", ".join(f"{x.channel} {'/'.join(x.pins)}" for x in sensors.channels)
    return ValueError(f"{given} ADC codes for {n_codes(sensors)} conversions ({pins}): give i_L, v_C and v_in's "
                      "first pins' codes, then every channel's extra pins' in that order")


def channel_sums(sensors, codes) -> list[int]:
    """The step's three input codes from a sample's conversions (sim.loop.ADC's order: i_L,
    v_C, v_in from each channel's ``pin``, then every channel's extra pins in that order):
    each channel's codes added, as the ISR adds them."""
    out = [int(c) for c in codes[:3]]
    k = 3
    for j, sen in enumerate(sensors.channels):
        for _ in sen.extra_pins:
            out[j] += int(codes[k])
            k += 1
    return out


def window_features(comp: Compiled) -> list[dict]:
    """The PINN window's features as the ISR forms them from the step's integers: ``src`` (the
    C expression), ``shift`` (the right shift into the PINN input's IQ format) and, for u,
    ``shift`` = -q: the sample is 0 or 2^q. sim/'s SIL forms its window the same way."""
    g = comp.c_graph
    q_pinn = pinn_q_in(comp)[:len(contract.PINN_FEATURES)]
    q_in = {f.name: f.q for f in emit.interface(g)[0]}
    q_d = next(n.q for n in g.nodes if n.op == "loopvar")
    out = []
    for f, qp in zip(contract.PINN_FEATURES, q_pinn):
        src, q = {"u": ("applied_u", 0), "d": ("applied_d", q_d)}.get(f, (f"in.{f}", q_in.get(f)))
        shift = -qp if f == "u" else q - qp
        if f != "u" and shift < 0:
            raise SpecError("pinn", f"the PINN reads {f} in a finer IQ format than the step",
                            "regenerate the PINN (pecgen train)")
        out.append({"name": f, "src": src, "shift": shift})
    return out


def pinn_q_in(comp: Compiled) -> list[int]:
    """The IQ format of each PINN input, in window order (``<spec>_pinn_q_in``)."""
    q = {n.name: n.q for n in comp.pinn.graph.nodes if n.op == "input"}
    return [q[n] for n in comp.pinn.input_names]
