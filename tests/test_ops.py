"""The operation table, one entry at a time, in CasADi's check_codegen habit: for every
operation, a one-node graph is analysed, printed to C, compiled with -Werror, loaded and
compared with the emulator bit for bit; the emulator is compared with the real-valued
``fold`` within the running and the static error bounds; the CasADi lowering with ``fold``.
Adding an operation to codegen/core/ops.py without a case here fails test_every_operation_has_a_case."""
import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from codegen.core import ops
from codegen.core.emulator import run_straight
from codegen.core.ir import Graph, Node, hoist
from codegen.emit import printer as emit
from codegen.emit.gcc import CFLAGS
from codegen.fxp import qformat
from codegen.fxp.ranges import analyse

WIDE = (-3.0, 5.0)
# op -> (operand intervals, extra node fields, constant operand value or None)
CASES = {
    "add": ((WIDE, (-40.0, 7.0)), {}, None),
    "sub": ((WIDE, (-40.0, 7.0)), {}, None),
    "neg": ((WIDE,), {}, None),
    "mul": ((WIDE, (-40.0, 7.0)), {}, None),
    "div": ((WIDE, (0.5, 40.0)), {}, None),
    "ratio01": (((0.0, 5.0), (0.5, 3.0)), {}, None),
    "min": ((WIDE, (-40.0, 7.0)), {}, None),
    "max": ((WIDE, (-40.0, 7.0)), {}, None),
    "sat": ((WIDE,), {"lo": -1.0, "hi": 2.0}, None),
    "guard": ((WIDE,), {"lo": -3.5, "hi": 5.5}, None),
    "ge": ((WIDE, (-1.0, 2.0)), {}, None),
    "dot": ((WIDE, (-40.0, 7.0), (0.0, 1.0)), {"weights": (0.7, -1.3, 2.1)}, None),
    "select": (((0.0, 1.0), WIDE, (-40.0, 7.0)), {}, None),
    "tanh": (((-10.0, 10.0),), {}, None),
}
# extra cases: a constant operand (an IQ literal; 4 = 2^2 is strength-reduced to a shift)
CONST_CASES = {"mul_by_0.3": ("mul", 0.3), "mul_by_4": ("mul", 4.0), "add_0.3": ("add", 0.3)}


def _graph(op: str, intervals, extra, const=None) -> Graph:
    names = ["x", "y", "z"][:len(intervals)]
    nodes = [Node("input", name=n) for n in names]
    args = list(range(len(names)))
    if const is not None:
        nodes.append(Node("const", value=const))
        args.append(len(nodes) - 1)
    nodes.append(Node(op, tuple(args), name="r", **extra))
    g = Graph(tuple(nodes), {"r": len(nodes) - 1}, {}, (), {}, dict(zip(names, intervals)))
    return analyse(hoist(g))


def _c_function(g: Graph, tmp_path, tag: str):
    """The graph as `int32_t f(int32_t x, int32_t y)`, compiled with the project's flags."""
    pr = emit.CPrinter(g, inputs={"x": "x", "y": "y", "z": "z"})
    body = pr.block([i for i, n in enumerate(g.nodes) if n.op not in ops.LEAF_OPS])
    sig = "int32_t f(int32_t x, int32_t y, int32_t z)"
    src = "\n".join(["#include \"pecgen_iq.h\"", "#include \"pecgen_tanh.h\"",
                     f"{sig};", sig, "{",
                     "    (void)x;", "    (void)y;", "    (void)z;"] + [f"    {ln}" for ln in body]
                    + [f"    return {pr.ref(g.prologue_out['r'])};", "}", ""])
    (tmp_path / "pecgen_iq.h").write_text(emit.render_runtime(emit.used_helpers([src])))
    (tmp_path / "pecgen_tanh.h").write_text(emit.render_tanh())
    (tmp_path / f"{tag}.c").write_text(src)
    so = tmp_path / f"lib{tag}.so"
    res = subprocess.run(["gcc", *CFLAGS, "-shared", "-fPIC", "-o", str(so), str(tmp_path / f"{tag}.c")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr + src
    lib = ctypes.CDLL(str(so))
    lib.f.argtypes = [ctypes.c_int32, ctypes.c_int32, ctypes.c_int32]
    lib.f.restype = ctypes.c_int32
    return lib


def _check(g: Graph, tmp_path, tag: str, n: int = 3000):
    rng = np.random.default_rng(7)
    leaves = {}
    for node in g.nodes:
        if node.op == "input":
            lo, hi = node.interval
            leaves[node.name] = np.round(rng.uniform(lo, hi, n) * 2.0 ** node.q).astype(np.int64)
    if g.nodes[g.prologue_out["r"]].op == "select":      # its condition is a flag: 0 or 1
        x = next(nd for nd in g.nodes if nd.name == "x")
        leaves["x"] = rng.integers(0, 2, n).astype(np.int64) << x.q
    vals, errs = run_straight(g, leaves)
    r = g.prologue_out["r"]
    root = g.nodes[r]
    # C == emulator, bit for bit
    lib = _c_function(g, tmp_path, tag)
    xs = leaves.get("x", np.zeros(n, dtype=np.int64))
    ys = leaves.get("y", np.zeros(n, dtype=np.int64))
    zs = leaves.get("z", np.zeros(n, dtype=np.int64))
    got = np.array([lib.f(int(a), int(b), int(c)) for a, b, c in zip(xs, ys, zs)])
    assert np.array_equal(got, vals[r]), tag
    # emulator vs the real-valued fold: within the running bound, which is within the static one
    real = {node.name: leaves[node.name] * 2.0 ** -node.q for node in g.nodes if node.op == "input"}
    args = [real["x"]] + [real[k] for k in ("y", "z") if k in real]
    if any(node.op == "const" for node in g.nodes):
        args.append(np.full(n, next(node.value for node in g.nodes if node.op == "const")))
    want = np.array([ops.op(root.op).fold(root, list(a)) for a in zip(*args)])
    fixed = vals[r] * 2.0 ** -root.q
    assert np.all(np.abs(fixed - want) <= errs[r] + 1e-12), tag
    assert np.all(errs[r] <= root.err + 1e-12), tag
    # CasADi lowering == fold
    sym = [ca.SX.sym(f"a{k}") for k in range(len(args))]
    fn = ca.Function("f", sym, [ops.op(root.op).casadi(root, sym)])
    cas = np.array([float(fn(*a)) for a in zip(*args)])
    assert np.allclose(cas, want, rtol=1e-12, atol=1e-12), tag


def test_every_operation_has_a_case():
    assert set(CASES) == set(ops.COMPUTED_OPS)
    for name, o in ops.OPS.items():
        lo = qformat.lowering(name)          # every operation is lowered to the Q format
        assert o.name == name and callable(lo.c) and callable(o.casadi) and callable(lo.cost_class)


@pytest.mark.parametrize("op", sorted(CASES))
def test_operation_c_emulator_float_and_casadi_agree(op, tmp_path):
    intervals, extra, const = CASES[op]
    _check(_graph(op, intervals, extra, const), tmp_path, op)


@pytest.mark.parametrize("tag", sorted(CONST_CASES))
def test_operation_with_a_constant_operand(tag, tmp_path):
    op, value = CONST_CASES[tag]
    g = _graph(op, (WIDE,), {}, value)
    _check(g, tmp_path, tag.replace(".", "_"))
    if value == 4.0:          # a power of two: a shift, no multiply
        assert "pow2" in qformat.plan(g.nodes[-1], [g.nodes[a] for a in g.nodes[-1].args])


def test_a_comparison_of_exact_operands_is_exact(tmp_path):
    """ge of an exact input with a power-of-two constant: the integers compare as the reals do,
    so its proven bound is 0 (ranges: _align_loss), and the check above holds it to that; with
    0.3, which no IQ format holds exactly, the flag may flip near the threshold (bound 1)."""
    exact = _graph("ge", (WIDE,), {}, 0.03125)
    assert exact.nodes[-1].err == 0.0
    _check(exact, tmp_path, "ge_exact")
    assert _graph("ge", (WIDE,), {}, 0.3).nodes[-1].err == 1.0


def test_a_wrong_rule_would_be_caught(tmp_path, monkeypatch):
    """The check above is not vacuous: an add whose C adds one LSB too many fails it."""
    add = qformat.LOWERING["add"]
    monkeypatch.setitem(qformat.LOWERING, "add",
                        qformat.QLowering(**{**add.__dict__, "c": lambda pr, i, n, p: add.c(pr, i, n, p) + " + 1"}))
    intervals, extra, const = CASES["add"]
    with pytest.raises(AssertionError):
        _check(_graph("add", intervals, extra, const), tmp_path, "bad_add")
