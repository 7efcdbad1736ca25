"""The planner's QP solvers by name: the one registry of the ``qp_solver`` choice.

Each entry makes a :class:`StepPlanner`, which plans one step of eq. 3 behind one
``plan(problem, cfp, step)`` interface. The planner node, the closed-loop simulation
and the report look solvers up here; the tests loop over :data:`SOLVERS`, so a solver
added here is held equal to OSQP (to 1e-9) with nothing else to change:

- ``osqp``: the paper's solver (OSQP on the condensed QP, its active set polished to
  the exact KKT point); the default and the offline reference evaluator's.
- ``riccati``: the plan by its structure (Riccati recursion with an exact active set,
  :mod:`lat_planner.structured_qp`, numba), tens of times faster.
- ``active_set``: the exact active-set step on the condensed QP, OSQP only as a
  fallback (:mod:`lat_planner.active_set_solver`); kept because parameter files name it.

To add a solver: write its ``plan`` (returning :class:`~lat_planner.mpc.Plan`, raising
:class:`~lat_planner.errors.QPSolveError` unless solved), add an entry here, and the
equality tests (``test_solvers.py``) cover it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lat_planner.active_set_solver import ActiveSetSolver
from lat_planner.errors import ParameterError
from lat_planner.mpc import Plan, plan_step, plan_step_structured
from lat_planner.qp import PlanningProblem
from lat_planner.qp_solver import OsqpSolver, QPSolver
from lat_planner.weights import CostFunctionParameters, PlannerWeights


class StepPlanner(Protocol):
    """One planning step of eq. 3 by some solver."""

    def plan(self, problem: PlanningProblem, cfp: PlannerWeights, step: int | None = None) -> Plan:
        """The plan of one step; :class:`QPSolveError` unless it is solved."""
        ...

    def warm_up(self) -> None:
        """Do once what the first plan would otherwise pay for (numba compilation)."""
        ...


class CondensedQPPlanner:
    """Eq. 3 condensed to the N inputs and solved by a :class:`QPSolver`."""

    def __init__(self, solver: QPSolver) -> None:
        self.solver = solver

    def plan(self, problem: PlanningProblem, cfp: PlannerWeights, step: int | None = None) -> Plan:
        return plan_step(problem, cfp, self.solver, step)

    def warm_up(self) -> None:
        """Nothing is compiled."""


class RiccatiPlanner:
    """Eq. 3 by its structure (:func:`lat_planner.mpc.plan_step_structured`)."""

    def plan(self, problem: PlanningProblem, cfp: PlannerWeights, step: int | None = None) -> Plan:
        return plan_step_structured(problem, cfp, step)

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the unbounded and the bounded kernels by
        planning two small steps, so that the first real cycle is on time."""
        cfp = CostFunctionParameters(1.0, 1.0, 1.0, 1.0, 1.0)
        for bound in (np.inf, 1e-3):
            problem = PlanningProblem(
                speeds_mps=np.full(3, 10.0),
                reference=np.zeros((4, 3)),
                initial_state=np.array([0.5, 0.01, 1e-3, 0.0]),
                sample_time_s=0.1,
                u_min=-bound,
                u_max=bound,
            )
            self.plan(problem, cfp)


@dataclass(frozen=True)
class SolverEntry:
    """A ``qp_solver`` choice: its name, a one-line description and its factory."""

    name: str
    description: str
    make: Callable[[], StepPlanner]


def _entries(*entries: SolverEntry) -> dict[str, SolverEntry]:
    return {entry.name: entry for entry in entries}


SOLVERS: dict[str, SolverEntry] = _entries(
    SolverEntry(
        "osqp",
        "OSQP with an exact active-set polish (the paper's solver, the offline "
        "reference evaluator's; default)",
        lambda: CondensedQPPlanner(OsqpSolver()),
    ),
    SolverEntry(
        "riccati",
        "Riccati recursion with an exact active set (numba; the same plans to 1e-9, "
        "tens of times faster)",
        RiccatiPlanner,
    ),
    SolverEntry(
        "active_set",
        "exact active-set step on the condensed QP, OSQP as fallback",
        lambda: CondensedQPPlanner(ActiveSetSolver()),
    ),
)
SOLVER_NAMES: tuple[str, ...] = tuple(SOLVERS)
DEFAULT_SOLVER = "osqp"


def make_step_planner(name: str) -> StepPlanner:
    """The step planner of ``qp_solver: name``; :class:`ParameterError` naming the
    choices for an unknown name."""
    entry = SOLVERS.get(name)
    if entry is None:
        raise ParameterError(f"qp_solver must be one of {', '.join(SOLVER_NAMES)}, got {name!r}")
    return entry.make()
