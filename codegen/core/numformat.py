"""The seam between what the compiler computes and the number format it computes it in.

The operation table (:mod:`codegen.core.ops`) says what each operation means; a number
format says how a target computes it: the C type of each kind of signal, how a constant is
written, and for every operation a lowering (its range rule, integer or float plan, bit-exact
evaluation, error bound, C expression and cost class). Today's one format is Q-format fixed
point with IQmath semantics, :data:`codegen.fxp.qformat.Q`. docs/architecture.md says what a
new one (IEEE float32, issue 38) provides.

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
    def alias_of(self, n, args) -> int | None:
        """The operand node ``n`` merely renames (no instruction), or None."""
