"""The QP solvers (design section 5, "QP"): OSQP's solution of the condensed
eq. 3 equals the dense KKT solution without bounds and the exact box-constrained
least-squares solution with active bounds; the dense and BVLS helpers agree."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.qp import CondensedQP, PlanningProblem, condense
from lat_planner.qp_solver import (
    SOLVED,
    DenseUnconstrainedSolver,
    OsqpSolver,
    bounded_least_squares,
    polish_active_set,
)
from lat_planner.weights import CostFunctionParameters
from scipy.optimize import lsq_linear

from .conftest import exact_model, independent_least_squares, random_cfp, random_problem


def dense_kkt_solution(problem: PlanningProblem, cfp: CostFunctionParameters) -> np.ndarray:
    """Eq. 3 without bounds, states and inputs as variables, solved from its KKT system."""
    n = problem.horizon_steps
    nx = 4 * (n + 1)
    size = nx + n
    decay = cfp.decay ** np.arange(n + 1)
    hessian = np.zeros((size, size))
    linear = np.zeros(size)
    desired = np.column_stack([np.zeros(n + 1), problem.reference])
    for tau in range(n + 1):
        q = np.diag(decay[tau] * np.array(cfp.as_tuple()[:4]))
        block = slice(4 * tau, 4 * tau + 4)
        hessian[block, block] = 2 * q
        linear[block] = 2 * q @ desired[tau]
    for tau in range(n):
        hessian[nx + tau, nx + tau] = 2 * decay[tau] * cfp.w_curvature_accel
    constraints = np.zeros((nx, size))
    rhs = np.zeros(nx)
    constraints[:4, :4] = np.eye(4)
    rhs[:4] = problem.initial_state
    for tau in range(n):
        A, B, D = exact_model(problem.speeds_mps[tau], problem.sample_time_s)
        rows = slice(4 * (tau + 1), 4 * (tau + 2))
        constraints[rows, 4 * (tau + 1) : 4 * (tau + 2)] = np.eye(4)
        constraints[rows, 4 * tau : 4 * tau + 4] = -A
        constraints[rows, nx + tau] = -B
        rhs[rows] = D * problem.reference[tau, 0]
    kkt = np.block([[hessian, constraints.T], [constraints, np.zeros((nx, nx))]])
    solution = np.linalg.solve(kkt, np.concatenate([linear, rhs]))
    return solution[nx:size]


# Twenty random problems each way; the first eight run in the quick loop (-m "not ros").
TRIALS = [pytest.param(t, marks=[pytest.mark.slow] if t >= 8 else []) for t in range(20)]


def with_bounds(problem: PlanningProblem, bound: float) -> PlanningProblem:
    return PlanningProblem(
        problem.speeds_mps,
        problem.reference,
        problem.initial_state,
        problem.sample_time_s,
        -bound,
        bound,
    )


@pytest.mark.parametrize("trial", TRIALS)
def test_osqp_without_bounds_equals_the_dense_kkt_solution(
    rng: np.random.Generator, trial: int
) -> None:
    for _ in range(trial + 1):
        problem, cfp = random_problem(rng), random_cfp(rng)
    solution = OsqpSolver().solve(condense(problem, cfp))
    expected = dense_kkt_solution(problem, cfp)
    assert solution.status == SOLVED
    np.testing.assert_allclose(
        solution.inputs, expected, rtol=0, atol=1e-7 * np.abs(expected).max()
    )


@pytest.mark.parametrize("trial", TRIALS)
def test_osqp_with_active_bounds_equals_the_exact_box_solution(
    rng: np.random.Generator, trial: int
) -> None:
    for _ in range(trial + 1):
        free_problem, cfp = random_problem(rng), random_cfp(rng)
    unbounded = dense_kkt_solution(free_problem, cfp)
    # Bounds at a fraction of the unconstrained peak make some of them active.
    bound = float(rng.uniform(0.2, 0.8) * np.max(np.abs(unbounded)))
    problem = with_bounds(free_problem, bound)
    matrix, target = independent_least_squares(problem, cfp)
    expected = lsq_linear(
        matrix, target, bounds=(-bound, bound), method="bvls", tol=1e-15, lsmr_tol=None
    ).x
    solution = OsqpSolver().solve(condense(problem, cfp))
    assert solution.status == SOLVED
    assert np.any(np.abs(solution.inputs) >= bound * (1 - 1e-12)), "no bound active"
    np.testing.assert_allclose(solution.inputs, expected, rtol=0, atol=1e-7 * bound)
    assert np.all(np.abs(solution.inputs) <= bound)


def test_dense_solver_is_minus_h_inverse_g(rng: np.random.Generator) -> None:
    qp = condense(random_problem(rng), random_cfp(rng))
    solution = DenseUnconstrainedSolver().solve(qp)
    assert solution.status == SOLVED
    np.testing.assert_allclose(qp.hessian @ solution.inputs, -qp.gradient, rtol=1e-8)


def test_osqp_equals_dense_solver_without_bounds(rng: np.random.Generator) -> None:
    qp = condense(random_problem(rng), random_cfp(rng))
    dense = DenseUnconstrainedSolver().solve(qp).inputs
    np.testing.assert_allclose(
        OsqpSolver().solve(qp).inputs, dense, rtol=0, atol=1e-9 * np.abs(dense).max()
    )


def test_bounded_least_squares_matches_dense_when_no_bound_is_active(
    rng: np.random.Generator,
) -> None:
    qp = condense(random_problem(rng), random_cfp(rng))
    dense = np.linalg.solve(qp.hessian, -qp.gradient)
    solution, converged = bounded_least_squares(qp)
    assert converged
    np.testing.assert_allclose(solution, dense, rtol=0, atol=1e-9 * np.abs(dense).max())


def test_active_set_step_from_the_clipped_guess_finds_the_box_optimum(
    rng: np.random.Generator,
) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    bound = 0.4 * float(np.abs(dense_kkt_solution(problem, cfp)).max())
    qp = condense(with_bounds(problem, bound), cfp)
    guess = np.clip(np.linalg.solve(qp.hessian, -qp.gradient), -bound, bound)
    exact = polish_active_set(qp, guess)
    assert exact is not None
    bvls, converged = bounded_least_squares(qp)
    assert converged
    np.testing.assert_allclose(exact, bvls, rtol=0, atol=1e-9 * bound)


def test_active_set_step_gives_up_within_its_budget(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    bound = 0.2 * float(np.abs(dense_kkt_solution(problem, cfp)).max())
    qp = condense(with_bounds(problem, bound), cfp)
    # From "nothing active" it needs more than zero changes of the active set.
    assert polish_active_set(qp, np.zeros(problem.horizon_steps), max_changes=0) is None


def test_non_finite_qp_data_is_a_status_not_a_number(rng: np.random.Generator) -> None:
    qp = condense(random_problem(rng), random_cfp(rng))
    broken = CondensedQP(
        qp.hessian, np.full_like(qp.gradient, np.nan), qp.lower, qp.upper, qp.root, qp.target
    )
    solution = OsqpSolver().solve(broken)
    assert solution.status == "non-finite QP data"
    assert np.all(np.isnan(solution.inputs))


def test_solver_settings_can_be_overridden() -> None:
    solver = OsqpSolver(max_iter=5)
    assert solver.settings["max_iter"] == 5
    assert solver.settings["polishing"] is False  # the rest stay the defaults
