"""Tolerance samples: which board each sample of a sweep is, and that board as the SIL runs it.

A :class:`Plan` numbers the samples: first the tolerance corners (every varying quantity at a
bound), then the points of a scrambled Sobol sequence (or a Latin hypercube) mapped through each
quantity's distribution. Sample k of seed s is the same board whatever the sweep's size or its
number of workers (a Sobol point is the k-th of one sequence; the corners need no seed), so
``pecgen simulate SPEC --sample K --seed S`` runs it alone.

:func:`board` turns a sample's values into what :func:`sim.loop.run` takes: a spec whose plant,
sense chains and supply are that board's, and the scenario with its loads scaled. The controller
is not touched: it is the nominal spec's, as it ships.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from codegen.errors import PecgenError
from codegen.spec.schema import Scenario, Spec
from codegen.spec.tolerances import Tolerance, Tolerances

SAMPLERS = ("sobol", "lhs")
FULL_FACTORIAL_MAX = 64          # corners: all 2^d where that is at most this many, else an orthogonal array


def corners(d: int) -> np.ndarray:
    """Rows of 0/1 levels (low/high bound) for d quantities: the full factorial where 2^d <= 64,
    else a two-level orthogonal array with its fold-over (Sylvester-Hadamard rows and their
    mirror images: every quantity at both bounds equally often, every pair of quantities in all
    four combinations, and no main effect aliased with a two-factor interaction)."""
    if d == 0:
        return np.zeros((0, 0))
    if 2 ** d <= FULL_FACTORIAL_MAX:
        return np.array([[(k >> j) & 1 for j in range(d)] for k in range(2 ** d)], dtype=float)
    n = 1
    while n < d + 1:
        n *= 2
    H = np.array([[1]])
    while H.shape[0] < n:
        H = np.block([[H, H], [H, -H]])
    rows = H[:, 1:d + 1]                 # column 0 is all ones
    levels = np.vstack([rows, -rows])
    return (levels > 0).astype(float)


def _quantile(t: Tolerance, u: np.ndarray) -> np.ndarray:
    """The value at cumulative probability u in [0, 1] (0 and 1: the bounds)."""
    if t.distribution == "uniform":
        return t.lo + u * (t.hi - t.lo)
    from scipy.stats import truncnorm
    a, b = (t.lo - t.nominal) / t.sigma, (t.hi - t.nominal) / t.sigma
    return truncnorm.ppf(u, a, b, loc=t.nominal, scale=t.sigma)


@dataclass(frozen=True)
class Plan:
    """The samples of one sweep: ``n`` drawn points after the corners (``with_corners``)."""
    tolerances: Tolerances
    n: int
    seed: int = 0
    sampler: str = "sobol"
    with_corners: bool = True
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if self.sampler not in SAMPLERS:
            raise PecgenError(f"--sampler: unknown sampler {self.sampler!r}; fix: use one of {', '.join(SAMPLERS)}")

    @property
    def quantities(self) -> tuple[Tolerance, ...]:
        return self.tolerances.varying

    @cached_property
    def corner_levels(self) -> np.ndarray:
        return corners(len(self.quantities)) if self.with_corners else np.zeros((0, len(self.quantities)))

    @property
    def n_corners(self) -> int:
        return len(self.corner_levels)

    def __len__(self) -> int:
        return self.n_corners + self.n

    def kind(self, k: int) -> str:
        return "corner" if k < self.n_corners else self.sampler

    def _points(self, m: int) -> np.ndarray:
        """The first m drawn points in [0, 1)^d."""
        d = len(self.quantities)
        have = self._cache.get("points")
        if have is not None and len(have) >= m:
            return have
        if d == 0:                                  # every quantity fixed: each board is the nominal one
            return np.zeros((max(m, self.n), 0))
        from scipy.stats import qmc
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # Sobol's balance wants 2^m points; any prefix is still the sequence
            if self.sampler == "sobol":
                pts = qmc.Sobol(d, scramble=True, seed=self.seed).random(max(m, 1))
            else:
                pts = qmc.LatinHypercube(d, seed=self.seed).random(self.n)
        self._cache["points"] = pts
        return pts

    def unit(self, k: int) -> np.ndarray:
        """Sample k's cumulative probabilities, one per varying quantity."""
        if not 0 <= k < len(self):
            raise PecgenError(f"--sample: {k} is outside this sweep's 0..{len(self) - 1}; fix: give a sample the sweep "
                              "lists (its table's 'sample' column)")
        if k < self.n_corners:
            return self.corner_levels[k]
        return self._points(k - self.n_corners + 1)[k - self.n_corners]

    def params(self, k: int) -> dict[str, float]:
        """Sample k's value of every quantity (the fixed ones at their nominal)."""
        u = self.unit(k)
        out = {t.name: float(t.nominal) for t in self.tolerances.items}
        for t, u_ in zip(self.quantities, u):
            out[t.name] = float(_quantile(t, np.array([u_]))[0])
        return out


def _clamped_load(spec: Spec, kind: str, value: float, factor: float) -> float:
    """A scenario load scaled by the board's load factor, kept inside the envelope's R_load where
    the nominal value lies inside it (a fault's short or open load keeps its own value)."""
    lo, hi = spec.envelope.R_load
    if kind == "cc":
        lo, hi = spec.converter.V_o_ref / hi, spec.converter.V_o_ref / lo
    scaled = value * factor
    return min(max(scaled, lo), hi) if lo <= value <= hi else scaled


def board(spec: Spec, sc: Scenario, params: dict[str, float], k: int = 0) -> tuple[Spec, Scenario]:
    """The spec and scenario that :func:`sim.loop.run` takes for this board: its plant, sense
    chains and supply from ``params``, each scenario load scaled by ``params['load']``, the ADC's
    noise seed moved by k (each board its own noise). The controller keeps the nominal spec."""
    c, p = spec.converter, spec.plant
    L_ratio = params["L"] / c.L
    conv = replace(c, L=params["L"], C=params["C"], R_C=params["R_C"], R_L=params["R_L"], V_in=params["V_in"])
    adc = replace(p.adc, seed=p.adc.seed + k,
                  gains=tuple(params[f"gain_{ch}"] for ch in ("i_L", "v_C", "v_in")),
                  offsets=tuple(params[f"offset_{ch}"] for ch in ("i_L", "v_C", "v_in")))
    plant = replace(p, R_on=params["R_on"], V_F=params["V_F"], R_D=params["R_D"], adc=adc,
                    L_saturation=tuple((i, L * L_ratio) for i, L in p.L_saturation))
    f = params["load"]
    sc2 = replace(sc, value=_clamped_load(spec, sc.load, sc.value, f),
                  steps=tuple((t, _clamped_load(spec, sc.load, v, f)) for t, v in sc.steps),
                  L_saturation=(None if sc.L_saturation is None else
                                tuple((i, L * L_ratio) for i, L in sc.L_saturation)))
    return replace(spec, converter=conv, plant=plant), sc2


def regulated_setpoint(spec: Spec, params: dict[str, float]) -> float:
    """The output the firmware regulates on this board: its v_C channel reads gain v + offset,
    so holding that reading at V_o,ref puts v_o at (V_o,ref - offset) / gain. A sense chain's DC
    error is the board's accuracy, not the loop's: a sweep judges regulation around this value
    and reports the distance from V_o,ref apart (``dc_error_v``)."""
    return (spec.converter.V_o_ref - params["offset_v_C"]) / params["gain_v_C"]


def _finite(x):
    """JSON has no NaN: a figure that does not exist (a run that never settles) is null."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


def judged_run(spec: Spec, sc_name: str, ctl, params: dict[str, float], k: int, keep: list | None = None) -> dict:
    """One scenario on board k (``params``) with the nominal spec's controller: the figures of
    :func:`sim.metrics.metrics`, judged by the scenario's acceptance around the setpoint the
    board's v_C sense chain puts the output at (:func:`sim.tolerance.regulated_setpoint`), and
    ``dc_error_v``, that output's distance from V_o,ref (the sense chain's DC error).
    ``keep``: a list the run's (RunResult, board spec, board scenario) is appended to (a plot)."""
    from .loop import run
    from .metrics import acceptance, metrics, steady_window
    judge = replace(spec, converter=replace(spec.converter, V_o_ref=regulated_setpoint(spec, params)))
    board_spec, sc = board(spec, spec.scenario(sc_name), params, k)
    r = run(board_spec, sc, ctl)
    if keep is not None:
        keep.append((r, board_spec, sc))
    m = metrics(judge, r)
    window = steady_window(spec, r)
    why = acceptance(judge, sc_name, m)
    return {**{key: _finite(v) for key, v in m.items()}, "pass": not why, "why": "; ".join(why),
            "dc_error_v": float(np.mean(r.v_o_avg[window]) - spec.converter.V_o_ref),
            "within_ratings": m.get("within_ratings", True)}
