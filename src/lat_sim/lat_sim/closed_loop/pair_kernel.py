"""The closed loop (paper eq. 10) and J (eq. 11) of one candidate on one section: the
scalar reference form of the fast evaluator's kernel.

One (candidate, section) pair per call, the plan of every step by
:func:`lat_planner.structured_qp.plan_bounded` (bounds) or
:func:`lat_planner.structured_qp.riccati_gains` (none), from the
reference-switched state (eq. 8-9), warm-started with the previous step's
active set shifted by one step. :mod:`lat_sim.closed_loop.block_kernel` (the
vectorised kernel the evaluator runs) must give its J to 1e-12 relative; tests
compare the two, and ``FastEvaluator.evaluate_population(..., kernel="pair")``
runs this one.
"""

# What this file compiles in from other files (test/test_numba_cache_keys.py):
# numba cache key: 92ce5e0e1de138be

from __future__ import annotations

import math

import numpy as np
from lat_planner.structured_qp import (
    GAIN_COLUMNS,
    WORK_ROWS,
    plan_bounded,
    riccati_gains,
)
from lat_planner.vehicle_model import step_model
from numba import njit, prange

# Status of a (candidate, section) pair after the kernel.
OK = 0
ACTIVE_SET_FAILED = 1  # recomputed by the reference evaluator
NOT_FINITE = 2  # the closed loop diverged: cost is +inf

# Columns of the ride sums (lat_sim.closed_loop.ride_limits.RIDE_SUMS names them).
_SQ_ALAT, _MAX_ALAT, _SQ_JLAT, _MAX_JLAT, _MAX_D, _OUTSIDE = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def add_ride_row(ride, p, s, x0, x2, x3, v, v_next, ts, offset_limit):
    """Row k's driving dynamics (lat_sim.closed_loop.driving_dynamics, same operations)
    into ``ride[p, s]``: a_lat = v^2 kappa, j_lat = 2 v a kappa + v^2 kappa_dot with
    a = (v_{k+1} - v_k) / Ts, the offset d."""
    a = (v_next - v) / ts
    vv = v * v
    a_lat = vv * x2
    j_lat = 2.0 * v * a * x2 + vv * x3
    ride[p, s, _SQ_ALAT] += a_lat * a_lat
    ride[p, s, _MAX_ALAT] = max(ride[p, s, _MAX_ALAT], abs(a_lat))
    ride[p, s, _SQ_JLAT] += j_lat * j_lat
    ride[p, s, _MAX_JLAT] = max(ride[p, s, _MAX_JLAT], abs(j_lat))
    ride[p, s, _MAX_D] = max(ride[p, s, _MAX_D], abs(x0))
    if abs(x0) > offset_limit:
        ride[p, s, _OUTSIDE] += 1.0


@njit(cache=True)
def simulate_pair(
    cfp, dq, start, stop, x_init, ts, lo, hi, v_plan, ref_plan, delta_d, v_sim, ref_true, counts,
    breakpoints, log_weights, first_row, ride, p, s, offset_limit,
):  # fmt: skip
    """J of one candidate on one section (eq. 10-11); returns (J, status).

    J sums the rows ``k >= start + first_row`` (``--settle``: the loop runs the rows
    before, J leaves them out). ``ride``: None (compiled without it: numba prunes the
    branches on an argument that is None), or (P, S, 6) ride sums; row k of the
    driving dynamics (k = first_row..M-2) is added to ``ride[p, s]``, with
    ``offset_limit`` (m) for the count outside the band.

    ``counts[0]`` receives the number of steps whose plan has an active
    bound, ``counts[1]`` the number of Riccati passes. With K > 0
    ``breakpoints`` (K,) and ``log_weights`` (4, K) the state weights follow a
    speed schedule (``lat_planner.weights.SpeedScheduledCFP``: at each horizon
    step ``exp(interp(v_tau, breakpoints, log w))``, tau = N at step N-1's speed)
    and ``cfp[:4]`` is not used.
    """
    n = v_plan.shape[1]
    w0, w1, w2, w3, r, beta = cfp[0], cfp[1], cfp[2], cfp[3], cfp[4], cfp[5]
    scheduled = breakpoints.shape[0] > 0
    wq = np.empty((n + 1 if scheduled else 0, 4))
    q0, q1, q2, q3, qr = dq[0], dq[1], dq[2], dq[3], dq[4]
    bounded = lo > -np.inf or hi < np.inf
    gains = np.empty((n, GAIN_COLUMNS))
    fixed = np.zeros(n, dtype=np.int8)
    u_fixed = np.zeros(n)
    u = np.empty(n)
    work = np.empty((WORK_ROWS, n))
    xk = np.empty(4)
    x0, x1, x2, x3 = x_init[0], x_init[1], x_init[2], x_init[3]
    cost = 0.0
    constrained = 0
    passes = 0
    status = OK
    counted_from = start + first_row
    for k in range(start, stop):
        counted = k >= counted_from
        # Stage cost of row k against the true centreline (eq. 11).
        if counted:
            e1 = x1 - ref_true[k, 0]
            e2 = x2 - ref_true[k, 1]
            e3 = x3 - ref_true[k, 2]
            cost += q0 * x0 * x0 + q1 * e1 * e1 + q2 * e2 * e2 + q3 * e3 * e3
        if k == stop - 1:
            break  # the last row has a state but no input
        if ride is not None:
            if counted:
                add_ride_row(ride, p, s, x0, x2, x3, v_sim[k], v_sim[k + 1], ts, offset_limit)
        if not (math.isfinite(cost) and math.isfinite(x0 + x1 + x2 + x3)):
            status = NOT_FINITE
            break
        v_row = v_plan[k]
        ref_row = ref_plan[k]
        if scheduled:
            # A prepared section's horizons slide along one speed profile (v_plan[k+1, tau]
            # = v_plan[k, tau+1]): then the rows of the step before move up by one and
            # only the last one is new (the same numbers as computing every row).
            first = 0
            if k > start:
                first = n - 1
                for tau in range(n - 1):
                    if v_row[tau] != v_plan[k - 1, tau + 1]:
                        first = 0
                        break
                if first > 0:
                    for tau in range(n - 1):
                        for j in range(4):
                            wq[tau, j] = wq[tau + 1, j]
            for tau in range(first, n):
                for j in range(4):
                    wq[tau, j] = math.exp(np.interp(v_row[tau], breakpoints, log_weights[j]))
            for j in range(4):  # tau = N has the speed of step N-1
                wq[n, j] = wq[n - 1, j]
        # Reference switch (eq. 8): plan from the state relative to the estimate.
        xk[0] = x0 + delta_d[k]
        xk[1] = x1
        xk[2] = x2
        xk[3] = x3
        if bounded:
            its = plan_bounded(
                v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, xk, u, fixed,
                u_fixed, gains, work,
            )  # fmt: skip
            if its < 0:
                status = ACTIVE_SET_FAILED
                break
            passes += its
            # The reference clips the solver's plan to the box (mpc.plan_step).
            u0 = min(max(u[0], lo), hi)
            active = fixed[0] != 0
            # Warm start of the next step: this active set, one step on.
            for tau in range(n - 1):
                fixed[tau] = fixed[tau + 1]
                u_fixed[tau] = u_fixed[tau + 1]
                active = active or fixed[tau] != 0
            fixed[n - 1] = 0
            if active:
                constrained += 1
        else:
            riccati_gains(v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains)
            passes += 1
            g = gains[0]
            u0 = g[4] - (g[0] * xk[0] + g[1] * x1 + g[2] * x2 + g[3] * x3)
        if counted:
            cost += qr * u0 * u0
        # Simulation step along the true centreline (eq. 10).
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_sim[k], ts)
        y0 = x0 + a01 * x1 + a02 * x2 + a03 * x3 + B0 * u0 + D0 * ref_true[k, 0]
        y1 = x1 + a12 * x2 + a13 * x3 + B1 * u0
        y2 = x2 + a23 * x3 + B2 * u0
        y3 = x3 + B3 * u0
        x0, x1, x2, x3 = y0, y1, y2, y3
    counts[0] = constrained
    counts[1] = passes
    if status == OK and not math.isfinite(cost):
        status = NOT_FINITE
    return cost, status


@njit(cache=True, parallel=True)
def population_kernel_pairs(
    cfps, dq, order, offsets, x_init, ts, lo, hi, v_plan, ref_plan, delta_d, v_sim, ref_true,
    costs, status, counts, breakpoints, log_weights, first_rows, ride, offset_limit,
):  # fmt: skip
    """All (candidate, section) pairs in ``order`` (longest first), in parallel;
    ``log_weights`` (P, 4, K) the candidates' schedules (K = 0: constant weights);
    ``first_rows`` (S,) the rows J leaves out per section; ``ride`` None or the
    (P, S, 6) ride sums, zeroed by the caller (:func:`simulate_pair`)."""
    n_sections = offsets.shape[0] - 1
    for i in prange(order.shape[0]):
        pair = order[i]
        p = pair // n_sections
        s = pair % n_sections
        cost, st = simulate_pair(
            cfps[p], dq, offsets[s], offsets[s + 1], x_init[s], ts[s], lo[s], hi[s],
            v_plan, ref_plan, delta_d, v_sim, ref_true, counts[p, s], breakpoints,
            log_weights[p], first_rows[s], ride, p, s, offset_limit,
        )  # fmt: skip
        costs[p, s] = cost
        status[p, s] = st
