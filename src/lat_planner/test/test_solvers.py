"""The solver registry (lat_planner.solvers): every ``qp_solver`` choice plans as OSQP
does, through the one ``plan`` interface, bounded and unbounded; unknown names are
refused naming the choices."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.errors import ParameterError, QPSolveError
from lat_planner.mpc import plan_step
from lat_planner.qp import PlanningProblem
from lat_planner.solvers import DEFAULT_SOLVER, SOLVER_NAMES, SOLVERS, make_step_planner

from .conftest import random_cfp, random_problem


def test_the_registry_holds_the_three_solvers_params_files_name() -> None:
    assert SOLVER_NAMES == ("osqp", "riccati", "active_set")
    assert DEFAULT_SOLVER in SOLVERS
    assert all(entry.description for entry in SOLVERS.values())


@pytest.mark.parametrize("name", SOLVER_NAMES)
@pytest.mark.parametrize("bound", [np.inf, 2e-3])
def test_every_solver_plans_as_osqp(rng: np.random.Generator, name: str, bound: float) -> None:
    planner = make_step_planner(name)
    planner.warm_up()
    for _ in range(5):
        problem = random_problem(rng, bound=bound)
        cfp = random_cfp(rng)
        want = plan_step(problem, cfp)
        got = planner.plan(problem, cfp)
        scale = np.max(np.abs(want.inputs))
        np.testing.assert_allclose(got.inputs, want.inputs, rtol=0, atol=1e-9 * scale)
        state_scale = np.max(np.abs(want.states), axis=0)
        assert np.all(np.abs(got.states - want.states) <= 1e-9 * state_scale)


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_every_solver_refuses_empty_bounds_naming_the_step(name: str) -> None:
    problem = PlanningProblem(np.full(3, 10.0), np.zeros((4, 3)), np.zeros(4), 0.1, 1e-3, -1e-3)
    with pytest.raises(QPSolveError, match="invalid bounds"):
        make_step_planner(name).plan(problem, random_cfp(np.random.default_rng(1)), step=7)


def test_an_unknown_solver_is_refused_naming_the_choices() -> None:
    with pytest.raises(ParameterError, match="qp_solver must be one of osqp, riccati, active_set"):
        make_step_planner("cvxpy")
