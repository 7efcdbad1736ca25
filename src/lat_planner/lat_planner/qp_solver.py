"""Solvers for the condensed box-constrained QP, behind one small interface."""

from __future__ import annotations

import functools
import time
from typing import NamedTuple, Protocol

import numpy as np
import osqp
import scipy.sparse as sparse
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

from lat_planner.qp import CondensedQP

SOLVED = "solved"


class QPSolution(NamedTuple):
    inputs: NDArray[np.float64]
    status: str  # SOLVED when ``inputs`` satisfy the KKT conditions
    iterations: int
    solve_time_s: float
    solver_status: str = SOLVED  # what the underlying solver itself reported


class QPSolver(Protocol):
    def solve(self, qp: CondensedQP) -> QPSolution: ...


# Why these settings: the planner's inputs feed a closed loop whose cost must
# match an exact solution to 1e-6 relative, so the inputs must be exact, not
# merely ADMM-accurate. OSQP's task here is to find the active set (which
# inputs sit on a bound); the solution is then made exact by solving the KKT
# system of that active set directly (`polish_active_set`). OSQP's own
# polishing is off because it is skipped when no bound is active (printing a
# message on stdout) and is regularised by `delta`. The tolerances are tight
# enough that the active set is right at termination, scaling stays on (the
# weights span 16 orders of magnitude; we also pre-scale to a unit diagonal),
# and warm starting is off so that every solve depends on its own data only:
# replays are then reproducible whatever was solved before.
OSQP_SETTINGS: dict[str, float | int | bool] = {
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "eps_prim_inf": 1e-12,
    "eps_dual_inf": 1e-12,
    "max_iter": 20_000,
    "polishing": False,
    "warm_starting": False,
    "scaling": 10,
    "adaptive_rho": True,
    "verbose": False,
}

# OSQP outcomes whose iterate is close enough to try the exact active-set step.
POLISHABLE_STATUSES = (SOLVED, "solved inaccurate", "maximum iterations reached")

# Relative tolerance of the KKT checks of the exact active-set solution.
KKT_TOLERANCE = 1e-9


def polish_active_set(
    qp: CondensedQP, initial: NDArray[np.float64], max_changes: int | None = None
) -> NDArray[np.float64] | None:
    """The exact minimiser of ``u' H u + 2 g' u`` on the box, from a close guess.

    Fixes the inputs the guess puts on a bound, solves the remaining ones from
    the reduced problem (least squares on the square-root form, QR-accurate
    where H itself would lose half the digits), and checks the KKT conditions: free
    inputs inside the box, bound inputs pushed outwards by the gradient. A
    violated condition moves that input between the sets (primal-dual active
    set step) and the system is solved again. Returns None if no consistent
    active set is found within ``max_changes`` rounds.
    """
    n = qp.gradient.shape[0]
    lower, upper = qp.lower, qp.upper
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    at_lower = np.isfinite(lower) & (initial <= lower + 1e-7 * span)
    at_upper = np.isfinite(upper) & (initial >= upper - 1e-7 * span)
    for _ in range(max_changes if max_changes is not None else 2 * n + 2):
        free = ~(at_lower | at_upper)
        u = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
        if free.any():
            rhs = qp.target - qp.root[:, ~free] @ u[~free]
            u[free] = np.linalg.lstsq(qp.root[:, free], rhs, rcond=None)[0]
        residual = qp.root @ u - qp.target
        gradient = qp.root.T @ residual  # half the gradient of the objective
        # Scale of the rounding error of that gradient, entry by entry.
        grad_scale = np.abs(qp.root).T @ (np.abs(qp.root) @ np.abs(u) + np.abs(qp.target))
        slack = KKT_TOLERANCE * span
        leaves_low = free & (u < lower - slack)
        leaves_high = free & (u > upper + slack)
        releases_low = at_lower & (gradient < -KKT_TOLERANCE * grad_scale)
        releases_high = at_upper & (gradient > KKT_TOLERANCE * grad_scale)
        if not (leaves_low.any() or leaves_high.any() or releases_low.any() or releases_high.any()):
            return np.clip(u, lower, upper)
        at_lower = (at_lower & ~releases_low) | leaves_low
        at_upper = (at_upper & ~releases_high) | leaves_high
    return None


def bounded_least_squares(qp: CondensedQP) -> tuple[NDArray[np.float64], bool]:
    """The box QP in square-root form ``min ||root u - target||^2``, solved by BVLS.

    Returns the solution and whether BVLS converged (False: iteration limit).
    """
    result = lsq_linear(
        qp.root, qp.target, bounds=(qp.lower, qp.upper), method="bvls", tol=1e-15, lsmr_tol=None
    )
    return np.asarray(result.x, dtype=np.float64), bool(result.status >= 1)


@functools.cache
def osqp_algebra() -> str:
    """OSQP's default linear-algebra backend, looked up once. ``osqp.OSQP()`` without an
    ``algebra`` looks it up on every construction by importing the optional backends
    first (``osqp_cuda``, ``osqp_mkl``): where they are absent, two failed imports, each a
    search of ``sys.path``, per planning step (a fifth of a closed loop's time)."""
    algebra: str = osqp.default_algebra()
    return algebra


@functools.cache
def _upper_triangle_pattern(
    n: int,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.int32], NDArray[np.int32]]:
    """Every entry of the upper triangle of an ``n`` by ``n`` matrix in column-major
    (CSC) order: rows, columns, and the CSC row indices and column pointers."""
    rows, cols = np.triu_indices(n)
    order = np.lexsort((rows, cols))
    rows, cols = rows[order], cols[order]
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int32)
    return rows, cols, rows.astype(np.int32), indptr


class OsqpSolver:
    """OSQP on the Jacobi-scaled QP, then the exact active-set solution.

    OSQP solves ``min 1/2 y' P y + q' y``, ``l <= y <= u`` with ``u = s * y``,
    ``s = 1 / sqrt(diag H)``, ``P = 2 S H S``, ``q = 2 S g``.
    """

    def __init__(self, **settings: float | int | bool) -> None:
        self.settings = {**OSQP_SETTINGS, **settings}

    def solve(self, qp: CondensedQP) -> QPSolution:
        n = qp.gradient.shape[0]
        scale = 1.0 / np.sqrt(np.diag(qp.hessian))
        scaled_hessian = qp.hessian * scale[:, None] * scale[None, :]
        # Keep every upper-triangular entry (also exact zeros) so the pattern
        # is the same for every problem of this size.
        rows, cols, indices, indptr = _upper_triangle_pattern(n)
        hessian = sparse.csc_matrix(
            (2.0 * scaled_hessian[rows, cols], indices, indptr), shape=(n, n)
        )
        start = time.perf_counter()
        if not (np.all(np.isfinite(qp.hessian)) and np.all(np.isfinite(qp.gradient))):
            return QPSolution(np.full(n, np.nan), "non-finite QP data", 0, 0.0, "not run")
        solver = osqp.OSQP(algebra=osqp_algebra())
        try:
            solver.setup(
                hessian,
                2.0 * scale * qp.gradient,
                sparse.identity(n, format="csc"),
                qp.lower / scale,
                qp.upper / scale,
                **self.settings,
            )
            result = solver.solve(raise_error=False)
        except (ValueError, osqp.OSQPException) as err:
            status = f"OSQP setup failed: {err}"
            return QPSolution(np.full(n, np.nan), status, 0, time.perf_counter() - start, status)
        osqp_status = str(result.info.status)
        status = osqp_status
        inputs = np.asarray(result.x, dtype=np.float64) * scale
        # On badly conditioned problems (weights far apart) ADMM may stop at
        # its iteration limit close to, but not at, the optimum; the exact
        # active-set step decides: only a KKT-verified point counts as solved.
        if osqp_status in POLISHABLE_STATUSES and np.all(np.isfinite(inputs)):
            try:
                exact = polish_active_set(qp, inputs)
            except np.linalg.LinAlgError:
                exact = None
            if exact is None:
                # The active-set step can cycle when most inputs saturate
                # (bang-bang plans); bounded least squares on the square-root
                # form is exact there, and the KKT check runs on its answer.
                # At condition numbers near 1/eps the KKT check itself is
                # below rounding; BVLS's own converged optimum then stands.
                try:
                    bvls, converged = bounded_least_squares(qp)
                    exact = polish_active_set(qp, bvls)
                    if exact is None and converged and np.all(np.isfinite(bvls)):
                        exact = bvls
                except (np.linalg.LinAlgError, ValueError):
                    exact = None
            if exact is not None:
                inputs, status = exact, SOLVED
            elif osqp_status == SOLVED:
                status = "solved, but no KKT point near the solution"
        elapsed = time.perf_counter() - start
        return QPSolution(inputs, status, int(result.info.iter), elapsed, osqp_status)


class DenseUnconstrainedSolver:
    """Exact solution ``u = -H^-1 g`` of the QP without bounds (for checks)."""

    def solve(self, qp: CondensedQP) -> QPSolution:
        start = time.perf_counter()
        inputs = np.asarray(np.linalg.solve(qp.hessian, -qp.gradient), dtype=np.float64)
        return QPSolution(inputs, SOLVED, 0, time.perf_counter() - start)
