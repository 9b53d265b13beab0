"""The generated step under attack (issue 11): built with ``-fsanitize=undefined,address
-fno-sanitize-recover``, driven with bit patterns far outside the envelope and with sensor
faults, and compared with the bit-exact emulator.

Each vector is one call of ``<spec>_step`` from a given state:

* ``random_bits``: every input, state and parameter field uniform over its C type;
* ``wild_inputs`` / ``wild_state`` / ``wild_params``: one struct random, the others valid
  (a bad sample, a RAM upset, a torn parameter hand-over);
* ``sensor_faults``: valid state, and the measurements at the ADC rails, V_in = 0, i_L
  negative at the rail, v_C far above the envelope, a sudden jump against v_C_prev.

Chained runs then feed the step its own state for ``steps`` periods: a stuck v_C channel,
the loss and return of V_in, a jump of v_C, and random bits every period. ``init`` is driven
with arbitrary first samples. Every result must be bit-exact with the emulator and a valid
decision: u in {0, 1}, d in D, CMPA the table's entry for d, within TBPRD; or, with a
rating tripped, the switch held off (u = 0, d = 0, CMPA = 0).
"""
from __future__ import annotations

import shutil
import struct
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from codegen.check.verify import Vectors, emulate, leaf_formats, make_vectors
from codegen.core import contract, emulator
from codegen.emit import printer as emit
from codegen.emit.gcc import CFLAGS
from codegen.errors import PecgenError
from codegen.fxp import fixed as F
from codegen.fxp import qformat
from codegen.pipeline import Compiled

SANITIZE = ["-fsanitize=undefined,address", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g"]
CHUNK = 20_000                     # vectors per emulator run (memory: nodes x vectors x 8 bytes)
CATEGORIES = ("random_bits", "wild_inputs", "wild_state", "wild_params", "sensor_faults")
CHAINS = ("stuck_v_C", "v_in_loss_and_return", "v_C_jump", "random_bits_every_period")


@dataclass
class FuzzReport:
    vectors: int = 0
    by_category: dict[str, int] = field(default_factory=dict)
    sanitizer_reports: int = 0
    sanitizer_text: str = ""
    mismatch_vs_emulator: int = 0
    invalid_decisions: int = 0
    init_mismatch: int = 0

    @property
    def passed(self) -> bool:
        return self.sanitizer_reports == 0 and self.mismatch_vs_emulator == 0 and self.invalid_decisions == 0 \
            and self.init_mismatch == 0

    def as_dict(self) -> dict:
        return {"vectors": self.vectors, "by_category": self.by_category,
                "sanitizer_reports": self.sanitizer_reports, "mismatch_vs_emulator": self.mismatch_vs_emulator,
                "invalid_decisions": self.invalid_decisions, "init_mismatch": self.init_mismatch,
                "passed": self.passed}


class Driver:
    """The step and the fuzz driver compiled with the sanitizers; one process per batch."""

    def __init__(self, comp: Compiled, workdir: Path):
        if shutil.which("gcc") is None:
            raise PecgenError("gcc not found: install it (Debian: apt-get install gcc)")
        name = comp.spec.c_prefix
        for fname, text in comp.files.items():
            (workdir / fname).write_text(text)
        ctx = emit.context(comp.spec, comp.graph)
        (workdir / "fuzz_main.c").write_text(emit.template_env().get_template("fuzz_main.c.j2").render(**ctx))
        self.exe = workdir / f"{name}_fuzz"
        flags = [f for f in CFLAGS if f != "-O2"] + ["-O1", *SANITIZE]
        res = subprocess.run(["gcc", *flags, "-o", str(self.exe), str(workdir / f"{name}.c"),
                              str(workdir / "fuzz_main.c")], capture_output=True, text=True)
        if res.returncode != 0:
            raise PecgenError("the fuzz driver failed to compile:\n" + res.stderr)
        ins, state, outs = emit.interface(comp.graph)
        self.in_names = [f.name for f in ins]
        self.state_names = [f.name for f in state]
        self.out_names = [f.name for f in outs]
        self.param_names = [f.name for f in emit.param_fields(comp.graph)]
        self.n_par = max(1, len(self.param_names))

    def run(self, payload: bytes, width: int) -> tuple[np.ndarray, str, int]:
        res = subprocess.run([str(self.exe)], input=payload, capture_output=True,
                             env={"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"})
        got = np.frombuffer(res.stdout, dtype=np.int32)
        complete = got.size // width
        return got[:complete * width].reshape(complete, width).astype(np.int64), res.stderr.decode(errors="replace"), \
            res.returncode

    def _ints(self, vec: dict[str, np.ndarray], names: list[str], n: int) -> np.ndarray:
        if not names:
            return np.zeros((n, 1), dtype=np.int32)
        return np.stack([vec[k] for k in names], axis=1).astype(np.int32)

    def single(self, vec: dict[str, np.ndarray]):
        n = len(vec[self.in_names[0]])
        rows = np.hstack([self._ints(vec, self.in_names, n), self._ints(vec, self.state_names, n),
                          self._ints(vec, self.param_names, n)])
        payload = b"S" + struct.pack("<i", n) + rows.astype("<i4").tobytes()
        return self.run(payload, len(self.out_names) + len(self.state_names))

    def chained(self, state: dict[str, np.ndarray], params: dict[str, np.ndarray], inputs: list[dict[str, np.ndarray]]):
        n = len(state[self.state_names[0]])
        head = np.hstack([self._ints(state, self.state_names, n), self._ints(params, self.param_names, n)])
        body = b"".join(self._ints(x, self.in_names, n).astype("<i4").tobytes() for x in inputs)
        payload = b"C" + struct.pack("<ii", n, len(inputs)) + head.astype("<i4").tobytes() + body
        return self.run(payload, len(self.out_names) + len(self.state_names))

    def init(self, v_C_now: np.ndarray):
        payload = b"I" + struct.pack("<i", len(v_C_now)) + v_C_now.astype("<i4").tobytes()
        return self.run(payload, len(self.state_names))


def _random_bits(names, n, rng) -> dict[str, np.ndarray]:
    out = {}
    for k in names:
        lo, hi = qformat.Q.value_range(contract.kind_of(k))
        out[k] = rng.integers(lo, hi, n, endpoint=True, dtype=np.int64)
    return out


def _si_to_int(comp: Compiled, name: str, v) -> np.ndarray:
    q = leaf_formats(comp)[name]
    return np.clip(np.round(np.asarray(v, dtype=float) * 2.0 ** q), F.INT32_MIN, F.INT32_MAX).astype(np.int64)


def fault_inputs(comp: Compiled, n: int, rng) -> dict[str, np.ndarray]:
    """Measurements a faulty front end delivers: ADC rails, V_in = 0, i_L negative at the
    rail, v_C far above the envelope."""
    adc, env = comp.spec.plant.adc, comp.spec.envelope
    choices = {
        "i_L": [adc.i_L_range[0], adc.i_L_range[1], 0.0, env.i_L[1] * 2],
        "v_C": [adc.v_C_range[0], adc.v_C_range[1], env.v_C[1] * 1.5, 0.0],
        "v_in": [0.0, adc.v_in_range[1], adc.v_in_range[0], env.V_in[1] * 2],
    }
    return {k: _si_to_int(comp, k, rng.choice(np.array(v), n)) for k, v in choices.items()}


def vectors(comp: Compiled, n: int, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """n fuzz vectors (ints as the C reads them) and each one's category index."""
    rng = np.random.default_rng(seed)
    valid = make_vectors(comp, n, seed + 1).ints
    ins, state, _ = emit.interface(comp.graph)
    ins, state, params = [f.name for f in ins], [f.name for f in state], [f.name for f in emit.param_fields(comp.graph)]
    cat = rng.integers(0, len(CATEGORIES), n)
    out = {k: v.copy() for k, v in valid.items() if k in ins + state + params}
    wild = _random_bits(ins + state + params, n, rng)
    groups = {"random_bits": ins + state + params, "wild_inputs": ins, "wild_state": state, "wild_params": params}
    for c, name in enumerate(CATEGORIES):
        rows = cat == c
        for k in groups.get(name, ()):
            out[k][rows] = wild[k][rows]
    rows = cat == CATEGORIES.index("sensor_faults")
    faults = fault_inputs(comp, n, rng)
    jump = rng.random(n) < 0.5           # a sudden jump: v_C_prev at the other end of the envelope
    for k in ins:
        out[k][rows] = faults[k][rows]
    lo, hi = (_si_to_int(comp, "v_C_prev", v) for v in comp.spec.envelope.v_C)
    out["v_C_prev"][rows & jump] = np.where(out["v_C"][rows & jump] > (lo + hi) // 2, lo, hi)
    return out, cat


def _valid_decision(comp: Compiled, got: dict[str, np.ndarray]) -> np.ndarray:
    M = len(comp.graph.duty_set)
    d_tab = np.array(emulator.duty_table(comp.graph))
    cmpa = np.array(contract.cmpa_table(comp.spec, comp.graph.duty_set))
    k = got["d_index"]
    ok = np.isin(got["u"], (0, 1)) & (k >= 0) & (k < M)
    kc = np.clip(k, 0, M - 1)
    ok &= (got["d"] == d_tab[kc]) & (got["cmpa"] == cmpa[kc]) & (got["cmpa"] <= contract.tbprd(comp.spec))
    if "protect" not in got:
        return ok
    held = np.ones(len(k), dtype=bool)      # or the switch held off by a tripped rating
    for f, v in contract.HELD_OFF.items():
        held &= got[f] == int(v)
    return np.where(got["protect"] != 0, held & (got["protect"] <= sum(contract.PROTECT_BITS.values())), ok)


def _compare(comp: Compiled, drv: Driver, rows: np.ndarray, vec: dict[str, np.ndarray], rep: FuzzReport) -> dict:
    """C rows vs the emulator on the same vectors; returns the emulator's next state."""
    got = {k: rows[:, i] for i, k in enumerate(drv.out_names)}
    got.update({f"next_{k}": rows[:, len(drv.out_names) + i] for i, k in enumerate(drv.state_names)})
    n = rows.shape[0]
    want, _, _ = emulate(comp, Vectors({k: v[:n] for k, v in vec.items()}, {}))
    bad = np.zeros(n, dtype=bool)
    for k in got:
        bad |= got[k] != want[k]
    rep.mismatch_vs_emulator += int(bad.sum())
    rep.invalid_decisions += int((~_valid_decision(comp, got)).sum())
    return {k: want[f"next_{k}"] for k in drv.state_names}


def _sanitizer(rep: FuzzReport, stderr: str, rc: int, expected: int, got: int) -> None:
    if rc != 0 or "runtime error" in stderr or "AddressSanitizer" in stderr or got != expected:
        rep.sanitizer_reports += 1
        rep.sanitizer_text = rep.sanitizer_text or (stderr.strip()[:4000] or f"driver exit {rc}, {got}/{expected} records")


def chain_inputs(comp: Compiled, name: str, n: int, steps: int, rng) -> list[dict[str, np.ndarray]]:
    """Per-period measurements of a chained fault run."""
    conv = comp.spec.converter
    out = []
    stuck = rng.uniform(0, comp.spec.plant.adc.v_C_range[1], n)
    for t in range(steps):
        i_L = rng.uniform(-1, comp.spec.envelope.i_L[1], n)
        v_C = conv.V_o_ref + rng.normal(0, 0.2, n)
        v_in = np.full(n, conv.V_in)
        if name == "stuck_v_C":
            v_C = stuck
        elif name == "v_in_loss_and_return" and steps // 3 <= t < 2 * steps // 3:
            v_in = np.zeros(n)
        elif name == "v_C_jump" and t >= steps // 2:
            v_C = np.where(stuck > conv.V_o_ref, comp.spec.plant.adc.v_C_range[1], 0.0)
        x = {"i_L": _si_to_int(comp, "i_L", i_L), "v_C": _si_to_int(comp, "v_C", v_C), "v_in": _si_to_int(comp, "v_in", v_in)}
        if name == "random_bits_every_period":
            x = _random_bits(list(x), n, rng)
        out.append(x)
    return out


def run(comp: Compiled, n: int = 1_000_000, seed: int = 0, chains: int = 200, steps: int = 100,
        progress=None) -> FuzzReport:
    """Fuzz the step: ``n`` single-step vectors, ``chains`` chained runs of ``steps`` periods
    per chained scenario, and ``n // 10`` init calls. ``progress(done, total)`` if given."""
    if comp.step_graph is not None:
        raise PecgenError("the fuzz drives the single-rate step; fix: fuzz the spec with rates.update_every: 1 "
                          "(its update and step are the same operations, tested bit-exact by verify)")
    if comp.c_graph.number_format is not qformat.Q:
        raise PecgenError(f"the fuzz drives the Q-format step (its records are IQ integers); target "
                          f"{comp.spec.target.name} computes in float32; fix: fuzz the spec on target c28x (the same "
                          "controller); the float32 C's sanitizer check is tests/test_float32.py (UBSan, float traps)")
    rep = FuzzReport()
    total = n + len(CHAINS) * chains * steps
    with tempfile.TemporaryDirectory(prefix="pecgen-fuzz-") as tmp:
        drv = Driver(comp, Path(tmp))
        done = 0
        for start in range(0, n, CHUNK):
            m = min(CHUNK, n - start)
            vec, cat = vectors(comp, m, seed + start)
            rows, err, rc = drv.single(vec)
            _sanitizer(rep, err, rc, m, rows.shape[0])
            _compare(comp, drv, rows, vec, rep)
            for c, name in enumerate(CATEGORIES):
                rep.by_category[name] = rep.by_category.get(name, 0) + int((cat == c).sum())
            done += m
            if progress:
                progress(done, total)
        rng = np.random.default_rng(seed + 7)
        base = make_vectors(comp, chains, seed + 3).ints
        init = contract.initial_state(comp.spec, comp.spec.converter.V_o_ref)
        for name in CHAINS:
            state = {k: _si_to_int(comp, k, np.full(chains, init[k])) for k in drv.state_names}
            params = {k: base[k] for k in drv.param_names}
            if name == "random_bits_every_period":
                params = _random_bits(drv.param_names, chains, rng)
            seq = chain_inputs(comp, name, chains, steps, rng)
            rows, err, rc = drv.chained(state, params, seq)
            _sanitizer(rep, err, rc, chains * steps, rows.shape[0])
            for t in range(rows.shape[0] // chains):
                vec = {**seq[t], **state, **params}
                state = _compare(comp, drv, rows[t * chains:(t + 1) * chains], vec, rep)
            rep.by_category[f"chained_{name}"] = chains * steps
            done += chains * steps
            if progress:
                progress(done, total)
        v = _random_bits(["v_C_prev"], max(1, n // 10), rng)["v_C_prev"]
        rows, err, rc = drv.init(v)
        _sanitizer(rep, err, rc, len(v), rows.shape[0])
        want = init_state_ints(comp, v)
        rep.init_mismatch = int(sum(np.count_nonzero(rows[:, i] != want[k]) for i, k in enumerate(drv.state_names)))
        rep.by_category["init"] = len(v)
    rep.vectors = total + len(v)
    return rep


def init_state_ints(comp: Compiled, v_C_now: np.ndarray) -> dict[str, np.ndarray]:
    """What ``<spec>_init(s, v_C_now)`` must leave in the state (ints), from the contract:
    ``v_C_now`` in the v_C input's IQ format, saturated to the envelope there, then in each
    field's."""
    ins, state, _ = emit.interface(comp.graph)
    q = {f.name: f.q for f in state}
    q_in = next(f.q for f in ins if f.name == "v_C")
    init = contract.initial_state(comp.spec, 0.0)
    out = {}
    for f in state:
        if f.name in contract.V_C_NOW_STATE:
            lo, hi = (F.quantise(x, q_in) for x in comp.spec.envelope.v_C)
            out[f.name] = F.align(np.clip(np.asarray(v_C_now, dtype=np.int64), lo, hi), q_in, f.q)
        else:
            out[f.name] = np.full(len(v_C_now), int(init[f.name]) if q[f.name] is None else F.quantise(init[f.name], q[f.name]))
    return out
