"""The windowed identifier in the loop (issue 12): the generated MPC step, whose model
coefficients come from ``pinn.identifier`` through its gate.

Every on-first period the loop hands over the four ADC samples (``sim.loop``: start, mid-on,
turn-off, mid-off, through the ADC model); after ``window`` of them the identifier (in float:
onnxruntime or torch; its network's fixed-point C is not used here, and its features are not
compiled yet) estimates L, C, R, R_L and R_C with a sigma each, the gate
takes the informative ones and holds the others, and the step's parameters (T_s/L, T_s/C,
C/T_s, R_L, R_C, as ``<prefix>_params_from_pinn`` sets them on the chip) follow the gate.
The compiled PINN is not used (``adaptive=False``).

Where the MPC also applies off-first periods (``controller.patterns: both``), those are not
sampled at these instants, and a window of the on-first ones is incomplete: each of its
periods still shows L in its on-interval rise, but the power balance that gives R (and the
drift that C, R_L and R_C would need) runs over every period. In an incomplete window only L
may pass the gate, and in any window only what ``trust`` names (default ``TRUSTED``)."""
from __future__ import annotations

import numpy as np

from codegen import fixed as F
from codegen.pipeline import Compiled
from sim.controllers import GeneratedMPC

from .identifier import PARAMS, Circuit, Gate, OnnxIdentifier, TrainedIdentifier, accumulate, features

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
                 trust: tuple[str, ...] = TRUSTED):
        super().__init__(comp, adaptive=False)
        self.ident, self.window_periods, self.trust = ident, window, trust
        self.spec = comp.spec
        self.T = Circuit.of(comp.spec, ident.config.physics).T

    def reset(self, v_o: float) -> None:
        super().reset(v_o)
        self.gate = Gate(self.ident.nominal)
        self._y: list = []
        self._d: list = []
        self._v_in: list = []
        self._k: list = []
        self._complete = True
        self.estimates: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (theta, sigma, held) per window
        self.at: list[int] = []            # the period (from the run's start, warm-up included) of each
        self.since: list[int] = []         # and the period its window began
        self._period = 0

    def observe(self, samples, d: float, v_in: float, u: int = 1) -> None:
        """One period: an on-first period's four samples [(i_L, v_o)] in SI (None for an
        off-first period, or ``u`` 0), its duty and V_in's sample."""
        self._period += 1
        if samples is None or u == 0:
            if self._y:                   # inside the window: it is no longer every period
                self._complete = False
            return
        self._y.append(samples)
        self._k.append(self._period)
        self._d.append(d)
        self._v_in.append(v_in)
        if len(self._y) < self.window_periods:
            return
        y, dd = np.array(self._y)[None], np.array(self._d)
        k = np.array(self._k) - self._k[0]
        X = features(self.spec, accumulate(y, dd, k), float(np.mean(self._v_in)), self.T)
        theta, sigma = self.ident.predict(X)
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
    from codegen.errors import PecgenError
    if impl != "c":
        raise PecgenError("--controller mpc-identified runs the generated step: drop --impl")
    if spec.pinn.identifier is None:
        raise PecgenError("--controller mpc-identified needs a pinn.identifier section; fix: add 'identifier: {}' "
                          "under 'pinn:' and run pecgen train SPEC --identifier")
    return IdentifiedMPC(comp, OnnxIdentifier(spec), spec.pinn.identifier.window_periods)
