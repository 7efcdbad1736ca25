"""One planning step (paper eq. 3): solve, check the solver's status, clip to
the box, and return the planned states of the clipped inputs."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.errors import QPSolveError
from lat_planner.mpc import plan_step
from lat_planner.qp import PlanningProblem, planned_states
from lat_planner.qp_solver import OsqpSolver, QPSolution
from lat_planner.solvers import SOLVER_NAMES, make_step_planner
from lat_planner.weights import CostFunctionParameters

from .conftest import (
    SET_A,
    exact_model,
    independent_least_squares,
    random_cfp,
    random_problem,
)


class FixedSolver:
    """Returns a given answer (what a solver reported), whatever the QP."""

    def __init__(self, inputs: np.ndarray, status: str = "solved") -> None:
        self.answer = QPSolution(inputs, status, 7, 0.25)

    def solve(self, qp: object) -> QPSolution:
        return self.answer


def test_one_step_horizon_by_hand() -> None:
    """N = 1: u* = -B'Q1 (A x0 + D z - x_des1) / (B'Q1 B + R), clipped to the box."""
    v, ts = 20.0, 0.1
    x0 = np.array([0.3, 0.01, 1e-3, -2e-3])
    reference = np.array([[0.02, 5e-4, 0.0], [0.021, 5e-4, 1e-5]])
    weights = np.array([10.0, 1e3, 1e5, 1e4])
    r = 50.0
    A, B, D = exact_model(v, ts)
    x_des1 = np.array([0.0, *reference[1]])
    residual = A @ x0 + D * reference[0, 0] - x_des1
    # Q_1 = beta Q_0, R_0 = R: the decay weighs the state at tau = 1 only.
    cfp = CostFunctionParameters(*weights, r, decay=0.8)
    decay_q = 0.8 * weights
    expected = -(B * decay_q) @ residual / ((B * decay_q) @ B + r)
    problem = PlanningProblem(np.array([v]), reference, x0, ts, -np.inf, np.inf)
    np.testing.assert_allclose(plan_step(problem, cfp).inputs, [expected], rtol=1e-10)
    tight = PlanningProblem(np.array([v]), reference, x0, ts, -abs(expected) / 2, abs(expected) / 2)
    np.testing.assert_allclose(
        plan_step(tight, cfp).inputs, [np.sign(expected) * abs(expected) / 2], rtol=1e-12
    )


def test_default_solver_is_osqp(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng, bound=1e-3), random_cfp(rng)
    np.testing.assert_array_equal(
        plan_step(problem, cfp).inputs, plan_step(problem, cfp, OsqpSolver()).inputs
    )


def test_plan_states_are_the_response_to_its_inputs(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    plan = plan_step(problem, cfp)
    np.testing.assert_array_equal(planned_states(problem, plan.inputs), plan.states)
    assert plan.status == "solved"


def test_inputs_past_the_box_by_the_solver_tolerance_are_clipped(
    rng: np.random.Generator,
) -> None:
    problem = random_problem(rng, bound=1e-3)
    overshoot = np.full(problem.horizon_steps, 1e-3 * (1 + 1e-9))
    overshoot[::2] *= -1
    plan = plan_step(problem, CostFunctionParameters(*SET_A), FixedSolver(overshoot))
    np.testing.assert_array_equal(np.abs(plan.inputs), 1e-3)
    np.testing.assert_array_equal(plan.states, planned_states(problem, plan.inputs))
    assert (plan.status, plan.iterations, plan.solve_time_s) == ("solved", 7, 0.25)


def test_argmin_is_invariant_to_scaling_all_weights(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng, bound=2e-3), random_cfp(rng)
    base = plan_step(problem, cfp).inputs
    for factor in (1e-6, 1e-3, 7.0, 1e4):
        scaled = plan_step(problem, cfp.scaled(factor)).inputs
        np.testing.assert_allclose(scaled, base, rtol=0, atol=1e-9 * np.max(np.abs(base)))


def test_unsolved_qp_raises_with_step_and_status(rng: np.random.Generator) -> None:
    problem = random_problem(rng)
    failing = FixedSolver(np.zeros(30), "primal infeasible")
    with pytest.raises(QPSolveError, match=r"planning step 12 not solved.*'primal infeasible'"):
        plan_step(problem, CostFunctionParameters(*SET_A), failing, step=12)


def test_empty_box_raises_with_step(rng: np.random.Generator) -> None:
    base = random_problem(rng)
    problem = PlanningProblem(base.speeds_mps, base.reference, base.initial_state, 0.1, 1e-3, 1e-3)
    with pytest.raises(QPSolveError, match=r"planning step 3 .*u_min=0.001 must be < u_max"):
        plan_step(problem, CostFunctionParameters(*SET_A), step=3)


def test_solve_is_deterministic_and_history_free(rng: np.random.Generator) -> None:
    problems = [random_problem(rng, bound=1e-3) for _ in range(3)]
    cfp = random_cfp(rng)
    first = [plan_step(p, cfp).inputs for p in problems]
    again = [plan_step(p, cfp).inputs for p in reversed(problems)][::-1]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)


def _weight_by_hand(v: float, breakpoints: tuple, values: tuple) -> float:
    """w(v) = w_j^(1-t) w_{j+1}^t on [b_j, b_{j+1}], clamped outside (written anew here)."""
    if v <= breakpoints[0]:
        return values[0]
    if v >= breakpoints[-1]:
        return values[-1]
    j = max(i for i, b in enumerate(breakpoints) if b <= v)
    t = (v - breakpoints[j]) / (breakpoints[j + 1] - breakpoints[j])
    return values[j] ** (1 - t) * values[j + 1] ** t


def test_a_speed_scheduled_plan_is_the_least_squares_plan_of_its_per_step_weights(
    rng: np.random.Generator,
) -> None:
    """Eq. 3 with Q_tau = beta^tau diag(w(v_tau)), solved by OSQP, against stacked least
    squares whose per-step weights are computed by hand."""
    from lat_planner.weights import SpeedScheduledCFP

    for _ in range(5):
        problem = random_problem(rng)
        breakpoints = (12.0, 18.0, 24.0)
        base = np.array(SET_A[:4])
        weights = [tuple(w * rng.uniform(0.1, 10.0, 3)) for w in base]
        cfp = SpeedScheduledCFP(breakpoints, *weights, SET_A[4], decay=0.95)
        n = problem.horizon_steps
        speeds = np.append(problem.speeds_mps, problem.speeds_mps[-1])
        per_step = np.array([[_weight_by_hand(v, breakpoints, w) for w in weights] for v in speeds])
        constant = CostFunctionParameters(1.0, 1.0, 1.0, 1.0, SET_A[4], decay=0.95)
        root, target = independent_least_squares(problem, constant)
        # Rescale the state rows of the unit-weight least squares by sqrt(w_tau).
        scale = np.concatenate([np.sqrt(per_step).ravel(), np.ones(n)])
        want = np.linalg.lstsq(root * scale[:, None], target * scale, rcond=None)[0]
        got = plan_step(problem, cfp).inputs
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * np.max(np.abs(want)))


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_every_solver_plans_a_schedule_as_osqp(rng: np.random.Generator, name: str) -> None:
    """Every qp_solver of the registry plans a speed schedule as OSQP does (1e-9)."""
    from lat_planner.weights import SpeedScheduledCFP

    planner = make_step_planner(name)

    for bound in (np.inf, 2e-3):
        for _ in range(5):
            problem = random_problem(rng, bound=bound)
            weights = [tuple(w * rng.uniform(0.1, 10.0, 3)) for w in SET_A[:4]]
            cfp = SpeedScheduledCFP((12.0, 18.0, 24.0), *weights, SET_A[4], decay=0.9)
            want = plan_step(problem, cfp).inputs
            scale = 1e-9 * np.max(np.abs(want))
            got = planner.plan(problem, cfp).inputs
            np.testing.assert_allclose(got, want, rtol=0, atol=scale)
