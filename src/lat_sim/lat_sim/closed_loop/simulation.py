"""The closed loop of one section (paper eq. 10), written once.

At every step k the planner solves eq. 3 against the lane estimated at k,
from the simulated state switched to that lane (eq. 8-9); the first planned
input drives the simulation along the true centreline (eq. 1 with the true
disturbance). :func:`run_closed_loop` takes the planner as a function, so the
offline reference evaluator, the ROS sim node and the tests share the loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from lat_planner.errors import QPSolveError
from lat_planner.mpc import Plan
from lat_planner.qp import PlanningProblem
from lat_planner.qp_solver import QPSolver
from lat_planner.solvers import CondensedQPPlanner, StepPlanner, make_step_planner
from lat_planner.vehicle_model import discrete_model
from lat_planner.weights import PlannerWeights
from numpy.typing import NDArray

from lat_sim.closed_loop.reference_switch import planner_initial_state
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.errors import EvaluationError

PlanFunction = Callable[[int, NDArray[np.float64]], float]
"""``(k, x_k) -> u*_k``: the first input of the plan made at step k from simulated state x_k."""


class ClosedLoopResult(NamedTuple):
    """Simulated states x_0..x_{M-1}, applied inputs u*_0..u*_{M-2}, desired states."""

    states: NDArray[np.float64]  # (M, 4)
    inputs: NDArray[np.float64]  # (M-1,)
    desired: NDArray[np.float64]  # (M, 4)


def planning_problem(
    section: PreparedSection, k: int, sim_state: NDArray[np.float64]
) -> PlanningProblem:
    """The planner's horizon data at step k of a section, from the simulated state."""
    return PlanningProblem(
        speeds_mps=section.v_plan[k],
        reference=section.ref_plan[k],
        initial_state=planner_initial_state(sim_state, float(section.delta_d[k])),
        sample_time_s=section.ts,
        u_min=section.u_min,
        u_max=section.u_max,
    )


def simulate_step(
    section: PreparedSection, k: int, sim_state: NDArray[np.float64], u: float
) -> NDArray[np.float64]:
    """x_{k+1} = A_k x_k + B_k u*_k + D_k z_true_k with v = v_sim[k] (eq. 10)."""
    model = discrete_model(section.v_sim[k], section.ts)
    return model.A @ sim_state + model.B * u + model.D * section.ref_true[k, 0]


def run_closed_loop(
    section: PreparedSection, first_input: PlanFunction, rows: int | None = None
) -> ClosedLoopResult:
    """The closed loop (paper eq. 10): at every step k, ``first_input(k, x_k)`` gives the
    first input ``u*_k`` of the plan made at k, and the simulation advances along the true
    centreline (:func:`simulate_step`). The one loop every evaluator and the ROS sim use;
    only the plan function differs (OSQP in-process, a planner node over ROS, ...).

    ``rows`` limits the loop to the first rows of the section (at least 2)."""
    m = section.steps if rows is None else max(2, min(section.steps, rows))
    states = np.empty((m, 4))
    inputs = np.empty(m - 1)
    states[0] = section.x0
    for k in range(m - 1):
        inputs[k] = first_input(k, states[k])
        states[k + 1] = simulate_step(section, k, states[k], inputs[k])
    return ClosedLoopResult(states, inputs, section.desired_states()[:m])


def simulate_section(
    section: PreparedSection,
    cfp: PlannerWeights,
    solver: QPSolver | None = None,
    plans: list[Plan] | None = None,
    planner: StepPlanner | None = None,
) -> ClosedLoopResult:
    """The reference closed loop: the planner core (eq. 3, OSQP by default) at every step
    from :func:`planning_problem`; every plan is appended to ``plans`` if given.

    ``planner``: a step planner of the solver registry (:mod:`lat_planner.solvers`, e.g.
    ``make_step_planner("riccati")``, the same plans to 1e-9, tens of times faster)
    instead of the condensed QP with ``solver``; give one or the other."""
    if planner is not None and solver is not None:
        raise ValueError("a closed loop takes a step planner or a QP solver, not both")
    if planner is None:
        planner = CondensedQPPlanner(solver) if solver is not None else make_step_planner("osqp")

    def first_input(k: int, state: NDArray[np.float64]) -> float:
        try:
            problem = planning_problem(section, k, state)
            plan = planner.plan(problem, cfp, step=k)
        except QPSolveError as err:
            raise EvaluationError(
                f"section {section.name!r}, step {k} (t={section.t[k]:.3f} s): {err}"
            ) from err
        if plans is not None:
            plans.append(plan)
        return float(plan.inputs[0])

    return run_closed_loop(section, first_input)
