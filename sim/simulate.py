"""`pecgen simulate`: one scenario, one or more controllers, metrics (+ plot)."""
from __future__ import annotations

from pathlib import Path

from codegen.errors import PecgenError
from codegen.pipeline import compile_spec, identifier_hands_over
from codegen.spec.schema import Spec

from .controllers import GeneratedMPC, OpenLoop, ReferenceMPC, VoltagePI
from .loop import run
from .metrics import metrics, step_time
from .plots import plot_runs
from .tuning import plant_params, tune_pi

CONTROLLERS = ("mpc", "mpc-nominal", "mpc-identified", "mpc-monitored", "pi", "open-loop")
ABOVE = ("mpc-identified", "mpc-monitored")      # pinn/'s controllers: the command line passes their factories


def make_controller(spec: Spec, name: str, impl: str = "c", duty: float | None = None, comp=None,
                    isr_timing: str = "none", factories: dict | None = None):
    """A controller by name. ``factories``: controllers of the layers above sim/ (the
    ``mpc-identified`` of pinn/online.py and the ``mpc-monitored`` of pinn/health.py, which the
    command line passes), name -> f(spec, compiled step, impl). ``mpc`` is the step with its
    parameters as the firmware moves them: the identifier's L where CPU2 hands it over
    (codegen.pipeline.identifier_hands_over; sim.firmware.IdentifierTwin), else the PINN's."""
    if name in ("mpc", "mpc-nominal"):
        comp = comp or compile_spec(spec, with_pinn=name == "mpc")
        if impl == "firmware":
            if name != "mpc":
                raise PecgenError("--impl firmware runs the firmware as generated (PINN on CPU2): use --controller mpc")
            from .firmware import FirmwareMPC
            isr = None
            if isr_timing == "audit":
                from codegen.timing.audit import audit
                isr = audit(comp)["functions"][f"{spec.c_prefix}_isr"]["cycles"]
            return FirmwareMPC(comp, isr_cycles=isr)
        if impl == "reference":
            ctl = ReferenceMPC(comp)
        elif name == "mpc" and identifier_hands_over(comp):
            # the step as the firmware runs it: the identifier's L
            from .firmware import IdentifierTwin
            ctl = IdentifierTwin(comp)
        else:
            ctl = GeneratedMPC(comp, adaptive=name == "mpc")
        ctl.name = name if impl == "c" else f"{name}-reference"
        return ctl
    if name in (factories or {}):
        comp = comp or compile_spec(spec, with_pinn=False)
        if not comp.graph.number_format.hosts_estimators:
            raise PecgenError(f"--controller {name}: target {spec.target.name} computes the step in float32, and the "
                              "estimators are not compiled for a float step yet (docs/float32.md); fix: run --controller "
                              "mpc-nominal, or the spec on target c28x")
        return factories[name](spec, comp, impl)
    if name == "pi":
        t = tune_pi(spec)
        return VoltagePI(t.k_p, t.k_i, spec.T_s, spec.converter.V_o_ref, t.d_ff,
                         d_min=0.0, d_max=max(spec.controller.duty_set),
                         i_limit=spec.ratings.i_L_peak if spec.ratings is not None else None, L=spec.converter.L,
                         pwm_periods=spec.pwm_periods)
    if name == "open-loop":
        if duty is None:
            raise PecgenError("--controller open-loop needs --duty D (0 <= D <= 1)")
        return OpenLoop(duty)
    if name in ABOVE:
        raise PecgenError(f"{name} is pinn/'s: pass its factory (pecgen simulate does)")
    raise PecgenError(f"unknown controller {name!r}; use one of {', '.join(CONTROLLERS)}")


def simulate(spec: Spec, scenario: str, controllers: list[str], impl: str = "c", duty: float | None = None,
             plot: Path | None = None, isr_timing: str = "none", factories: dict | None = None,
             sample: tuple | None = None) -> dict:
    """``sample``: (sim.tolerance.Plan, k): run on that board of a sweep, judged as the sweep judges
    it (sim.tolerance.judged_run), with the nominal spec's controller."""
    sc = spec.scenario(scenario)
    if sample is not None:
        return _simulate_sample(spec, scenario, controllers, impl, duty, sample, factories, plot)
    comp = _compiled_for(spec, controllers)
    runs, out = [], []
    for name in controllers:
        ctl = make_controller(spec, name, impl, duty, comp, isr_timing, factories)
        r = run(spec, sc, ctl)
        runs.append(r)
        out.append(metrics(spec, r))
        if hasattr(ctl, "summary"):            # a monitor beside the step (mpc-monitored): its estimates and flags
            out[-1]["health"] = ctl.summary()
        if hasattr(ctl, "cpu2_summary"):       # the firmware: what its CPU2 published
            out[-1]["cpu2"] = ctl.cpu2_summary()
    if plot is not None:
        plot_runs(runs, plant_params(spec, sc.scale_at(0.0), saturation=sc.L_saturation), spec.converter.V_o_ref, step_time(spec, scenario),
                  plot, f"{spec.name}: {scenario}" + (f" ({sc.description})" if sc.description else ""),
                  ratings=spec.ratings)
    result = {"spec": spec.name, "scenario": scenario, "runs": out}
    if len(out) == 1:
        result.update(out[0])
    if plot is not None:
        result["plot"] = str(plot)
    return result


def _compiled_for(spec: Spec, controllers: list[str]):
    """The step the MPC controllers share; the PINN is compiled (and its ONNX model read) only
    where a controller uses it. None where no MPC runs."""
    if not any(c.startswith("mpc") for c in controllers):
        return None
    return compile_spec(spec, with_pinn="mpc" in controllers)


def _simulate_sample(spec: Spec, scenario: str, controllers: list[str], impl: str, duty: float | None, sample,
                     factories: dict | None, plot: Path | None = None) -> dict:
    """One scenario on board k of a sweep's plan (``pecgen simulate --sample K --seed S``)."""
    from .tolerance import judged_run, regulated_setpoint
    plan, k = sample
    params = plan.params(k)
    comp = _compiled_for(spec, controllers)
    out, kept = [], []
    for name in controllers:
        m = judged_run(spec, scenario, make_controller(spec, name, impl, duty, comp, "none", factories), params, k,
                       keep=kept)
        out.append({**m, "controller": name})
    result = {"spec": spec.name, "scenario": scenario, "runs": out, "sample": k, "kind": plan.kind(k),
              "seed": plan.seed, "params": params, "setpoint_v": regulated_setpoint(spec, params)}
    if plot is not None:
        _, board_spec, board_sc = kept[0]
        plot_runs([r for r, _, _ in kept], plant_params(board_spec, board_sc.scale_at(0.0), saturation=board_sc.L_saturation),
                  regulated_setpoint(spec, params), step_time(spec, scenario), plot,
                  f"{spec.name}: {scenario}, board {k} ({plan.kind(k)}, seed {plan.seed})", ratings=spec.ratings)
        result["plot"] = str(plot)
    if len(out) == 1:
        result.update(out[0])
    return result
