"""One planning step of the lateral MPC (paper eq. 3): condense, solve, check.

:func:`plan_step` solves the condensed QP with a :class:`~lat_planner.qp_solver.QPSolver`
(OSQP by default, the paper's solver); :func:`plan_step_structured` solves the same
problem by its structure (:mod:`lat_planner.structured_qp`).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_planner.errors import QPSolveError
from lat_planner.qp import PlanningProblem, condense, planned_states, predict_states
from lat_planner.qp_solver import SOLVED, OsqpSolver, QPSolver
from lat_planner.structured_qp import rollout_states, solve_plan
from lat_planner.weights import PlannerWeights, SpeedScheduledCFP


class Plan(NamedTuple):
    """Planned inputs u_hat*_{k..k+N-1} and states x_hat_{k..k+N} of one step."""

    inputs: NDArray[np.float64]  # (N,) kappa_ddot, 1/(m s^2)
    states: NDArray[np.float64]  # (N+1, 4)
    status: str
    iterations: int
    solve_time_s: float


def plan_step(
    problem: PlanningProblem,
    cfp: PlannerWeights,
    solver: QPSolver | None = None,
    step: int | None = None,
) -> Plan:
    """Solve eq. 3 for one step; raise :class:`QPSolveError` unless it is solved.

    ``step`` only names the planning step in the error message.
    """
    if not problem.u_min < problem.u_max:
        raise QPSolveError(
            "invalid bounds", step, f"u_min={problem.u_min!r} must be < u_max={problem.u_max!r}"
        )
    prediction = predict_states(problem)  # for the QP and the planned states
    solution = (solver or OsqpSolver()).solve(condense(problem, cfp, prediction))
    if solution.status != SOLVED:
        raise QPSolveError(solution.status, step)
    # The solver's box may be met only to its tolerance; clip so the plan
    # never leaves the bounds it was asked to respect.
    inputs = np.clip(solution.inputs, problem.u_min, problem.u_max)
    return Plan(
        inputs,
        planned_states(problem, inputs, prediction),
        solution.status,
        solution.iterations,
        solution.solve_time_s,
    )


def plan_step_structured(
    problem: PlanningProblem, cfp: PlannerWeights, step: int | None = None
) -> Plan:
    """Eq. 3 for one step by :mod:`lat_planner.structured_qp` (Riccati recursion with an
    exact active set): the same plan as :func:`plan_step` with OSQP (tests hold 1e-9),
    without building the condensed QP."""
    if not problem.u_min < problem.u_max:
        raise QPSolveError(
            "invalid bounds", step, f"u_min={problem.u_min!r} must be < u_max={problem.u_max!r}"
        )
    start = time.perf_counter()
    state_weights = None
    if isinstance(cfp, SpeedScheduledCFP):
        speeds = problem.speeds_mps
        state_weights = cfp.state_weights_at(np.append(speeds, speeds[-1]))
        # The state weights of each step come in state_weights; these only scale them.
        weights = (1.0, 1.0, 1.0, 1.0, cfp.w_curvature_accel)
    else:
        weights = cfp.weight_tuple()
    inputs, passes = solve_plan(
        problem.speeds_mps,
        problem.reference,
        problem.initial_state,
        problem.sample_time_s,
        weights,
        cfp.decay,
        problem.u_min,
        problem.u_max,
        state_weights,
    )
    if passes < 0 or not np.all(np.isfinite(inputs)):
        raise QPSolveError("active set did not converge" if passes < 0 else "not finite", step)
    states = rollout_states(
        problem.speeds_mps, problem.reference, problem.initial_state, problem.sample_time_s, inputs
    )
    return Plan(inputs, states, SOLVED, passes, time.perf_counter() - start)
