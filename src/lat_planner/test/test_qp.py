import numpy as np
import pytest
from lat_planner.errors import QPSolveError
from lat_planner.mpc import plan_step
from lat_planner.qp import PlanningProblem, condense, planned_states, planner_objective
from lat_planner.qp_solver import DenseUnconstrainedSolver, QPSolution, bounded_least_squares
from lat_planner.weights import CostFunctionParameters
from scipy.optimize import lsq_linear

from .conftest import SET_A, exact_model, independent_least_squares, random_cfp, random_problem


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


@pytest.mark.parametrize("trial", range(20))
def test_unbounded_plan_equals_dense_kkt_solution(rng: np.random.Generator, trial: int) -> None:
    for _ in range(trial + 1):
        problem, cfp = random_problem(rng), random_cfp(rng)
    plan = plan_step(problem, cfp)
    expected = dense_kkt_solution(problem, cfp)
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(plan.inputs, expected, rtol=0, atol=1e-7 * scale)
    assert plan.status == "solved"


@pytest.mark.parametrize("trial", range(20))
def test_bounded_plan_equals_exact_box_constrained_solution(
    rng: np.random.Generator, trial: int
) -> None:
    for _ in range(trial + 1):
        free_problem, cfp = random_problem(rng), random_cfp(rng)
    unbounded = dense_kkt_solution(free_problem, cfp)
    # Bounds at a fraction of the unconstrained peak make some of them active.
    bound = float(rng.uniform(0.2, 0.8) * np.max(np.abs(unbounded)))
    problem = PlanningProblem(
        free_problem.speeds_mps,
        free_problem.reference,
        free_problem.initial_state,
        free_problem.sample_time_s,
        -bound,
        bound,
    )
    matrix, target = independent_least_squares(problem, cfp)
    expected = lsq_linear(
        matrix, target, bounds=(-bound, bound), method="bvls", tol=1e-15, lsmr_tol=None
    ).x
    plan = plan_step(problem, cfp)
    assert np.any(np.abs(plan.inputs) >= bound * (1 - 1e-12)), "no bound active"
    np.testing.assert_allclose(plan.inputs, expected, rtol=0, atol=1e-7 * bound)
    assert np.all(np.abs(plan.inputs) <= bound)


def test_planned_states_follow_the_model(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    plan = plan_step(problem, cfp)
    x = problem.initial_state
    for tau in range(problem.horizon_steps):
        A, B, D = exact_model(problem.speeds_mps[tau], 0.1)
        x = A @ x + B * plan.inputs[tau] + D * problem.reference[tau, 0]
        np.testing.assert_allclose(plan.states[tau + 1], x, rtol=1e-10, atol=1e-12)


def test_condensed_objective_matches_direct_objective(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    qp = condense(problem, cfp)
    u = rng.normal(0.0, 1e-3, problem.horizon_steps)
    u0 = np.zeros(problem.horizon_steps)
    # J(u) - J(0) = u'Hu + 2g'u
    difference = planner_objective(problem, cfp, u) - planner_objective(problem, cfp, u0)
    np.testing.assert_allclose(difference, u @ qp.hessian @ u + 2 * qp.gradient @ u, rtol=1e-9)


def test_argmin_is_invariant_to_scaling_all_weights(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng, bound=2e-3), random_cfp(rng)
    base = plan_step(problem, cfp).inputs
    for factor in (1e-6, 1e-3, 7.0, 1e4):
        scaled = plan_step(problem, cfp.scaled(factor)).inputs
        np.testing.assert_allclose(scaled, base, rtol=0, atol=1e-9 * np.max(np.abs(base)))


def test_osqp_equals_dense_solver_without_bounds(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    dense = plan_step(problem, cfp, DenseUnconstrainedSolver()).inputs
    np.testing.assert_allclose(
        plan_step(problem, cfp).inputs, dense, atol=1e-9 * np.max(np.abs(dense))
    )


def test_bounded_least_squares_matches_dense_when_no_bound_is_active(
    rng: np.random.Generator,
) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    qp = condense(problem, cfp)
    dense = np.linalg.solve(qp.hessian, -qp.gradient)
    solution, converged = bounded_least_squares(qp)
    assert converged
    np.testing.assert_allclose(solution, dense, atol=1e-9 * np.abs(dense).max())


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


def test_unsolved_qp_raises_with_step_and_status(rng: np.random.Generator) -> None:
    class FailingSolver:
        def solve(self, qp: object) -> QPSolution:
            return QPSolution(np.zeros(30), "primal infeasible", 7, 0.0)

    problem = random_problem(rng)
    with pytest.raises(QPSolveError, match=r"planning step 12 not solved.*'primal infeasible'"):
        plan_step(problem, CostFunctionParameters(*SET_A), FailingSolver(), step=12)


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


def test_planned_states_helper_matches_plan(rng: np.random.Generator) -> None:
    problem, cfp = random_problem(rng), random_cfp(rng)
    plan = plan_step(problem, cfp)
    np.testing.assert_array_equal(planned_states(problem, plan.inputs), plan.states)
