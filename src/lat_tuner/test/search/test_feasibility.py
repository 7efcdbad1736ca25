"""Deb's feasibility rules as one scalar: the scalar orders every pair of candidates as
the rules do; --tol judges feasible populations only."""

from __future__ import annotations

import itertools

import numpy as np
from lat_tuner.search.feasibility import (
    DIVERGED_COST,
    INFEASIBLE_BASE,
    judged_by_tol,
    ranking_values,
    violation_of,
)


def deb_prefers(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Deb's rules on (J, violation): does a beat b?"""
    (ja, va), (jb, vb) = a, b
    if va == 0.0 and vb == 0.0:
        return ja < jb
    if va == 0.0 or vb == 0.0:
        return va == 0.0
    return va < vb


def test_the_scalar_orders_as_debs_rules() -> None:
    rng = np.random.default_rng(2)
    costs = np.concatenate([10 ** rng.uniform(-3, 12, 30), [0.0, 1e149]])
    violations = np.where(rng.random(32) < 0.5, 0.0, 10 ** rng.uniform(-12, 3, 32))
    values = ranking_values(costs, violations)
    for i, j in itertools.permutations(range(32), 2):
        if deb_prefers((costs[i], violations[i]), (costs[j], violations[j])):
            assert values[i] < values[j], (i, j)
    feasible = violations == 0.0
    np.testing.assert_array_equal(values[feasible], costs[feasible])  # J itself
    for value, violation in zip(values[~feasible], violations[~feasible], strict=True):
        assert violation_of(float(value)) == np.float64(violation) or np.isclose(
            violation_of(float(value)), violation, rtol=1e-12
        )


def test_diverged_candidates_are_worst_of_all() -> None:
    values = ranking_values(
        np.array([np.inf, 1.0, np.nan, 2.0]), np.array([0.0, np.inf, 0.0, 1e300])
    )
    assert np.all(values[:3] == DIVERGED_COST) and values[3] == DIVERGED_COST


def test_tol_judges_only_a_wholly_feasible_population() -> None:
    plain = np.array([1.0, 2.0, DIVERGED_COST])
    np.testing.assert_array_equal(judged_by_tol(plain), plain)  # no limits: as before
    assert judged_by_tol(np.array([1.0, 1.0, INFEASIBLE_BASE * 1.5])).size == 0
