"""The seam between what the compiler computes and the number format it computes it in.

The operation table (:mod:`codegen.core.ops`) says what each operation means; a number
format says how a target computes it: the C type of each kind of signal, how a constant is
written, and for every operation a lowering (its range rule, integer or float plan, bit-exact
evaluation, error bound, C expression and cost class). There are two: Q-format fixed point
with IQmath semantics, :data:`codegen.fxp.qformat.Q`, and IEEE float32 as the F28379D's
CLA and FPU32 compute it, :mod:`codegen.f32.float32` (docs/float32.md).

The interfaces (:mod:`codegen.core.contract`) give each struct field a kind, not a C type;
the printer asks the graph's format (``Graph.number_format``, stamped by range analysis) for
the type of each kind and for its literals.
"""
from __future__ import annotations

from abc import ABC, abstractmethod

VALUE = "value"          # a real quantity (a current, a voltage, a cost): the format's number type
FLAG = "flag"            # 0/1 or a small count (u, update_due, protect): a 16-bit integer
INDEX = "index"          # an index into the duty set: a 16-bit integer
REGISTER = "register"    # a peripheral register's value (CMPA): an unsigned 16-bit integer
KINDS = (VALUE, FLAG, INDEX, REGISTER)


class NumberFormat(ABC):
    """What a number format provides the compiler."""
    name: str

    @abstractmethod
    def c_type(self, kind: str) -> str:
        """The C type of a field of this kind."""

    @abstractmethod
    def value_range(self, kind: str) -> tuple[int, int]:
        """What a field of this kind can hold in RAM (corrupted RAM or a bad sample included)."""

    @abstractmethod
    def c_literal(self, value) -> str:
        """A constant, as the C writes it."""

    @abstractmethod
    def c_max(self, kind: str) -> str:
        """The largest value of a field of this kind, as the C writes it (the arg-min's start)."""

    @abstractmethod
    def lowering(self, op_name: str):
        """The operation's lowering in this format (raises ValueError where there is none)."""

    @abstractmethod
    def plan(self, n, args) -> dict:
        """The recipe node ``n`` computes by, shared by the C printer and the emulator."""

    @abstractmethod
    def evaluate(self, n, args, vals):
        """Node ``n`` on operand values ``vals``, bit for bit as the C computes it."""

    @abstractmethod
    def running_error(self, n, args, vals, errs, v):
        """Per-vector bound on |computed - real| of node ``n`` whose result is ``v``."""

    @abstractmethod
    def cost_class(self, n, args) -> str:
        """The name of the instruction sequence node ``n`` is, as a target's cost model prices it."""

    @abstractmethod
    def node_costs(self, n, args, compile_time: list[bool]) -> list[tuple[str, int | None]]:
        """The cost classes node ``n`` executes, each with its parameter; ``compile_time``: per
        operand, whether it is known when the C is compiled."""

    @abstractmethod
    def alias_of(self, n, args) -> int | None:
        """The operand node ``n`` merely renames (no instruction), or None."""

    # --- how the C says it -------------------------------------------------------------
    title = ""                            # the header's first line: "fixed point, TI C2000 / C28x"
    value_doc: tuple[str, str, str] = ("", "", "")   # the headers' sentences on what a value is
    runtime_header = ""                   # the helpers' header the step includes
    preamble: tuple[str, ...] = ()        # statements at the top of the step (float: the rounding mode)
    vectors_doc = ""                      # what the self-test vectors hold ({name}: the spec's C prefix)
    relative_resolution = False           # a float: its resolution is relative (the model forms changes, not ends)
    hosts_estimators = False              # the estimators (Q format, CPU2) can hand their results to the step

    @abstractmethod
    def c_expr(self, pr, i: int, n, args) -> str:
        """Node ``n`` (index ``i``) as a C expression, printed by ``pr`` (codegen.emit.printer)."""

    @abstractmethod
    def c_clamp(self, expr: str, lo: str, hi: str) -> str:
        """``expr`` clamped to the literals [lo, hi], as C."""

    # --- stored values: what RAM and the C hold, and the real number each one is ---------
    dtype = None                          # the numpy type the emulator holds values in
    largest = None                        # the largest stored VALUE (the arg-min's start)

    @abstractmethod
    def quantise(self, value: float, q):
        """The stored value of the real ``value`` in a node of format ``q`` (None: no per-node format)."""

    @abstractmethod
    def store(self, values, q):
        """Real values (an array) -> what a field of format ``q`` holds (rounded, saturated)."""

    @abstractmethod
    def stored(self, n):
        """A constant node's stored value."""

    @abstractmethod
    def real(self, v, q):
        """Stored values -> the real numbers they hold (float64)."""

    @abstractmethod
    def align(self, v, qf, qt):
        """Stored values of format ``qf`` as the C moves them into format ``qt``."""

    @abstractmethod
    def align_c(self, expr: str, qf, qt) -> str:
        """That move, as C."""

    @abstractmethod
    def align_loss(self, qf, qt) -> float:
        """The most that move loses (real units)."""

    @abstractmethod
    def index(self, v, q):
        """An index held as a value (the structured solver's j_lo) -> int64, as the C casts it."""

    @abstractmethod
    def note(self, q) -> str:
        """How a comment names format ``q`` ("IQ24", "f32")."""
