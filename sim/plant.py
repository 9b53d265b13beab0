"""Exact piecewise-linear switched simulation of the boost converter (as PLECS does it).

Each topology is an affine system x' = A x + b in x = [i_L, v_C]; within an interval it
is solved in closed form (Putzer's formula for the 2x2 matrix exponential), and the
propagators for every interval length the ePWM can produce (whole 10 ns ticks) are cached.
Events: PWM edges (on the tick grid) and the diode turning off (i_L = 0), whose time is
solved from the closed form by safeguarded Newton iteration to machine precision, not by
a fixed small time step.

Topologies (DESIGN §2 plus the plant-only non-idealities):

* ``S``  low-side switch on: L di/dt = V_in - (R_L + R_on) i
* ``D``  switch off, diode conducting (i > 0): L di/dt = V_in - V_F - (R_L + R_D) i - v_o
* ``Z``  switch off, diode off (DCM, i = 0)
* ``H``  synchronous rectifier (high-side FET) on: like ``D`` with R_on_hs and no V_F; i may reverse
* ``B``  dead time with negative current: the low-side body diode conducts (v_sw = -V_F)

A saturating inductor (``PlantParams.L_saturation``, issue 12 item 6b): L is the incremental
inductance at the present current, L di/dt = v_L with L = L(|i_L|) interpolated linearly in a
table and held beyond its ends, as a powder core's "inductance against DC bias" curve gives it.
The system is then nonlinear. Each interval is advanced in chunks of at most
``SATURATION_CHUNK_TICKS`` ticks, each exactly with L held at its value at the chunk's
predicted mid-point current (second order in the chunk), quantised to 0.01 % of the table's
first L so that the propagators stay cached. The diode's turn-off is solved within its chunk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class PlantParams:
    V_in: float
    L: float
    C: float
    R_L: float
    R_C: float
    R_on: float = 0.0
    V_F: float = 0.0
    R_D: float = 0.0
    synchronous: bool = False
    dead_time_ticks: int = 0
    tick: float = 10e-9            # ePWM time base (EPWMCLK period)
    period_ticks: int = 167        # TBPRD + 1
    L_saturation: tuple[tuple[float, float], ...] = ()   # ((|i_L| A, L H), ...) ascending; () = linear L

    def L_at(self, i: float) -> float:
        """The incremental inductance at current i (the table's, linear between its points)."""
        table = self.L_saturation
        if not table:
            return self.L
        a = abs(i)
        if a <= table[0][0]:
            return table[0][1]
        for (i0, L0), (i1, L1) in zip(table, table[1:]):
            if a <= i1:
                return L0 + (L1 - L0) * (a - i0) / (i1 - i0)
        return table[-1][1]


SATURATION_CHUNK_TICKS = 8      # a saturating inductor's L is held over at most this many ticks


@dataclass(frozen=True)
class Load:
    """An electronic load: constant resistance (``cr``, ohms) or constant current (``cc``, A)."""
    kind: str
    value: float


class Affine2:
    """x' = A x + b for 2x2 A, with exact propagation over any t >= 0."""

    __slots__ = ("a11", "a12", "a21", "a22", "b1", "b2", "diag", "xs1", "xs2", "_cache")

    def __init__(self, a11, a12, a21, a22, b1, b2):
        self.a11, self.a12, self.a21, self.a22, self.b1, self.b2 = a11, a12, a21, a22, b1, b2
        self.diag = a12 == 0.0 and a21 == 0.0
        if not self.diag:
            det = a11 * a22 - a12 * a21
            # steady state x_ss = -A^{-1} b (the coupled topologies are always invertible)
            self.xs1 = -(a22 * b1 - a12 * b2) / det
            self.xs2 = -(-a21 * b1 + a11 * b2) / det
        self._cache: dict[int, tuple] = {}

    def rate(self, x1, x2):
        return self.a11 * x1 + self.a12 * x2 + self.b1, self.a21 * x1 + self.a22 * x2 + self.b2

    def _expm(self, t):
        """e^{At} by Putzer's formula: e^{st}[f0 I + f1 (A - sI)], s = tr/2."""
        s = 0.5 * (self.a11 + self.a22)
        disc = s * s - (self.a11 * self.a22 - self.a12 * self.a21)
        if disc > 0:
            q = math.sqrt(disc)
            f0, f1 = math.cosh(q * t), (math.sinh(q * t) / q if q * t > 1e-8 else t)
        elif disc < 0:
            w = math.sqrt(-disc)
            f0, f1 = math.cos(w * t), math.sin(w * t) / w
        else:
            f0, f1 = 1.0, t
        e = math.exp(s * t)
        return (e * (f0 + f1 * (self.a11 - s)), e * f1 * self.a12,
                e * f1 * self.a21, e * (f0 + f1 * (self.a22 - s)))

    @staticmethod
    def _scalar(a, b, x0, t):
        """x' = a x + b, exact."""
        if a == 0.0:
            return x0 + b * t
        e = math.exp(a * t)
        return x0 * e + b * (e - 1.0) / a

    def propagate(self, x1, x2, t):
        if self.diag:
            return self._scalar(self.a11, self.b1, x1, t), self._scalar(self.a22, self.b2, x2, t)
        m11, m12, m21, m22 = self._expm(t)
        d1, d2 = x1 - self.xs1, x2 - self.xs2
        return self.xs1 + m11 * d1 + m12 * d2, self.xs2 + m21 * d1 + m22 * d2

    def propagate_ticks(self, x1, x2, n, tick):
        """Propagation over n whole ticks, from the cache of matrix exponentials."""
        c = self._cache.get(n)
        if c is None:
            t = n * tick
            if self.diag:
                c = ("d",) + tuple(self._diag_coeffs(t))
            else:
                c = ("m",) + self._expm(t)
            self._cache[n] = c
        if c[0] == "d":
            _, e1, g1, e2, g2 = c
            return x1 * e1 + g1, x2 * e2 + g2
        _, m11, m12, m21, m22 = c
        d1, d2 = x1 - self.xs1, x2 - self.xs2
        return self.xs1 + m11 * d1 + m12 * d2, self.xs2 + m21 * d1 + m22 * d2

    def _diag_coeffs(self, t):
        for a, b in ((self.a11, self.b1), (self.a22, self.b2)):
            if a == 0.0:
                yield 1.0
                yield b * t
            else:
                e = math.exp(a * t)
                yield e
                yield b * (e - 1.0) / a

    def zero_crossing(self, x1, x2, t_max):
        """The first t in (0, t_max] with i(t) = 0, given i(0) > 0 >= i(t_max) (Newton, bracketed)."""
        lo, hi = 0.0, t_max
        r1, _ = self.rate(x1, x2)
        t = min(max(-x1 / r1, 0.0), t_max) if r1 < 0 else 0.5 * t_max
        for _ in range(60):
            i, v = self.propagate(x1, x2, t)
            if i > 0:
                lo = t
            else:
                hi = t
            di, _ = self.rate(i, v)
            t_new = t - i / di if di != 0 else 0.5 * (lo + hi)
            if not lo < t_new < hi:
                t_new = 0.5 * (lo + hi)
            if abs(t_new - t) <= 1e-16 + 1e-14 * t:
                return t_new
            t = t_new
        return 0.5 * (lo + hi)


@dataclass
class Topologies:
    """The affine systems of one plant and one load, built once per load value."""
    S: Affine2
    D: Affine2
    Z: Affine2
    H: Affine2 | None
    B: Affine2 | None
    v_o: dict = field(default_factory=dict)    # topology -> (c_i, c_v, c_0): v_o = c_i i + c_v v + c_0


def topologies(p: PlantParams, load: Load) -> Topologies:
    L, C, R_L, R_C = p.L, p.C, p.R_L, p.R_C
    if load.kind == "cr":
        R = load.value
        Rt = R + R_C
        k = R / Rt
        # output node: v_o = k (v + R_C i_D); C dv/dt = (R i_D - v)/Rt
        def coupled(r_series, v_drop):
            return Affine2(-(R_L + r_series + R_C * k) / L, -k / L, R / (Rt * C), -1 / (Rt * C),
                           (p.V_in - v_drop) / L, 0.0)
        S = Affine2(-(R_L + p.R_on) / L, 0.0, 0.0, -1 / (Rt * C), p.V_in / L, 0.0)
        Z = Affine2(0.0, 0.0, 0.0, -1 / (Rt * C), 0.0, 0.0)
        B = Affine2(-(R_L) / L, 0.0, 0.0, -1 / (Rt * C), (p.V_in + p.V_F) / L, 0.0)
        vo_open = (0.0, k, 0.0)
        vo_coupled = (R_C * k, k, 0.0)
    elif load.kind == "cc":
        I = load.value
        def coupled(r_series, v_drop):
            return Affine2(-(R_L + r_series + R_C) / L, -1 / L, 1 / C, 0.0, (p.V_in - v_drop + R_C * I) / L, -I / C)
        S = Affine2(-(R_L + p.R_on) / L, 0.0, 0.0, 0.0, p.V_in / L, -I / C)
        Z = Affine2(0.0, 0.0, 0.0, 0.0, 0.0, -I / C)
        B = Affine2(-(R_L) / L, 0.0, 0.0, 0.0, (p.V_in + p.V_F) / L, -I / C)
        vo_open = (0.0, 1.0, -R_C * I)
        vo_coupled = (R_C, 1.0, -R_C * I)
    else:
        raise ValueError(f"unknown load kind {load.kind!r}")
    D = coupled(p.R_D, p.V_F)
    H = coupled(p.R_on, 0.0) if p.synchronous else None
    return Topologies(S=S, D=D, Z=Z, H=H, B=B if p.synchronous else None,
                      v_o={"S": vo_open, "Z": vo_open, "B": vo_open, "D": vo_coupled, "H": vo_coupled})


class Plant:
    """The converter, advanced one PWM period at a time for an applied (u, d)."""

    def __init__(self, p: PlantParams, load: Load, i_L: float = 0.0, v_C: float = 0.0):
        self.p = p
        self.x = [i_L, v_C]
        self.t = 0.0
        self.set_load(load)
        self.dcm_events: list[float] = []      # absolute times of diode turn-off (for tests)
        self.trace: list | None = None         # set to [] to record (t0, t1, topology, i0, i1, v_o) per interval
        self._t_in_period = 0.0
        self.last_topology = "Z"
        self.sampling = False                  # True: on-first periods record their four ADC instants
        self.sampling_off_first = False        # True (with sampling): off-first periods record theirs too
        self.samples: list | None = None       # in ``samples`` (None after a period not sampled)

    def set_load(self, load: Load) -> None:
        """The load (and, after ``self.p`` changed, the plant's parameters) from now on."""
        self.load = load
        self.top = topologies(self.p, load)
        self._saturated_tops: dict[int, Topologies] = {}      # by quantised L (a saturating inductor)

    def _topologies_at(self, i: float, rate: float, dt: float) -> Topologies:
        """The topologies with L at the current predicted for mid-chunk, i + rate dt / 2."""
        p = self.p
        unit = 1e-4 * p.L_saturation[0][1]
        q = round(p.L_at(i + 0.5 * rate * dt) / unit)
        top = self._saturated_tops.get(q)
        if top is None:
            top = self._saturated_tops[q] = topologies(replace(p, L=q * unit), self.load)
        return top

    def _conduct(self, name: str, i: float, v: float, n: int, stop_at_zero: bool = False):
        """(i, v, t) after n ticks in one topology; with ``stop_at_zero`` (the diode) it stops
        where i_L reaches zero: then i = 0 and t is that instant, else t = n ticks."""
        tick = self.p.tick
        if not self.p.L_saturation:
            sys_ = getattr(self.top, name)
            i1, v1 = sys_.propagate_ticks(i, v, n, tick)
            if stop_at_zero and i1 <= 0.0:
                t_star = sys_.zero_crossing(i, v, n * tick)
                return 0.0, sys_.propagate(i, v, t_star)[1], t_star
            return i1, v1, n * tick
        t = 0.0
        while n > 0:
            m = min(n, SATURATION_CHUNK_TICKS)
            sys_ = getattr(self._topologies_at(i, getattr(self.top, name).rate(i, v)[0] * self.p.L / self.p.L_at(i),
                                               m * tick), name)
            i1, v1 = sys_.propagate_ticks(i, v, m, tick)
            if stop_at_zero and i1 <= 0.0:
                t_c = sys_.zero_crossing(i, v, m * tick)
                return 0.0, sys_.propagate(i, v, t_c)[1], t + t_c
            i, v, n, t = i1, v1, n - m, t + m * tick
        return i, v, t

    def v_o(self, name: str, i: float, v: float) -> float:
        c_i, c_v, c0 = self.top.v_o[name]
        return c_i * i + c_v * v + c0

    def _record(self, name: str, dt: float, i0: float, i1: float, v1: float) -> None:
        self.last_topology = name
        if self.trace is not None:
            t0 = self.t + self._t_in_period
            self.trace.append((t0, t0 + dt, name, i0, i1, self.v_o(name, i1, v1)))
        self._t_in_period += dt

    def _interval(self, name: str, dt: float, i0: float, v0: float, i1: float, v1: float, boundary: list) -> None:
        """Record an interval and v_o at both its ends in its own topology: v_o jumps at a
        switching instant by R_C times the diode current that starts or stops there, and
        both sides of the jump are the output's."""
        self._record(name, dt, i0, i1, v1)
        boundary.extend((self.v_o(name, i0, v0), self.v_o(name, i1, v1)))

    def v_o_now(self) -> float:
        return self.v_o(self.last_topology, self.x[0], self.x[1])

    def switch_node(self, name: str, i: float, v_o: float, v_in: float) -> float:
        """v_sw for a topology (ringing in DCM not modelled: v_sw = V_in)."""
        p = self.p
        return {"S": p.R_on * i, "D": v_o + p.V_F + p.R_D * i, "H": v_o + p.R_on * i, "Z": v_in,
                "B": -p.V_F}[name]

    def _off(self, i, v, n, boundary):
        """Off interval of n ticks: diode (or synchronous FET), DCM when i_L reaches zero."""
        p, top = self.p, self.top
        tick = p.tick
        if p.synchronous:
            # dead time at both edges: [body diode][high-side FET][body diode]
            dt = min(p.dead_time_ticks, n // 2)
            if dt:
                i, v = self._dead(i, v, dt, boundary)
            if n - 2 * dt > 0:
                i0, v0 = i, v
                i, v, _ = self._conduct("H", i, v, n - 2 * dt)
                self._interval("H", (n - 2 * dt) * tick, i0, v0, i, v, boundary)
            if dt:
                i, v = self._dead(i, v, dt, boundary)
            return i, v
        if i <= 0.0:
            # the diode conducts only if the inductor would push current into the output
            i = 0.0
            if p.V_in - p.V_F - self.v_o("Z", 0.0, v) <= 0:
                v1 = top.Z.propagate_ticks(0.0, v, n, tick)[1]
                self._interval("Z", n * tick, 0.0, v, 0.0, v1, boundary)
                return 0.0, v1
        i1, v1, t_star = self._conduct("D", i, v, n, stop_at_zero=True)
        if i1 > 0.0:
            self._interval("D", n * tick, i, v, i1, v1, boundary)
            return i1, v1
        v_z = v1
        self.dcm_events.append(self.t + self._t_in_period + t_star)
        self._interval("D", t_star, i, v, 0.0, v_z, boundary)
        v_end = top.Z.propagate(0.0, v_z, n * tick - t_star)[1]
        self._interval("Z", n * tick - t_star, 0.0, v_z, 0.0, v_end, boundary)
        return 0.0, v_end

    def _dead(self, i, v, n, boundary):
        """Both FETs off: the high-side body diode carries i > 0, the low-side one i < 0."""
        name = "D" if i >= 0 else "B"
        i1, v1, _ = self._conduct(name, i, v, n)
        self._interval(name, n * self.p.tick, i, v, i1, v1, boundary)
        return i1, v1

    def _on(self, i, v, n, boundary):
        i0 = max(i, 0.0) if not self.p.synchronous else i
        i1, v1, _ = self._conduct("S", i0, v, n)
        self._interval("S", n * self.p.tick, i0, v, i1, v1, boundary)
        return i1, v1

    def _sampled(self, i, v, first: int, second: int, first_is_on: bool, boundary):
        """A period split at the four ePWM-triggered ADC instants (issue 12): the start, the
        middle of the first interval (``first // 2`` ticks), the switching instant and the
        middle of the second interval (half its ticks, rounded down). ``self.samples`` gets the
        true (i_L, v_o) at each, v_o that of the topology conducting just before the instant.
        Asynchronous (diode) stages only."""
        if self.p.synchronous:
            raise ValueError("sampling: the diode rectifier only (a synchronous stage's dead times sit at the edges)")
        on, off = (self._on, self._off) if first_is_on else (self._off, self._on)
        samples = [(i, self.v_o_now())]
        for n in (first // 2, first - first // 2):
            if n:
                i, v = on(i, v, n, boundary)
            samples.append((i, self.v_o(self.last_topology, i, v) if first else samples[0][1]))
        self._i_mid = i
        for n in (second // 2, second - second // 2):
            if n:
                i, v = off(i, v, n, boundary)
            samples.append((i, self.v_o(self.last_topology, i, v)))
        self.samples = samples[:4]
        return i, v

    def period(self, u: int, n_on: int) -> tuple[float, float, float, float]:
        """Advance one PWM period with the switch on for n_on ticks, on-first (u = 1) or
        off-first (u = 0). Returns (i_L, v_C, min v_o, max v_o) with the extremes over the
        interval boundaries, both sides of each (the piecewise-smooth v_o has its extremes
        there, and jumps there).
        ``v_o_now()`` is then the output voltage the next sample sees."""
        N = self.p.period_ticks
        n_on = min(max(int(n_on), 0), N)
        i, v = self.x
        self.samples = None
        boundary = [self.v_o("S" if (u == 1 and n_on > 0) else "D" if i > 0 else "Z", i, v)]
        self._t_in_period = 0.0
        self.i_peak_start = i          # i_L's extremes lie at the interval boundaries too
        if u == 1 and self.sampling:           # start, mid-on, turn-off, mid-off
            i, v = self._sampled(i, v, n_on, N - n_on, True, boundary)
        elif u == 0 and self.sampling and self.sampling_off_first:    # start, mid-off, turn-on, mid-on
            i, v = self._sampled(i, v, N - n_on, n_on, False, boundary)
        elif u == 1:
            if n_on:
                i, v = self._on(i, v, n_on, boundary)
            self._i_mid = i
            if N - n_on:
                i, v = self._off(i, v, N - n_on, boundary)
        else:
            if N - n_on:
                i, v = self._off(i, v, N - n_on, boundary)
            self._i_mid = i
            if n_on:
                i, v = self._on(i, v, n_on, boundary)
        self.i_peak = max(self.i_peak_start, i, self._i_mid)
        self.x = [i, v]
        self.t += N * self.p.tick
        return i, v, min(boundary), max(boundary)


def model_circuit_period(conv, T_s: float, u: int, i0: float, v0: float, V_in: float, G: float, d: float):
    """The exact end state (i_L, v_C) and period-average i_L of one period of the
    controller's own circuit (the converter section's L, C, R_L, R_C, an ideal switch and
    diode, a resistive load 1/G): matrix exponentials per interval, the exact diode turn-off
    instant, and the integral of i_L over each interval, A^-1 (x(h) - x(0) - b h). What the
    controller's one-period prediction approximates (bench/bench_prediction.py)."""
    R = 1.0 / G
    Rt, k = R + conv.R_C, R / (R + conv.R_C)
    on = Affine2(-conv.R_L / conv.L, 0.0, 0.0, -1 / (Rt * conv.C), V_in / conv.L, 0.0)
    off = Affine2(-(conv.R_L + conv.R_C * k) / conv.L, -k / conv.L, R / (Rt * conv.C), -1 / (Rt * conv.C),
                  V_in / conv.L, 0.0)
    dcm = Affine2(0.0, 0.0, 0.0, -1 / (Rt * conv.C), 0.0, 0.0)
    charge = [0.0]

    def integral_coupled(sys_, x, y, h):          # integral of i over the interval (A invertible)
        det = sys_.a11 * sys_.a22 - sys_.a12 * sys_.a21
        d1, d2 = y[0] - x[0] - sys_.b1 * h, y[1] - x[1] - sys_.b2 * h
        return (sys_.a22 * d1 - sys_.a12 * d2) / det

    def off_for(x, h):
        if h <= 0:
            return x
        i, v = max(x[0], 0.0), x[1]
        if i <= 0 and V_in - k * v <= 0:
            return 0.0, dcm.propagate(0.0, v, h)[1]
        i1, v1 = off.propagate(i, v, h)
        if i1 > 0:
            charge[0] += integral_coupled(off, (i, v), (i1, v1), h)
            return i1, v1
        t = off.zero_crossing(i, v, h)
        _, v_z = off.propagate(i, v, t)
        charge[0] += integral_coupled(off, (i, v), (0.0, v_z), t)
        return 0.0, dcm.propagate(0.0, v_z, h - t)[1]

    def on_for(x, h):
        if h <= 0:
            return x
        i = max(x[0], 0.0)
        y = on.propagate(i, x[1], h)
        charge[0] += (y[0] - i - on.b1 * h) / on.a11 if on.a11 != 0.0 else i * h + on.b1 * h * h / 2
        return y
    x = (i0, v0)
    x = off_for(on_for(x, d * T_s), (1 - d) * T_s) if u == 1 else on_for(off_for(x, (1 - d) * T_s), d * T_s)
    return x[0], x[1], charge[0] / T_s


def model_circuit_control_period(conv, T_pwm: float, pwm_periods: int, u: int, i0: float, v0: float, V_in: float,
                                 G: float, d: float):
    """:func:`model_circuit_period` over one control period: ``pwm_periods`` switching periods of
    ``T_pwm`` under (u, d). Returns the end state and the mean of their period-average currents."""
    i, v, avg = i0, v0, 0.0
    for _ in range(pwm_periods):
        i, v, a = model_circuit_period(conv, T_pwm, u, i, v, V_in, G, d)
        avg += a / pwm_periods
    return i, v, avg
