"""Controllers the closed loop can run: the generated C (SIL, through ctypes), the CasADi
float reference of the same MPC, the paper's voltage-mode PI baseline, and open loop.

Every controller maps one sample (i_L, v_o, v_in in SI units, already through the ADC) to
(u, d) for the next period.
"""
from __future__ import annotations

import ctypes
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen import sampling
from codegen.check.hostbuild import build_host
from codegen.core import contract
from codegen.core.model import nominal_model_params
from codegen.core.reference import build_reference
from codegen.emit import printer as emit
from codegen.pipeline import Compiled

N_IN, N_OUT = contract.PINN_N_IN, contract.PINN_N_OUT


@dataclass
class Decision:
    u: int
    d: float          # duty as the controller commands it
    j: int | None     # index into D (MPC only)


CTYPES = {"int16_t": ctypes.c_int16, "int32_t": ctypes.c_int32, "uint16_t": ctypes.c_uint16, "float": ctypes.c_float}


def _struct(fields) -> type:
    return type("S", (ctypes.Structure,), {"_fields_": [(f.name, CTYPES[f.ctype]) for f in fields]})


class GeneratedMPC:
    """The generated C step (Q format or float32: the graph's number format), compiled for the
    host and called every period (through the harness's <spec>_host_step: a float step in the
    target's float environment, codegen.check.hostbuild).

    With the PINN compiled in (``adaptive``), every ``pinn.update_every`` periods the
    generated network runs on the last four samples and ``<name>_params_from_pinn`` turns
    its estimate into the step's model coefficients (as the slow task does on the chip);
    ``adaptive=False`` keeps the spec's nominal coefficients (``mpc-nominal``)."""

    name = "mpc"

    def __init__(self, comp: Compiled, workdir: Path | None = None, adaptive: bool = True):
        self._tmp = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pecgen-sil-")
            workdir = Path(self._tmp.name)
        host = build_host(comp, workdir)
        self.lib = host.lib
        ins, state, outs = emit.interface(comp.c_graph)
        self.fmt = comp.c_graph.number_format
        value_t = CTYPES[self.fmt.c_type(contract.VALUE)]
        self.In, self.State, self.Out = _struct(ins), _struct(state), _struct(outs)
        self.q_in = {f.name: f.q for f in ins}
        self.q_out = {f.name: f.q for f in outs}
        self.q_state = {f.name: f.q for f in state}
        p = comp.spec.c_prefix
        self._step = getattr(self.lib, f"{p}_host_step")
        self._step.argtypes = [ctypes.POINTER(self.State), ctypes.POINTER(self.In), ctypes.POINTER(self.Out)]
        self._step.restype = None
        self._init = getattr(self.lib, f"{p}_init")
        self._init.argtypes = [ctypes.POINTER(self.State), value_t]
        self._init.restype = None
        self.duties = comp.spec.controller.duty_set
        self.d_iq = list((value_t * len(self.duties)).in_dll(self.lib, f"{p}_duty_table"))
        # one conversion's scaling per channel (the monitors' instants), and the step's, of the
        # sum of a channel's conversions where several modules convert it (sensors.<ch>.pin as a list)
        self.scales = sampling.adc_scales(comp) if comp.spec.plant is not None else []
        self.step_scales = sampling.adc_scales(comp, summed=True) if comp.spec.plant is not None else []
        self.sensors = comp.spec.plant.sensors if comp.spec.plant is not None else None
        self.n_codes = sampling.n_codes(self.sensors) if self.sensors is not None else 3
        # this period's SOC0 sample of each channel's first pin, in IQ (what the firmware's health
        # monitor and identifier read); None: the step's own input
        self.first_iq: tuple[int, int, int] | None = None
        self.T_s = comp.spec.T_s
        self.s, self.x, self.o = self.State(), self.In(), self.Out()
        self._ps, self._px, self._po = ctypes.pointer(self.s), ctypes.pointer(self.x), ctypes.pointer(self.o)
        params = emit.param_fields(comp.c_graph)
        self.has_params = bool(params)
        self.delay = comp.spec.plant.computation_delay
        self.adaptive = adaptive and self.has_params and comp.pinn is not None
        if self.has_params:
            self.Params = _struct(params)
            self.q_param = {f.name: f.q for f in params}
            self.P = self.Params()
            self._pp = ctypes.pointer(self.P)
            self._step.argtypes = [ctypes.POINTER(self.State), ctypes.POINTER(self.Params), ctypes.POINTER(self.In),
                                   ctypes.POINTER(self.Out)]
            self._nominal = getattr(self.lib, f"{p}_params_nominal")
            self._nominal.argtypes = [ctypes.POINTER(self.Params)]
        self.split = comp.step_graph is not None       # rates.update_every > 1: the slow task <p>_update()
        if self.split:
            self._update = getattr(self.lib, f"{p}_update")
            self._update.argtypes = [ctypes.POINTER(self.State), ctypes.POINTER(self.Params)]
            self._update.restype = None
        if self.adaptive:
            # the window's features in the PINN's IQ formats, as the firmware's ISR forms them
            self.shift = {f["name"]: f["shift"] for f in sampling.window_features(comp)}
            self.every = comp.spec.pinn.update_every
            self._pinn = getattr(self.lib, f"{p}_pinn")
            self._pinn.argtypes = [ctypes.POINTER(ctypes.c_int32 * N_IN), ctypes.POINTER(ctypes.c_int32 * N_OUT)]
            self._from = getattr(self.lib, f"{p}_params_from_pinn")
            self._from.argtypes = [ctypes.POINTER(self.Params), ctypes.POINTER(ctypes.c_int32 * N_OUT)]
            self._win_c = (ctypes.c_int32 * N_IN)()
            self._est_c = (ctypes.c_int32 * N_OUT)()

    def reset(self, v_o: float) -> None:
        self._started = False           # step_codes: initialised from the first sample, as the firmware is
        self._init(self._ps, self._stored("v_C", v_o))      # in the v_C input's format
        if self.has_params:
            self._nominal(self._pp)
        if self.split:
            self._update(self._ps, self._pp)
        self.window: list[tuple] = []
        self.k = 0
        self.prev = (0, self.d_iq[0])

    def step(self, i_L: float, v_o: float, v_in: float) -> Decision:
        """One period from samples in SI units (the ADC model off): rounded to the step's inputs."""
        return self._step_iq(self._stored("i_L", i_L), self._stored("v_C", v_o), self._stored("v_in", v_in))

    def _stored(self, name: str, x: float):
        """An SI value as the step's input ``name`` holds it (IQ integer, or float32)."""
        return self.fmt.store(np.array([x]), self.q_in[name])[0].item()

    def step_codes(self, codes) -> Decision:
        """One period from the ADC codes, scaled as the firmware's ISR scales them
        (codegen.sampling.AdcScale); the first sample initialises the step, as there."""
        if len(codes) != self.n_codes:
            raise sampling.codes_error(self.sensors, len(codes))
        x = [s.iq(c) for s, c in zip(self.step_scales, sampling.channel_sums(self.sensors, codes))]
        if len(codes) > 3:
            self.first_iq = tuple(s.iq(c) for s, c in zip(self.scales, codes[:3]))
        if not self._started:
            self._init(self._ps, x[1])        # the sample in the v_C input's IQ format, as the ISR passes it
            self._started = True
            if self.split:
                # the firmware's first period: the state from this sample, the slow task's first run
                # (on CPU2) from it, and the switch off until that is in
                if self.has_params:
                    self._nominal(self._pp)
                self._update(self._ps, self._pp)
                self.protect = 0
                return Decision(0, 0.0, None)
        return self._step_iq(*x)

    def _step_iq(self, i_L: int, v_C: int, v_in: int) -> Decision:
        self.x.i_L, self.x.v_C, self.x.v_in = i_L, v_C, v_in
        if self.has_params:
            self._step(self._ps, self._pp, self._px, self._po)
        else:
            self._step(self._ps, self._px, self._po)
        if self.split and self.o.update_due:
            self._update(self._ps, self._pp)      # the slow task; its result is used from the next period
        j = self.o.d_index
        self.protect = int(getattr(self.o, "protect", 0))
        held = self.protect != 0                           # a rating tripped: the switch held off
        dec = Decision(0, 0.0, None) if held else Decision(self.o.u, self.duties[j], j)
        now = (dec.u, self.d_iq[j] if dec.j is not None else 0)      # the decision, its duty as the step's integer
        if self.adaptive:
            applied = self.prev if self.delay else now
            # the window in the PINN's IQ formats, formed from the step's integers as the ISR forms it
            sample = {"i_L": i_L, "v_C": v_C, "v_in": v_in, "u": applied[0], "d": applied[1]}
            self.window = (self.window + [tuple(self._feature(f, sample[f]) for f in contract.PINN_FEATURES)]
                           )[-contract.PINN_WINDOW:]
            self.k += 1
            if len(self.window) == contract.PINN_WINDOW and self.k % self.every == 0:
                self.update_params()
        self.prev = now
        return dec

    def observe(self, samples, d: float, v_in: float, u: int = 1) -> None:
        """A period's samples at the ADC instants, where a run asks the plant for them
        (``observes_instants``, e.g. to run beside the firmware's health monitor): the step
        itself reads only the period's start."""

    def _feature(self, name: str, value: int) -> int:
        """A step integer in the PINN input's IQ format (codegen.sampling.window_features):
        u as 0 or 2^q, the others shifted right."""
        if name == "u":
            return (1 << -self.shift["u"]) if value else 0
        return value >> self.shift[name]

    def update_params(self) -> None:
        """The slow task: the generated PINN on the window, then the coefficient conversion."""
        for k, v in enumerate(np.array(self.window, dtype=np.int64).ravel()):
            self._win_c[k] = int(v)
        self._pinn(ctypes.byref(self._win_c), ctypes.byref(self._est_c))
        self._from(self._pp, ctypes.byref(self._est_c))

    def diagnostics(self) -> dict:
        o, q, real = self.o, self.q_out, self.fmt.real
        d = {k: float(real(getattr(o, k), q[k])) for k in ("G_f", "d_ss", "i_L_ref", "i_L_pred")}
        if self.has_params and "TsL" in self.q_param:      # the model coefficients are parameters (PINN)
            d["L_hat"] = self.T_s / float(real(self.P.TsL, self.q_param["TsL"]))
            d["C_hat"] = float(real(self.P.CTs, self.q_param["CTs"])) * self.T_s
        return d


class ReferenceMPC:
    """The CasADi float reference of the same controller (slow: for comparison runs)."""

    name = "mpc-reference"

    def __init__(self, comp: Compiled):
        self.ref = build_reference(comp.program)
        self.duties = comp.spec.controller.duty_set
        self.comp = comp

    def reset(self, v_o: float) -> None:
        self.state = contract.initial_state(self.comp.spec, v_o)
        # the float reference runs with the nominal model
        self.params = nominal_model_params(self.comp.spec) if self.comp.program.model_params else {}

    def step(self, i_L: float, v_o: float, v_in: float) -> Decision:
        leaves = {"i_L": np.array([i_L]), "v_C": np.array([v_o]), "v_in": np.array([v_in])}
        leaves.update({k: np.array([v]) for k, v in self.state.items()})
        leaves.update({k: np.array([v]) for k, v in self.params.items()})
        out = self.ref.evaluate(leaves)
        k = int(out["k_opt"][0])
        u, j = divmod(k, len(self.duties))
        self.protect = int(round(out["protect"][0])) if "protect" in out else 0
        held = self.protect != 0                           # a rating tripped: the switch held off
        chosen = {"u": 0.0, "d": 0.0} if held else {"u": float(u), "d": self.duties[j]}

        def value(src):        # a decision, a prologue value, or the chosen candidate's payload
            return chosen[src] if src in chosen else float(out[src][0] if src in out else out[f"{src}_all"][0, k])
        prog = self.comp.program
        due = prog.update_every == 1 or out["update_due"][0] > 0.5
        # the slow task's own state (G_hat) moves only when a window ends, as <spec>_update() runs
        self.state = {st: value(src) if (due or st not in prog.update_owned) else self.state[st]
                      for st, src in prog.state_update.items()}
        self._diag = {"G_f": float(out["G_f"][0]), "d_ss": float(out["d_ss"][0]), "i_L_ref": float(out["i_L_ref"][0]),
                      "i_L_pred": float(out["i_L_pred_all"][0, k])}
        return Decision(0, 0.0, None) if held else Decision(u, self.duties[j], j)

    def diagnostics(self) -> dict:
        return self._diag


class VoltagePI:
    """Voltage-mode PI on v_o (the paper's baseline): d = d_ff + k_p e + k_i T_s sum(e),
    with anti-windup by clamping; gains from :func:`sim.tuning.tune_pi`. ``i_limit`` (the
    spec's ratings.i_L_peak): a peak-current limit that respects the rating through the
    one-period computation delay: the current at the start of the period the duty applies
    to is at most i_L + V_in d_prev T_s / L (this period's on-time rise; the off interval
    does not raise it while v_o >= V_in), and the duty is capped so that the on-time rise
    from there stays below the limit: d <= (i_limit - that) L / (V_in T_s). A sample at or
    above the limit holds the switch off and the integrator. (A cap on the sample alone let
    the start-up reach 16.9 A against a 14 A rating: the MPC meets the same rating through
    its i_ref_max and its protection.) ``L``: the design's inductance. With ``pwm_periods``
    k > 1 (sampling.pwm_periods) the duty holds for k switching periods of T_s / k, and the
    current moves by about k (V_in - (1 - d) v_o) T_s / (k L) over them: the start is the
    sample plus that under d_prev (where it rises), and the cap keeps the start plus that
    under d, plus the last switching period's on-time rise, below the limit."""

    name = "pi"

    def __init__(self, k_p: float, k_i: float, T_s: float, V_ref: float, d_ff: float,
                 d_min: float = 0.0, d_max: float = 0.9, i_limit: float | None = None, L: float | None = None,
                 pwm_periods: int = 1):
        self.k_p, self.k_i, self.T_s, self.V_ref, self.d_ff = k_p, k_i, T_s, V_ref, d_ff
        self.pwm_periods = pwm_periods
        self.d_min, self.d_max = d_min, d_max
        self.i_limit, self.L = i_limit, L
        self.integ = 0.0
        self.d_prev = 0.0

    def reset(self, v_o: float) -> None:
        self.integ = 0.0
        self.d_prev = 0.0

    def preset(self, duty: float) -> None:
        """Bumpless start on a steady orbit of duty ``duty`` (sim.loop, a 'steady' scenario):
        the integrator holds duty - d_ff. Started at 0, the envelope PI's few-hertz crossover
        had not settled after the 10 ms warm-up, and its drift counted as ripple."""
        self.integ = duty - self.d_ff
        self.d_prev = duty

    def step(self, i_L: float, v_o: float, v_in: float) -> Decision:
        if self.i_limit is not None and i_L >= self.i_limit:
            self.d_prev = 0.0
            return Decision(1, 0.0, None)          # the current limit: off for the period, integrator held
        e = self.V_ref - v_o
        integ = self.integ + self.k_i * self.T_s * e
        d = self.d_ff + self.k_p * e + integ
        d_cap = self.d_max
        if self.i_limit is not None and self.L is not None and v_in > 0:
            if self.pwm_periods > 1:
                k, t = self.pwm_periods, self.T_s / self.pwm_periods / self.L    # A per volt per switching period
                start = i_L + k * max(0.0, (v_in - (1 - self.d_prev) * v_o) * t)
                # start + k (v_in - v_o + d v_o) t + d v_in t <= i_limit
                d_cap = min(d_cap, max(0.0, (self.i_limit - start - k * (v_in - v_o) * t) / ((k * v_o + v_in) * t)))
            else:
                rise = v_in * self.T_s / self.L        # A per unit of duty
                d_cap = min(d_cap, max(0.0, (self.i_limit - (i_L + self.d_prev * rise)) / rise))
        if self.d_min <= d <= d_cap:
            self.integ = integ                     # anti-windup: integrate only when unsaturated
        self.d_prev = min(max(d, self.d_min), d_cap) if d_cap >= self.d_min else d_cap
        return Decision(1, self.d_prev, None)

    def diagnostics(self) -> dict:
        return {}


class OpenLoop:
    name = "open-loop"

    def __init__(self, duty: float):
        if not 0.0 <= duty <= 1.0 or math.isnan(duty):
            raise ValueError("duty must lie in [0, 1]")
        self.duty = duty

    def reset(self, v_o: float) -> None:
        pass

    def step(self, i_L: float, v_o: float, v_in: float) -> Decision:
        return Decision(1, self.duty, None)

    def diagnostics(self) -> dict:
        return {}
