"""A faster exact solver for the condensed box QP: the active-set step without OSQP.

:class:`~lat_planner.qp_solver.OsqpSolver` uses OSQP only to guess the
active set and then returns the exact KKT point of
:func:`~lat_planner.qp_solver.polish_active_set`. This solver starts the
same active-set step from the clipped unconstrained minimiser instead, and
calls OSQP only if that step finds no consistent active set.

Why the answers are the same: the QP is strictly convex, so its minimiser
and (away from degenerate corners, an input exactly on a bound with a zero
multiplier) its active set are unique; both solvers end in the same active
set and then compute the same least-squares solve on the same data, so the
inputs agree bit for bit. Without finite bounds (the prepared sample bags)
nothing can be active and both are one and the same ``lstsq`` call, always
bit-identical. At a degenerate corner the two may pick different but equally
optimal active sets; their inputs then differ by rounding only (checked
against OSQP to 1e-12 in the tests).
"""

from __future__ import annotations

import time

import numpy as np

from lat_planner.qp import CondensedQP
from lat_planner.qp_solver import SOLVED, OsqpSolver, QPSolution, polish_active_set


class ActiveSetSolver:
    """Exact box-QP solution by the primal-dual active-set step; OSQP as fallback."""

    def __init__(self, fallback: OsqpSolver | None = None) -> None:
        self.fallback = fallback or OsqpSolver()

    def solve(self, qp: CondensedQP) -> QPSolution:
        n = qp.gradient.shape[0]
        start = time.perf_counter()
        if not (np.all(np.isfinite(qp.root)) and np.all(np.isfinite(qp.target))):
            return QPSolution(np.full(n, np.nan), "non-finite QP data", 0, 0.0, "not run")
        if np.any(np.isfinite(qp.lower)) or np.any(np.isfinite(qp.upper)):
            guess = np.asarray(np.linalg.lstsq(qp.root, qp.target, rcond=None)[0], dtype=np.float64)
        else:
            guess = np.zeros(n)  # no bound can be active: the guess does not matter
        try:
            exact = polish_active_set(qp, guess)
        except np.linalg.LinAlgError:
            exact = None
        if exact is None:
            return self.fallback.solve(qp)
        return QPSolution(exact, SOLVED, 0, time.perf_counter() - start, "active set")
