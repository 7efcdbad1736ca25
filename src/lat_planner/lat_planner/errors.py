"""Errors of the planner package: one base class, one subclass per case."""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error the planner package raises."""


class ParameterError(PlannerError, ValueError):
    """A cost function parameter or bound is out of its valid range."""


class QPSolveError(PlannerError):
    """The QP solver did not report an optimal solution for a planning step."""

    def __init__(self, status: str, step: int | None = None, detail: str = "") -> None:
        self.status = status
        self.step = step
        where = f"planning step {step}" if step is not None else "planning step"
        message = f"QP of {where} not solved: solver status {status!r}"
        if detail:
            message += f" ({detail})"
        super().__init__(message)
