"""The active-set solver gives OSQP's (exact, KKT-checked) answer, bounds active or not."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.active_set_solver import ActiveSetSolver
from lat_planner.mpc import plan_step
from lat_planner.qp import PlanningProblem
from lat_planner.qp_solver import OsqpSolver
from lat_planner.weights import CostFunctionParameters

CFP = CostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3, 0.9)


def problem(seed: int, bound: float) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    n = 30
    reference = np.column_stack(
        [rng.normal(0, 0.05, n + 1), rng.normal(0, 2e-3, n + 1), rng.normal(0, 1e-3, n + 1)]
    )
    state = np.array([rng.normal(0, 0.5), rng.normal(0, 0.05), rng.normal(0, 2e-3), 0.0])
    return PlanningProblem(rng.uniform(10, 30, n), reference, state, 0.1, -bound, bound)


@pytest.mark.parametrize("seed", range(20))
def test_unbounded_plans_are_bit_identical_to_osqp(seed: int) -> None:
    p = problem(seed, np.inf)
    fast, reference = plan_step(p, CFP, ActiveSetSolver()), plan_step(p, CFP, OsqpSolver())
    assert np.array_equal(fast.inputs, reference.inputs)


@pytest.mark.parametrize("seed", range(20))
def test_bounded_plans_equal_osqp_to_1e_12(seed: int) -> None:
    p = problem(seed, 2e-3)
    fast, reference = plan_step(p, CFP, ActiveSetSolver()), plan_step(p, CFP, OsqpSolver())
    np.testing.assert_allclose(fast.inputs, reference.inputs, rtol=0, atol=1e-12 * 2e-3)
