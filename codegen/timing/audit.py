"""Timing and memory audit of the generated functions against a target (DESIGN §5, §8).

Static: every IR operation costs what its instruction sequence costs on the target
(``codegen/targets/<target>/cost.yaml``: cycles and code words per cost class, each with its
source), along the worst path (every division taken, every arg-min update taken). Functions
compose their operations the way the printer emits them: the prologue once, the candidate
body once per candidate (unrolled) or once per loop iteration, the arg-min and the stores.
The ISR adds its entry, context save, ADC reads, scaling, the CMPA write and the PIE
acknowledge, and must finish within the period less the ADC's sampling and conversion.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace

from codegen import targets
from codegen.core import branches, contract
from codegen.core.ir import LEAF_OPS, Graph, loop_body, prologue_nodes
from codegen.emit import printer as emit
from codegen.errors import SpecError
from codegen.estimators import health as health_codegen
from codegen.estimators import identifier_features
from codegen.pipeline import compile_spec, identifier_runs, number_format
from codegen.targets.target import CostModel


def load_target(name: str) -> CostModel:
    """The cost model of the target called ``name`` (codegen/targets/<name>/cost.yaml)."""
    if name not in targets.names():
        raise SpecError("--target", f"unknown target {name!r}", f"use one of {', '.join(targets.names())}")
    return targets.get(name).cost_model


@dataclass
class FunctionCost:
    """Worst-path cycles and code words of one generated function, with where they go."""
    name: str
    cycles: float = 0.0
    words: float = 0.0
    classes: Counter = field(default_factory=Counter)      # cost class -> executions on the path
    stack_words: int = 0
    in_code: Counter = field(default_factory=Counter)      # cost class -> occurrences in the code (both arms of an if)

    class_cycles: Counter = field(default_factory=Counter)
    stage_cycles: Counter = field(default_factory=Counter)   # stage -> cycles on the path (the step: model.STAGES)

    def add(self, model: CostModel, cls: str, times: float = 1, code_times: float | None = None,
            param: int | None = None, stage: str | None = None) -> None:
        c = model.ops[cls]
        cycles = c.cycles_at(param) * times
        self.cycles += cycles
        if stage is not None:
            self.stage_cycles[stage] += cycles
        self.words += c.words * (times if code_times is None else code_times)
        self.classes[cls] += times
        self.in_code[cls] += times if code_times is None else code_times
        self.class_cycles[cls] += cycles

    def stages(self) -> list[dict]:
        """Cycles by stage on the worst path, the most first (the step: where the time goes)."""
        return [{"stage": k, "cycles": v} for k, v in sorted(self.stage_cycles.items(), key=lambda kv: (-kv[1], kv[0]))]

    def breakdown(self, model: CostModel) -> list[dict]:
        rows = [{"class": k, "count": v, "in_code": self.in_code[k], "cycles": self.class_cycles[k],
                 "basis": model.ops[k].basis}
                for k, v in self.classes.items() if v or self.in_code[k]]
        return sorted(rows, key=lambda r: (-r["cycles"], r["class"]))


def node_classes(g: Graph, i: int, compile_time: set[int]) -> list[tuple[str, int | None]]:
    """The cost classes node i executes, each with its parameter, as its number format says
    (Q format: its operation's class plus the alignment shifts of its run-time operands;
    float32: one instruction class)."""
    n = g.nodes[i]
    args = [g.nodes[a] for a in n.args]
    return g.number_format.node_costs(n, args, [a in compile_time for a in n.args])


def _cost_nodes(fc: FunctionCost, model: CostModel, g: Graph, nodes, compile_time: set[int], times: float,
                code_times: float, stage=None) -> None:
    """Add the nodes' classes; ``stage``: a stage name, or a function of the node's index."""
    for i in nodes:
        st = stage(i) if callable(stage) else stage
        for cls, param in node_classes(g, i, compile_time):
            fc.add(model, cls, times, code_times, param, st)


def cycles_of(model: CostModel, g: Graph, nodes, compile_time: set[int]) -> float:
    """The cycles of ``nodes``, each once (an if's arm)."""
    return sum(model.ops[cls].cycles_at(param) for i in nodes for cls, param in node_classes(g, i, compile_time))


def _max_live(g: Graph, order: list[int]) -> int:
    """Most values live at once along ``order`` (a straight-line statement sequence): a value
    lives from its statement to its last use (a root: to the end)."""
    pos = {i: k for k, i in enumerate(order)}
    last = {i: k for k, i in enumerate(order)}
    for k, i in enumerate(order):
        for a in g.nodes[i].args:
            if a in pos:
                last[a] = max(last[a], k)
    for r in g.roots():
        if r in last:
            last[r] = len(order)
    delta = Counter()
    for i, k in pos.items():
        delta[k] += 1
        delta[last[i] + 1] -= 1
    live = peak = 0
    for k in range(len(order) + 2):
        live += delta.get(k, 0)
        peak = max(peak, live)
    return peak


def _stack_words(model: CostModel, live: int) -> int:
    return 2 * max(0, live - int(model.memory.get("registers_int32", 4)))


HOISTED = "candidates (once per u)"    # a candidate's terms that do not depend on d, computed once per u


def step_cost(model: CostModel, g: Graph, name: str, unroll: bool,
              stages: dict[str, str] | None = None) -> FunctionCost:
    """``<spec>_step``: prologue, the candidates (2M, or the structured solver's windows),
    arg-min, outputs and state update. ``stages`` (the program's binding -> stage) splits the
    prologue's cycles by stage (``stage_cycles``)."""
    fc = FunctionCost(name)
    stages = stages or {}
    loopvar = {i for i, n in enumerate(g.nodes) if n.op == "loopvar"}
    consts = {i for i, n in enumerate(g.nodes) if n.op == "const"}

    def stage(i: int) -> str:
        return stages.get(g.nodes[i].binding or "", HOISTED)

    fc.add(model, "call", stage="call and stores")
    order = list(prologue_nodes(g, branches.outputs(g)))
    found = branches.find(g, order)
    in_arms = set().union(*(b.members() for b in found)) if found else set()
    _cost_nodes(fc, model, g, [i for i in order if i not in in_arms], consts, 1, 1, stage)
    for b in found:                 # an if/else: the longer arm's cycles, both arms' code
        arms = sorted((cycles_of(model, g, arm, consts), k, arm) for k, arm in enumerate((b.then, b.other)))
        where = stage(b.selects[0]) if b.selects else HOISTED
        for times, (_, _, arm) in zip((0, 1), arms):
            _cost_nodes(fc, model, g, arm, consts, times, 1, stage)
            fc.add(model, "store", times * len(b.selects), len(b.selects), stage=where)   # each select assigned in the arm
        fc.add(model, "branch", stage=where)
    for u_ in sorted(g.candidate_out):
        body = loop_body(g, u_)
        tables = [i for i in body if g.nodes[i].table]
        computed = [i for i in body if not g.nodes[i].table]
        compile_time = consts | ((loopvar | set(tables)) if unroll else set())
        n_iter = len(g.candidate_indices(u_))        # M, or the structured solver's window
        code = n_iter if unroll else 1
        _cost_nodes(fc, model, g, computed, compile_time, n_iter, code, "candidates")
        fc.add(model, "immediate" if unroll else "table_load", n_iter * len(tables), code * len(tables),
               stage="candidates")
        fc.add(model, "argmin", n_iter, code, stage="arg-min")
        if not unroll:
            fc.add(model, "loop_iteration", n_iter, 1, stage="candidates")
        order += body
    n_out = (len(contract.STEP_OUTPUTS) + len(g.state_update) + (1 if "protect" in g.prologue_out else 0)
             + (1 if "update_due" in g.prologue_out else 0))
    fc.add(model, "store", n_out, n_out, stage="call and stores")
    fc.add(model, "table_load", 2, 2, stage="call and stores")   # out->d, out->cmpa from the duty and CMPA tables
    fc.stack_words = _stack_words(model, _max_live(g, order))
    return fc


def straight_cost(model: CostModel, g: Graph, name: str, n_outputs: int) -> FunctionCost:
    """A loop-free function (the PINN, params_from_pinn): every node once."""
    fc = FunctionCost(name)
    consts = {i for i, n in enumerate(g.nodes) if n.op == "const"}
    fc.add(model, "call")
    nodes = [i for i, n in enumerate(g.nodes) if n.op not in LEAF_OPS]
    _cost_nodes(fc, model, g, nodes, consts, 1, 1)
    for args in {n.args for n in g.nodes if n.op == "dot"}:     # each dot's operands gathered into an array once
        fc.add(model, "store", len(args), len(args))
    fc.add(model, "store", n_outputs, n_outputs)
    fc.stack_words = _stack_words(model, _max_live(g, nodes))
    return fc


def _inventory_cost(model: CostModel, name: str, blocks) -> FunctionCost:
    """A function priced from its worst path as blocks of cost classes, each with its passes
    (the health monitor's C, which is a template, not IR: codegen.estimators.health): the cycles
    count every pass, the code words each block once."""
    fc = FunctionCost(name)
    for counts, passes in blocks:
        for cls, n in sorted(counts.items()):
            fc.add(model, cls, n * passes, code_times=n)
    return fc


def f_s_max(audit_result: dict, isr_cycles: float, margin: float = 1.0) -> float:
    """The highest sampling frequency whose period holds ``isr_cycles`` after the ADC's
    latency, with the ISR at most ``margin`` of what is left (0.8: a 20 % margin)."""
    return audit_result["clock_hz"] / (isr_cycles / margin + audit_result["adc_latency_cycles"])


def isr_features(comp) -> set[str]:
    """What the spec makes the firmware's ISR do (the 'when' of the ISR cost items)."""
    out = set()
    if emit.param_fields(comp.c_graph):
        out.add("params")
    if comp.pinn is not None:
        out.add("pinn")
    if comp.spec.ratings is not None:
        out.add("ratings")
    if comp.step_graph is not None:
        out.add("split")
    if comp.health is not None:
        out.add("health")
    if identifier_runs(comp):
        out.add("ident")
    if extra_conversions(comp.spec):
        out.add("summed")
    return out


def extra_conversions(spec) -> int:
    """The ADC conversions the ISR adds to their channel's (sensors.<ch>.pin as a list)."""
    sensors = spec.plant.sensors if spec.plant is not None else None
    return sum(len(x.extra_pins) for x in sensors.channels) if sensors is not None else 0


def isr_overhead(model: CostModel, features: set[str] | None = None,
                 counts: dict[str, int] | None = None) -> tuple[float, list[dict]]:
    """The ISR's cost around the step; items with a 'when' count only where ``features``
    (:func:`isr_features`) has it (``None``: every item); ``counts`` overrides an item's count
    (adc_sum: one per extra conversion)."""
    rows = []
    for k, v in model.isr.items():
        if features is not None and v.get("when") is not None and v["when"] not in features:
            continue
        count = int((counts or {}).get(k, v.get("count", 1)))
        rows.append({"item": k, "cycles": float(v["cycles"]) * count, "count": count, "basis": v.get("basis", ""),
                     "source": v.get("source", ""), "sequence": v.get("sequence", "")})
    return sum(r["cycles"] for r in rows), rows


def cycles_per_period(model: CostModel, spec) -> int:
    """The CPU cycles in one control period."""
    return math.floor(model.clock_hz * spec.T_s + 1e-9)


def sensed_adc_latency(model: CostModel, spec) -> float:
    """Sampling instant to the last end of conversion, in cycles: from each sensor's
    acquisition window (sensors.*.source_impedance) where the target models its ADC, at least
    the target's figure."""
    worst = targets.get(model.name).sensed_adc_latency(spec.plant.sensors if spec.plant is not None else None,
                                                       model.clock_hz)
    if worst is None:
        return model.adc_latency
    return max(model.adc_latency, math.ceil(worst * model.clock_hz - 1e-9))


def _data_words(comp) -> int:
    """Constants (one 32-bit literal each, distinct), d-only tables (loops), the duty and CMPA
    tables, and the state and params structs (the params struct as the C declares it: with
    a rate split it also holds what <spec>_update() hands over)."""
    g = comp.graph
    words = 2 * len({g.number_format.stored(n) for n in g.nodes if n.op == "const"})
    if not emit.unrolled(comp.spec, g):
        words += 2 * len(g.duty_set) * sum(1 for n in g.nodes if n.table)
    words += 3 * len(g.duty_set)
    words += 2 * len(comp.c_graph.state_update) + 2 * len(emit.param_fields(comp.c_graph))
    return words


def _network_data_words(g: Graph) -> int:
    """A network's constants and its dot kernels' weight tables (32-bit words each)."""
    return 2 * len({g.number_format.stored(n) for n in g.nodes if n.op == "const"}) \
        + 2 * sum(len(n.weights) for n in g.nodes if n.op == "dot")


def _pinn_data_words(comp) -> int:
    """CPU2's networks: the PINN and the windowed identifier."""
    return sum(_network_data_words(x.graph) for x in (comp.pinn, comp.identifier) if x is not None)


def _task_row(model: CostModel, fc, budget_cycles: float, rate_hz: float, core: str) -> dict:
    """A slow task's line of the audit: its cost against the cycles its rate leaves it."""
    return {"cycles": fc.cycles, "budget_cycles": budget_cycles, "rate_hz": rate_hz, "core": core,
            "code_words": fc.words, "stack_words": fc.stack_words, "breakdown": fc.breakdown(model)}


class _Tasks:
    """The audit's functions as they are added: each with its budget, rate and core, and the
    load it puts on that core."""

    def __init__(self, model: CostModel, period_cycles: int, f_pwm: float):
        self.model, self.period_cycles, self.f_pwm = model, period_cycles, f_pwm
        self.fns: dict[str, dict] = {}
        self.costs: list[FunctionCost] = []
        self.load: dict[str, float] = {}

    def add(self, parts: list[FunctionCost], every: int, core: str) -> None:
        """Functions that run once in ``every`` control periods on ``core``."""
        budget = every * self.period_cycles
        for fc in parts:
            self.fns[fc.name] = _task_row(self.model, fc, budget, self.f_pwm / every, core)
        self.costs += parts
        self.load[core] = self.load.get(core, 0.0) + sum(fc.cycles for fc in parts) / budget


def audit(comp, target: str | None = None) -> dict:
    """The audit of a compiled spec (codegen.pipeline.Compiled) on ``target`` (default: the
    spec's own, target.name). A target that computes in another number format (c28x_fpu and cla:
    float32) gets the spec compiled for it first."""
    model = load_target(target or comp.spec.target.name)
    if target is not None and target != comp.spec.target.name:
        other = replace(comp.spec, target=replace(comp.spec.target, name=target))
        if number_format(other) is not comp.graph.number_format:
            comp = compile_spec(other)
    spec, g = comp.spec, comp.c_graph
    period_cycles = cycles_per_period(model, spec)
    tasks = _Tasks(model, period_cycles, contract.pwm_frequency_hz(spec) / spec.pwm_periods)  # one ISR a control period
    step, over, over_rows, adc_latency = _isr(comp, model, tasks)
    _slow_tasks(comp, model, tasks)
    for v in tasks.fns.values():
        v["fits"] = bool(v["cycles"] <= v["budget_cycles"])
    # CPU1 holds the step; the PINN's code, constants and weight tables live with CPU2 (DESIGN §8)
    data_words = _data_words(comp)
    stack_words = step.stack_words + int(model.memory.get("stack_context_words", 0))
    memory = _memory(comp, model, tasks.costs, step.words, data_words + stack_words)
    fits = all(v["fits"] for v in tasks.fns.values()) and all(x <= 1.0 for x in tasks.load.values()) \
        and all(m["fits"] for m in memory.values())
    return {
        "target": model.name, "chip": model.chip, "clock_hz": model.clock_hz, "spec": spec.name,
        "period_cycles": period_cycles, "adc_latency_cycles": adc_latency,
        "isr_budget_cycles": period_cycles - adc_latency,
        "functions": tasks.fns, "isr_overhead": over_rows, "cpu_load_fraction": tasks.load,
        "code_words": step.words, "data_words": data_words, "stack_words": stack_words, "memory": memory,
        "unroll": emit.unrolled(spec, g), "M": len(g.duty_set), "solver": spec.controller.solver,
        "candidates_per_step": sum(len(g.candidate_indices(u_)) for u_ in g.candidate_out), "fits": bool(fits),
        "cost_model": {k: {"cycles": c.cycles, "words": c.words, "basis": c.basis, "source": c.source,
                           "sequence": c.sequence} for k, c in model.ops.items()},
        "sources": model.sources,
    }


def _isr(comp, model: CostModel, tasks: _Tasks):
    """CPU1's ISR and the step inside it, every control period, within the period less the
    ADC's sampling and conversion. Returns (the step's cost, the ISR's overhead, its rows,
    the ADC latency)."""
    spec, g = comp.spec, comp.c_graph
    name = spec.c_prefix
    step = step_cost(model, g, f"{name}_step", emit.unrolled(spec, g), comp.program.stages)
    over, over_rows = isr_overhead(model, isr_features(comp), {"adc_sum": extra_conversions(spec)})
    adc_latency = sensed_adc_latency(model, spec)
    isr_budget = tasks.period_cycles - adc_latency
    f_pwm = tasks.f_pwm
    core = model.placement.get("step", {}).get("core", "CPU1")     # the CLA's task, or CPU1's ISR
    tasks.fns[f"{name}_isr"] = {"cycles": step.cycles + over, "budget_cycles": isr_budget, "rate_hz": f_pwm,
                                "core": core, "overhead_cycles": over}
    tasks.fns[f"{name}_step"] = {"cycles": step.cycles, "budget_cycles": isr_budget - over, "rate_hz": f_pwm,
                                 "core": core, "code_words": step.words, "stack_words": step.stack_words,
                                 "breakdown": step.breakdown(model), "stages": step.stages()}
    tasks.costs.append(step)
    tasks.load[core] = (step.cycles + over) / tasks.period_cycles
    return step, over, over_rows, adc_latency


def _slow_tasks(comp, model: CostModel, tasks: _Tasks) -> None:
    """What runs beside the ISR, each at its own rate on its core (CPU2 on the F28379D): the
    rate split's update, the PINN, the windowed identifier and the capacitor health monitor."""
    spec, g = comp.spec, comp.c_graph
    name = spec.c_prefix
    if g.update is not None:          # the slow task, every N periods; its result is due by the next window end
        core = model.placement.get("update", {}).get("core", "CPU2")
        tasks.add([straight_cost(model, g.update, f"{name}_update", len(g.update.prologue_out))], spec.update_every, core)
    if comp.pinn is not None:
        parts = [straight_cost(model, comp.pinn.graph, f"{name}_pinn", contract.PINN_N_OUT)]
        if comp.pinn.conversion is not None:
            parts.append(straight_cost(model, comp.pinn.conversion, f"{name}_params_from_pinn",
                                       len(comp.pinn.conversion.prologue_out)))
        tasks.add(parts, spec.pinn.update_every, model.placement.get("pinn", {}).get("core", "CPU2"))
    if comp.identifier is not None:   # once per identifier window of on-first periods, on the PINN's core
        core = model.placement.get("pinn", {}).get("core", "CPU2")
        for fc, n in _identifier_parts(comp, model):
            tasks.add([fc], n, core)
    if comp.health is not None and "health" in model.placement:
        # the capacitor health monitor, CPU2's task on the periods the ISR hands it (docs/pinn.md):
        # one observed period in health.every, its solve once per window of those
        every, window = spec.health.every, spec.health.window_periods
        core = model.placement["health"].get("core", "CPU2")
        c_text = comp.files[f"{name}_health.c"]
        for fc, n in ((_inventory_cost(model, f"{name}_health_observe", health_codegen.observe_inventory()), every),
                      (_inventory_cost(model, f"{name}_health_estimate", health_codegen.estimate_inventory(c_text)),
                       every * window)):
            tasks.add([fc], n, core)


def _identifier_parts(comp, model: CostModel) -> list[tuple[FunctionCost, int]]:
    """The windowed identifier's functions, each with the control periods it runs once in."""
    spec, name = comp.spec, comp.spec.c_prefix
    read = spec.pinn.identifier.every            # it reads an on-first period one period in this many
    every = read * spec.pinn.identifier.window_periods
    fc = straight_cost(model, comp.identifier.graph, f"{name}_identifier", len(contract.IDENTIFIER_OUTPUTS))
    parts = [(fc, every)]
    if comp.identifier.features is not None and "ident_features" in model.placement:
        # its features (codegen/estimators/identifier_features.py, a template priced by its inventory, as the
        # health monitor): a read per on-first period it reads, so one in pinn.identifier.every at
        # worst, and the features once per window, before the network
        c_text = comp.files[f"{name}_ident_features.c"]
        parts += [(_inventory_cost(model, f"{name}_ident_observe", identifier_features.observe_inventory()), read),
                  (_inventory_cost(model, f"{name}_ident_features",
                                   identifier_features.features_inventory(c_text)), every)]
    if comp.identifier.take is not None:       # the gate and the hand-over of L, after the network
        parts.append((straight_cost(model, comp.identifier.take, f"{name}_ident_take", 1), every))
    return parts


def _memory(comp, model: CostModel, costs: list[FunctionCost], code_words: float, data_words: float) -> dict:
    """Each memory block the functions use, against its capacity (cost.yaml's memory)."""
    name, mem = comp.spec.c_prefix, model.memory

    def block(key: str, words: float) -> dict:
        return {"words": words, "capacity_words": mem.get(key, {}).get("words"), "block": mem.get(key, {}).get("block")}
    memory = {"code": block("code", code_words), "data": block("data", data_words)}
    if len(costs) > 1:
        cpu2 = costs[1:]          # the update (a rate split), the PINN, the identifier and the monitor share CPU2
        ident = {f"{name}_identifier", f"{name}_ident_observe", f"{name}_ident_features", f"{name}_ident_take"}
        pinn_code = sum(fc.words for fc in cpu2 if fc.name not in ident)
        pinn_data = _pinn_data_words(comp) + max(fc.stack_words for fc in cpu2)
        memory.update(pinn_code=block("pinn_code", pinn_code), pinn_data=block("pinn_data", pinn_data))
        if any(fc.name in ident for fc in cpu2):   # the identifier's code: a block of its own (c28x/cost.yaml)
            key = "ident_code" if "ident_code" in mem else "pinn_code"
            words = sum(fc.words for fc in cpu2 if fc.name in ident)
            memory[key] = block(key, words + (memory[key]["words"] if key in memory else 0))
    if "msg_to_task" in mem:                # the CLA: what crosses its message RAMs each way (cost.yaml)
        memory.update(_message_rams(comp, block))
    for m in memory.values():
        m["fits"] = m["capacity_words"] is None or m["words"] <= m["capacity_words"]
    return memory


def _message_rams(comp, block) -> dict:
    """CPU1 -> CLA: the params twice (filled on the side the task is not reading) and the index;
    CLA -> CPU1: the step's outputs, a heartbeat and an overrun count (32 bits each), and with a
    rate split the state snapshot the slow task reads. Every value 2 words."""
    g = comp.c_graph
    n_params = len(emit.param_fields(g))
    _, state, outs = emit.interface(g)
    snapshot = len(state) if g.update is not None else 0
    return {"msg_to_task": block("msg_to_task", 2 * 2 * n_params + 1),
            "msg_from_task": block("msg_from_task", 2 * (len(outs) + 2 + snapshot))}
