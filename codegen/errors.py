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
    """Range analysis could not prove an operation safe (e.g. a denominator that may be zero)."""
