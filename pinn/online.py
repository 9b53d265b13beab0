"""The windowed identifier in the loop (issue 12): the generated MPC step, whose model
coefficients come from ``pinn.identifier`` through its gate.

Every on-first period the loop hands over the four ADC samples (``sim.loop``: start, mid-on,
turn-off, mid-off, through the ADC model); after ``window`` of them the identifier (in float:
onnxruntime or torch; or, ``compiled``, the generated fixed-point C of its features and its
network, codegen/estimators/identifier_features.py and codegen/estimators/identifier.py, as the firmware
would run them: ``CompiledChain``) estimates L, C, R, R_L and R_C with a sigma each, the gate
takes the informative ones and holds the others, and the step's parameters (T_s/L, T_s/C,
C/T_s, R_L, R_C, as ``<prefix>_params_from_pinn`` sets them on the chip) follow the gate.
The compiled PINN is not used (``adaptive=False``).

With ``firmware_reads`` it also leaves out the periods whose duty the ADC cannot sample at
the four instants (``codegen.estimators.health.observable``), as the firmware's ISR does.

With ``pinn.identifier.every`` = n > 1 it reads only the periods whose count is a multiple of
n (as firmware on a core that cannot take every period would), and a window of ``window``
reads spans about n times as many periods. Its k counts those periods (the period over n), so
that the features see the spacing they trained on.

Where the MPC also applies off-first periods (``controller.patterns: both``), those are not
sampled at these instants, and a window of the on-first ones is incomplete: each of its
periods still shows L in its on-interval rise, but the power balance that gives R (and the
drift that C, R_L and R_C would need) runs over every period. In an incomplete window only L
may pass the gate, and in any window only what ``trust`` names (default ``TRUSTED``).

Each window also records whether its features left the range the compiled network's inputs
are saturated to (the training range, padded: ``codegen.estimators.identifier.feature_bounds``):
there the network extrapolates, and the firmware's estimate is the clipped one's. The gate
still takes such a window on its sigma (docs/pinn.md: gating them cost the saturation
scenario more than it saved); ``outside`` says which they were."""
from __future__ import annotations

import numpy as np

from codegen.errors import PecgenError
from codegen.estimators.health import observable
from codegen.fxp import fixed as F
from codegen.pipeline import Compiled
from sim.controllers import GeneratedMPC

from .identifier import PARAMS, Circuit, Gate, OnnxIdentifier, TrainedIdentifier, _estimates, accumulate, features

# What the loop takes from the identifier: L. Its sigma is calibrated on open-loop windows; in
# closed loop the MPC picks each duty from the period's start state, which the training
# windows do not do, and the power balance that gives R shifts with that correlation: at
# 24 ohm under feedback R came out 4-8 % high with a sigma of 1-2.5 % (docs/pinn.md). The
# other estimates are computed and recorded, and held.
TRUSTED = ("L",)


class IdentifiedMPC(GeneratedMPC):
    """The generated step (C, through ctypes) with the identifier's gated estimates as its
    model coefficients; ``ident`` a trained identifier or its ONNX (``OnnxIdentifier``)."""
    name = "mpc-identified"
    observes_instants = True          # sim.loop samples the four instants and calls observe()

    def __init__(self, comp: Compiled, ident: TrainedIdentifier | OnnxIdentifier, window: int = 256,
                 trust: tuple[str, ...] = TRUSTED, every: int | None = None, compiled: bool = False,
                 firmware_reads: bool = False):
        super().__init__(comp, adaptive=False)
        if firmware_reads and comp.health is None:
            raise PecgenError("firmware_reads: the firmware's identifier reads the health monitor's instants; "
                              "fix: add a health section")
        self.health = comp.health if firmware_reads else None   # read only what the firmware can (observable)
        self.chain = CompiledChain(comp) if compiled else None   # the generated C of its features and network
        self.ident, self.window_periods, self.trust = ident, window, trust
        s = comp.spec.pinn.identifier if comp.spec.pinn is not None else None
        self.every = every or (s.every if s is not None else 1)   # it reads one period in this many
        self.spec = comp.spec
        self.circuit = Circuit.of(comp.spec, ident.config.physics)
        self.T = self.circuit.T
        ci = comp.identifier
        self.bounds = np.array(list(ci.bounds.values())) if ci is not None else None   # (features, [lo, hi])

    def reset(self, v_o: float) -> None:
        super().reset(v_o)
        self.gate = Gate(self.ident.nominal)
        if self.chain is not None:
            self.chain.features.reset()
        self._y: list = []
        self._d: list = []
        self._v_in: list = []
        self._k: list = []
        self._complete = True
        self.estimates: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (theta, sigma, held) per window
        self.outside: list[bool] = []      # per window: a feature outside the compiled network's input range
        self.at: list[int] = []            # the period (from the run's start, warm-up included) of each
        self.since: list[int] = []         # and the period its window began
        self._period = 0

    def observe(self, samples, d: float, v_in: float, u: int = 1) -> None:
        """One period: an on-first period's four samples [(i_L, v_o)] in SI (None for an
        off-first period, or ``u`` 0), its duty and V_in's sample."""
        self._period += 1
        if self._period % self.every:     # not a period it reads (pinn.identifier.every)
            return
        if samples is None or u == 0:
            if self._y:                   # inside the window: it is no longer every period
                self._complete = False
            return
        if self.health is not None and not observable(self.health, 1, round(d * self.health.ticks)):
            return                        # the ADC cannot convert its four instants: the firmware never reads it
        closed = (self.chain.observe(samples, d, v_in, self._period // self.every, self.ident.nominal)
                  if self.chain is not None else None)
        self._y.append(samples)
        self._k.append(self._period // self.every)   # k counts the periods it could read, as in training
        self._d.append(d)
        self._v_in.append(v_in)
        if len(self._y) < self.window_periods:
            return
        if self.chain is None:
            y, dd = np.array(self._y)[None], np.array(self._d)
            k = np.array(self._k) - self._k[0]
            X = features(self.spec, accumulate(y, dd, k, self.circuit.ticks), float(np.mean(self._v_in)), self.T,
                         self.circuit.losses)
            theta, sigma = self.ident.predict(X)
            x = X[0]
        elif closed is None:
            raise RuntimeError("the compiled features did not close the window the loop closed")
        else:
            theta, sigma = closed
            x = self.chain.last_features
        if self.bounds is not None:
            self.outside.append(bool(np.any((x < self.bounds[:, 0]) | (x > self.bounds[:, 1]))))
        allowed = set(self.trust) if self._complete else set(self.trust) & {"L"}
        sigma = np.where(np.isin(np.array(PARAMS), sorted(allowed)), sigma, np.inf)   # inf: never taken
        held = self.gate.update(theta[0], sigma[0])
        self.estimates.append((theta[0], sigma[0], held.copy()))
        self.at.append(self._period)
        self.since.append(self._k[0])
        self._set(dict(zip(PARAMS, held)))
        self._y, self._d, self._v_in, self._k, self._complete = [], [], [], [], True

    def _set(self, est: dict[str, float]) -> None:
        """The step's coefficients from the gate's values, each saturated to the PINN's drift
        range first (as ``<prefix>_params_from_pinn`` does): the step's Q formats hold those."""
        cfg, c = self.spec.pinn, self.spec.converter
        drift = {"L": (cfg.L_range, c.L), "C": (cfg.C_range, c.C), "R_L": (cfg.R_L_range, c.R_L),
                 "R_C": (cfg.R_C_range, c.R_C)}
        for k, ((lo, hi), nominal) in drift.items():
            est[k] = min(max(est[k], lo * nominal), hi * nominal)
        T_s = self.spec.T_s
        values = {"TsL": T_s / est["L"], "TsC": T_s / est["C"], "CTs": est["C"] / T_s,
                  "R_L_hat": est["R_L"], "R_C_hat": est["R_C"]}
        for k, v in values.items():
            if k in self.q_param:
                setattr(self.P, k, F.quantise(v, self.q_param[k]))

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d["L_taken"] = float(self.gate.value[0])
        return d


def factory(spec, comp: Compiled, impl: str) -> IdentifiedMPC:
    """``pecgen simulate --controller mpc-identified``: the spec's committed identifier
    (``pecgen train --identifier``), run with onnxruntime."""
    if impl != "c":
        raise PecgenError("--controller mpc-identified runs the generated step: drop --impl")
    if spec.pinn.identifier is None:
        raise PecgenError("--controller mpc-identified needs a pinn.identifier section; fix: add 'identifier: {}' "
                          "under 'pinn:' and run pecgen train SPEC --identifier")
    return IdentifiedMPC(comp, OnnxIdentifier(spec), spec.pinn.identifier.window_periods)


class CompiledChain:
    """The identifier as the firmware would run it: ``<spec>_ident_observe`` (its features,
    codegen/estimators/identifier_features.py) and ``<spec>_identifier`` (its network,
    codegen/estimators/identifier.py), the generated C loaded with ctypes
    (``codegen.estimators.identifier.HostIdentifier``), on the samples in the step's IQ formats.
    ``observe`` returns (theta SI, sigma relative) where a read closed a window, as the float
    chain's ``predict`` does."""

    def __init__(self, comp: Compiled):
        from codegen.estimators.identifier import HostIdentifier, output_q
        self.host = HostIdentifier(comp)
        self.features = self.host.features
        ci = comp.identifier
        self._scale = 2.0 ** -output_q(ci).astype(float)
        self._q = ci.features.q_in
        self._ticks = ci.features.ticks
        self._feature_scale = 2.0 ** -np.array(list(ci.input_q().values()), dtype=float)
        self.last_features: np.ndarray | None = None   # the C's features of the last closed window, SI

    def _iq(self, x: float, ch: int) -> int:
        return int(np.floor(x * 2.0 ** self._q[ch] + 0.5))

    def observe(self, samples, d: float, v_in: float, period: int, nominal: np.ndarray):
        """One read: the four (i_L, v_o) samples in SI, the duty, V_in's sample, the read's period
        count. (theta, sigma), each (1, 5), against ``nominal`` theta_0, where it closed a window,
        else None."""
        out = self.host.observe([self._iq(i, 0) for i, _ in samples], [self._iq(v, 1) for _, v in samples],
                                self._iq(v_in, 2), int(round(d * self._ticks)), period)
        if out is None:
            return None
        self.last_features = np.array(self.host.last_features, dtype=float) * self._feature_scale
        return _estimates((np.array(out, dtype=float) * self._scale)[None], nominal)
