"""Deb's feasibility rules for a search with limits, as one scalar per candidate (issue 23).

With ``--limit`` a candidate has its cost J and its total relative violation
``v = sum_i max(0, figure_i / limit_i - 1)`` (:func:`lat_sim.closed_loop.ride_limits.
total_violation`). Deb's rules (K. Deb, "An efficient constraint handling method for
genetic algorithms", CMAME 186, 2000) order two candidates so that

1. a feasible one (v = 0) beats an infeasible one,
2. of two feasible ones the lower J wins,
3. of two infeasible ones the smaller v wins.

Both searches compare candidates only through one scalar each (DE's greedy selection
trial vs. target, CMA-ES's ranking), so the rules are mapped onto a scalar that orders
exactly as they do::

    value = J                               feasible (v = 0)
    value = INFEASIBLE_BASE * (1 + v)       infeasible

with ``INFEASIBLE_BASE = 1e150`` above every feasible J (a finite J >= 1e150 is treated
as diverged) and the diverged candidates (J or a figure not finite) above all, at the
largest float (:data:`DIVERGED_COST`). The map is a fixed function of (J, v): it does
not depend on the population or the generation, so a resumed search sees the same
numbers as the uninterrupted one, the checkpoint needs nothing new (scipy's solver
state already holds the population's values) and the history's ``best_cost`` reads as
J while a feasible candidate exists. ``1 + v`` keeps v's relative resolution (1e-16).

scipy's ``differential_evolution(constraints=NonlinearConstraint(...))`` implements
Lampinen's version of the same rules, but it calls the constraint function apart from
the objective (the closed loops would run twice per candidate, or behind a cache keyed
by candidate), keeps ``feasible`` / ``constraint_violation`` arrays that the exact
resume (:mod:`lat_tuner.search.scipy_de_state`) would have to capture as well, and
CMA-ES has nothing like it; one scalar serves both searches the same way.

``--tol`` judges the feasible candidates' J only (:func:`judged_by_tol`), never the
ranking values of infeasible ones (``1e150 (1 + v)`` is no cost), and only once the whole
population is feasible: a population with an infeasible member has not converged (judged
on its few feasible members it would stop at once, measured: after one generation with
one feasible member on the sample bags).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

INFEASIBLE_BASE = 1e150
# What a diverged candidate costs the search: merely bad, not an error of the search.
DIVERGED_COST = float(np.finfo(np.float64).max)


def ranking_values(
    costs: NDArray[np.float64], violations: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The scalar of each candidate that orders as Deb's rules (module docstring)."""
    costs = np.asarray(costs, dtype=np.float64)
    violations = np.asarray(violations, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        values = np.where(violations > 0.0, INFEASIBLE_BASE * (1.0 + violations), costs)
        usable = np.isfinite(costs) & (costs < INFEASIBLE_BASE) & np.isfinite(values)
    return np.where(usable, values, DIVERGED_COST)


def feasible_values(values: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which ranking values (or plain costs) are of feasible candidates."""
    return np.asarray(values) < INFEASIBLE_BASE


def violation_of(value: float) -> float:
    """The total relative violation an infeasible candidate's ranking value stands for."""
    return value / INFEASIBLE_BASE - 1.0 if INFEASIBLE_BASE <= value < DIVERGED_COST else 0.0


def judged_by_tol(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """The values ``--tol`` judges: all of them when none is infeasible (diverged ones stay,
    so a search without limits, which has no infeasible value, is judged as before), none
    (not converged) when one is."""
    values = np.asarray(values, dtype=np.float64)
    infeasible = (values >= INFEASIBLE_BASE) & (values < DIVERGED_COST)
    return values[:0] if np.any(infeasible) else values
