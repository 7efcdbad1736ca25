"""The structured QP solve (Riccati + exact active set) against independent oracles.

Contract (design section 5): the plan equals the dense / active-set solution of
eq. 3; plans are compared to 1e-9 relative to their scale, as the node's plan
is held to the core's.
"""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.mpc import plan_step
from lat_planner.structured_qp import (
    _PDAS_ITERATIONS,
    GAIN_COLUMNS,
    NO_SCHEDULE,
    WORK_ROWS,
    plan_bounded,
    riccati_gains,
    riccati_gains_from,
    roll_out,
    solve_box,
    solve_box_dual,
    solve_plan,
)
from scipy.optimize import lsq_linear

from .conftest import independent_least_squares, random_cfp, random_problem

PLAN_RTOL = 1e-9


def structured(problem, cfp):
    inputs, passes = solve_plan(
        problem.speeds_mps, problem.reference, problem.initial_state, problem.sample_time_s,
        cfp.as_tuple()[:5], cfp.decay, problem.u_min, problem.u_max,
    )  # fmt: skip
    assert passes >= 1
    return inputs


def test_unbounded_plan_equals_stacked_least_squares(rng: np.random.Generator) -> None:
    for _ in range(20):
        problem, cfp = random_problem(rng), random_cfp(rng)
        matrix, target = independent_least_squares(problem, cfp)
        expected = np.linalg.lstsq(matrix, target, rcond=None)[0]
        got = structured(problem, cfp)
        assert np.max(np.abs(got - expected)) <= PLAN_RTOL * np.max(np.abs(expected))


def assert_kkt_point(problem, cfp, got: np.ndarray) -> bool:
    """The KKT conditions of the stacked least squares (gradient zero on free inputs,
    pointing out of the box on bound ones) and an objective no worse than scipy's
    BVLS (which, on some problems, stops at a worse point). Returns whether a bound
    is active."""
    matrix, target = independent_least_squares(problem, cfp)
    gradient = matrix.T @ (matrix @ got - target)
    scale = np.abs(matrix.T) @ (np.abs(matrix) @ np.abs(got) + np.abs(target))
    upper = got >= problem.u_max
    lower = got <= problem.u_min
    free = ~(upper | lower)
    assert np.all(np.abs(gradient[free]) <= PLAN_RTOL * scale[free])
    assert np.all(gradient[upper] <= PLAN_RTOL * scale[upper])
    assert np.all(gradient[lower] >= -PLAN_RTOL * scale[lower])
    bvls = lsq_linear(
        matrix, target, bounds=(problem.u_min, problem.u_max), tol=1e-15, method="bvls"
    ).x
    objective = np.sum((matrix @ got - target) ** 2)
    assert objective <= np.sum((matrix @ bvls - target) ** 2) * (1 + 1e-12)
    return bool(np.any(~free))


def test_bounded_plan_meets_the_kkt_conditions_of_the_stacked_problem(
    rng: np.random.Generator,
) -> None:
    """Independent check of the box-constrained plan (:func:`assert_kkt_point`)."""
    active = 0
    for _ in range(20):
        problem, cfp = random_problem(rng, bound=2e-3), random_cfp(rng)
        active += assert_kkt_point(problem, cfp, structured(problem, cfp))
    assert active >= 5, "the bounded cases must really have active bounds"


def arguments(problem, cfp):
    """The leading arguments of the structured_qp kernels for one problem."""
    return (
        problem.speeds_mps, problem.reference, problem.sample_time_s, *cfp.as_tuple()[:5],
        cfp.decay, NO_SCHEDULE,
    )  # fmt: skip


def bounds_of(fixed: np.ndarray, problem) -> np.ndarray:
    return np.where(fixed < 0, problem.u_min, problem.u_max).astype(np.float64)


@pytest.mark.parametrize("scheduled", [False, True])
def test_a_partial_riccati_pass_equals_a_whole_one(
    rng: np.random.Generator, scheduled: bool
) -> None:
    """riccati_gains_from(top) after a change of the working set at inputs <= top gives
    the whole pass's gains and values bit for bit (the active-set methods rely on it),
    with constant weights and with a weight per tau (a speed schedule)."""
    for _ in range(20):
        problem, cfp = random_problem(rng, bound=2e-3), random_cfp(rng)
        n = problem.horizon_steps
        args = list(arguments(problem, cfp))
        if scheduled:
            args[-1] = np.asarray(cfp.as_tuple()[:4]) * rng.uniform(0.2, 5.0, (n + 1, 4))
        fixed = rng.integers(-1, 2, n).astype(np.int8)
        partial = np.empty((n, GAIN_COLUMNS))
        riccati_gains(*args, fixed, bounds_of(fixed, problem), partial)
        top = int(rng.integers(0, n))
        fixed[: top + 1] = rng.integers(-1, 2, top + 1)
        riccati_gains_from(top, *args, fixed, bounds_of(fixed, problem), partial)
        whole = np.empty((n, GAIN_COLUMNS))
        riccati_gains(*args, fixed, bounds_of(fixed, problem), whole)
        assert np.array_equal(partial, whole)


def start_from(problem, cfp, fixed):
    """Plan, gains and work rows of the working set ``fixed`` (as the last round leaves them)."""
    n = problem.horizon_steps
    u_fixed = bounds_of(fixed, problem)
    gains = np.empty((n, GAIN_COLUMNS))
    work = np.zeros((WORK_ROWS, n))
    u = np.empty(n)
    riccati_gains(*arguments(problem, cfp), fixed, u_fixed, gains)
    roll_out(
        problem.speeds_mps, problem.reference, problem.sample_time_s, cfp.w_curvature_accel,
        cfp.decay, gains, problem.initial_state, u, work[1], work[2],
    )  # fmt: skip
    return u, u_fixed, gains, work


@pytest.mark.parametrize("stored", [True, False])
def test_the_dual_method_reaches_the_kkt_point_from_any_working_set(
    rng: np.random.Generator, stored: bool
) -> None:
    """From random working sets (most of them far from dual feasible), the dual method
    gives the KKT point, as the primal method does from the same set."""
    active = 0
    for _ in range(15):
        problem, cfp = random_problem(rng, bound=float(rng.choice([5e-4, 2e-3]))), random_cfp(rng)
        start = rng.integers(-1, 2, problem.horizon_steps).astype(np.int8)
        fixed = start.copy()
        u, u_fixed, gains, work = start_from(problem, cfp, fixed)
        if not stored:
            gains[:] = np.nan  # nothing of this problem: every pass must be whole
        passes = solve_box_dual(
            *arguments(problem, cfp), problem.u_min, problem.u_max, problem.initial_state, u,
            fixed, u_fixed, gains, work, stored,
        )  # fmt: skip
        assert passes >= 0
        got = np.clip(u, problem.u_min, problem.u_max)
        active += assert_kkt_point(problem, cfp, got)
        fixed = start.copy()
        primal, u_fixed, gains, work = start_from(problem, cfp, fixed)
        assert solve_box(
            *arguments(problem, cfp), problem.u_min, problem.u_max, problem.initial_state,
            primal, fixed, u_fixed, gains, work,
        ) >= 0  # fmt: skip
        primal = np.clip(primal, problem.u_min, problem.u_max)
        assert np.max(np.abs(got - primal)) <= PLAN_RTOL * np.max(np.abs(primal))
    assert active >= 10


def test_the_dual_method_takes_over_where_the_primal_dual_rounds_cycle(
    rng: np.random.Generator,
) -> None:
    """Tight bounds give bang-bang plans on which the primal-dual rounds do not settle:
    plan_bounded then goes on with the dual method, and its plan is the KKT point."""
    handed_over = 0
    for _ in range(20):
        problem, cfp = random_problem(rng, bound=2e-4), random_cfp(rng)
        n = problem.horizon_steps
        u = np.zeros(n)
        fixed = np.zeros(n, dtype=np.int8)
        passes = plan_bounded(
            *arguments(problem, cfp), problem.u_min, problem.u_max, problem.initial_state, u,
            fixed, np.zeros(n), np.empty((n, GAIN_COLUMNS)), np.empty((WORK_ROWS, n)),
        )  # fmt: skip
        assert passes > 0
        if passes > _PDAS_ITERATIONS:
            handed_over += 1
            assert_kkt_point(problem, cfp, np.clip(u, problem.u_min, problem.u_max))
    assert handed_over >= 10, f"only {handed_over} of 20 problems reached the dual method"


def test_structured_plan_equals_the_osqp_planner(rng: np.random.Generator) -> None:
    for bound in (np.inf, 2e-3):
        problem, cfp = random_problem(rng, bound=bound), random_cfp(rng)
        expected = plan_step(problem, cfp).inputs
        got = structured(problem, cfp)
        assert np.max(np.abs(got - expected)) <= PLAN_RTOL * np.max(np.abs(expected))


def test_shapes_are_checked() -> None:
    with pytest.raises(ValueError, match=r"reference must be \(31, 3\)"):
        solve_plan(np.ones(30), np.zeros((30, 3)), np.zeros(4), 0.1, (1, 1, 1, 1, 1), 1.0, -1, 1)
