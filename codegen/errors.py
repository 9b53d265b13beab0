"""Errors that reach the user as one line: what is wrong, where, and how to fix it."""
from __future__ import annotations


class PecgenError(Exception):
    """Base class: the CLI prints ``str(err)`` on one line and exits non-zero."""


class SpecError(PecgenError):
    """A spec field is missing, mistyped or out of range."""

    def __init__(self, field: str, problem: str, fix: str):
        self.field, self.problem, self.fix = field, problem, fix
        super().__init__(f"{field}: {problem}; fix: {fix}")


class RangeError(PecgenError):
    """Range analysis could not prove an operation safe (e.g. a denominator that may be zero).
    ``node`` names the node; ``excess_bits``, where its value is too large for any Q format,
    says by how many bits (codegen.pipeline scales the cost's weights by that much)."""

    def __init__(self, message: str, node: str | None = None, excess_bits: int | None = None):
        self.node, self.excess_bits = node, excess_bits
        super().__init__(message)
