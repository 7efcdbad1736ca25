"""The closed loop (paper eq. 10) and J (eq. 11) of a block of candidates on one section.

The fast evaluator's kernel. A work item is one section and one block of
``lat_sim.closed_loop.structured_qp_block.BLOCK`` candidates; the block advances
through the section step by step, all lanes together, so the section's
arrays (about 1 KB per step: planned speeds and estimated references) are
read once per block instead of once per candidate. Per step: the stage cost
(eq. 11), the reference switch ``x_k^(k) = x_k + [Delta_d_k, 0, 0, 0]``
(eq. 8), the plans (eq. 3) of all lanes by the vectorised Riccati recursion,
bounded sections by the vectorised primal-dual active set that stays exact per
lane, and the simulation step along the true centreline (eq. 10). The lane
loops have no branches, so they vectorise like the planner's.

Each lane computes what :func:`lat_sim.closed_loop.pair_kernel.simulate_pair`
computes for its candidate, operation for operation (bit for bit on this
compiler; tests hold 1e-12 relative). A lane whose closed loop diverges (or,
never seen, whose active-set method fails) is marked, its state reset to zero
so that the rest of the block computes with ordinary numbers, and its status
reported; the block stops when no lane is left. Each work item writes only its
own cells, so the result does not depend on the threads' schedule.
"""

# What this file compiles in from other files (test/test_numba_cache_keys.py):
# numba cache key: fcca6343de397758

from __future__ import annotations

import math

import numpy as np
from lat_planner.vehicle_model import step_model
from numba import njit, prange

from lat_sim.closed_loop.pair_kernel import ACTIVE_SET_FAILED, NOT_FINITE, OK, add_ride_row
from lat_sim.closed_loop.structured_qp_block import (
    BLOCK,
    FIX,
    U_FIRST,
    UFIX,
    X0,
    X1,
    X2,
    X3,
    U,
    bounded_scratch,
    first_input_block,
    lane_buffers,
    plan_bounded_block,
    set_weights,
)

# Rows of the closed-loop lane array: simulated state, J so far, first input, flags.
_XS0, _XS1, _XS2, _XS3, _COST, _U0, _ALIVE, _ACTIVE = 0, 1, 2, 3, 4, 5, 6, 7
_SIM_ROWS = 8


@njit(cache=True, error_model="numpy")
def _retire(sim, j):
    """Lane j leaves the block: zero state, so the rest computes with ordinary numbers."""
    L = BLOCK
    sim[_ALIVE * L + j] = 0.0
    sim[_XS0 * L + j] = 0.0
    sim[_XS1 * L + j] = 0.0
    sim[_XS2 * L + j] = 0.0
    sim[_XS3 * L + j] = 0.0


@njit(cache=True, error_model="numpy")
def simulate_block(
    buf, taus, rows, dq, start, stop, x_init, ts, lo, hi, v_plan, ref_plan, delta_d, v_sim,
    ref_true, costs, status, counts, first_row, ride, first, s, offset_limit,
):  # fmt: skip
    """J (eq. 10-11) of the BLOCK candidates whose weights ``buf`` holds, on the section
    of rows ``start..stop-1``: into ``costs[j]``, ``status[j]`` (pair_kernel's codes)
    and ``counts[j]`` (steps with an active bound, Riccati passes as the scalar
    kernel counts them). J and the ride sums count the rows from ``start + first_row``
    on; ``ride`` is None (pruned at compile time) or the (P, S, 6) ride sums, lane j
    adding into ``ride[first + j, s]`` (as :func:`~lat_sim.closed_loop.pair_kernel.
    simulate_pair` does)."""
    L = BLOCK
    n = v_plan.shape[1]
    q0, q1, q2, q3, qr = dq[0], dq[1], dq[2], dq[3], dq[4]
    bounded = lo > -np.inf or hi < np.inf
    sim = np.zeros(_SIM_ROWS * L)
    pending = np.zeros(L, dtype=np.int64)
    lane_passes = np.zeros(L, dtype=np.int64)
    constrained = np.zeros(L, dtype=np.int64)
    passes = np.zeros(L, dtype=np.int64)
    scratch = bounded_scratch(n)
    for j in range(L):
        sim[_XS0 * L + j] = x_init[0]
        sim[_XS1 * L + j] = x_init[1]
        sim[_XS2 * L + j] = x_init[2]
        sim[_XS3 * L + j] = x_init[3]
        sim[_ALIVE * L + j] = 1.0
        status[j] = OK
    # The first step's plan starts from an empty working set.
    taus[:, :] = 0.0
    first_plan = taus[0]
    counted_from = start + first_row
    for k in range(start, stop):
        # Stage cost of row k against the true centreline (eq. 11).
        rt0 = ref_true[k, 0]
        rt1 = ref_true[k, 1]
        rt2 = ref_true[k, 2]
        if k >= counted_from:
            for j in range(L):
                x0 = sim[_XS0 * L + j]
                e1 = sim[_XS1 * L + j] - rt0
                e2 = sim[_XS2 * L + j] - rt1
                e3 = sim[_XS3 * L + j] - rt2
                sim[_COST * L + j] += q0 * x0 * x0 + q1 * e1 * e1 + q2 * e2 * e2 + q3 * e3 * e3
        if k == stop - 1:
            break  # the last row has a state but no input
        if ride is not None:
            if k >= counted_from:
                for j in range(L):
                    add_ride_row(
                        ride, first + j, s, sim[_XS0 * L + j], sim[_XS2 * L + j],
                        sim[_XS3 * L + j], v_sim[k], v_sim[k + 1], ts, offset_limit,
                    )  # fmt: skip
        left = 0
        for j in range(L):
            if sim[_ALIVE * L + j] != 0.0:
                total = (
                    sim[_XS0 * L + j] + sim[_XS1 * L + j] + sim[_XS2 * L + j] + sim[_XS3 * L + j]
                )
                if math.isfinite(sim[_COST * L + j]) and math.isfinite(total):
                    left += 1
                else:
                    status[j] = NOT_FINITE
                    _retire(sim, j)
        if left == 0:
            break
        v_row = v_plan[k]
        ref_row = ref_plan[k]
        # Reference switch (eq. 8): plan from the state relative to the estimate.
        dd = delta_d[k]
        for j in range(L):
            buf[X0 * L + j] = sim[_XS0 * L + j] + dd
            buf[X1 * L + j] = sim[_XS1 * L + j]
            buf[X2 * L + j] = sim[_XS2 * L + j]
            buf[X3 * L + j] = sim[_XS3 * L + j]
        if bounded:
            for j in range(L):
                pending[j] = 1 if sim[_ALIVE * L + j] != 0.0 else 0
            plan_bounded_block(
                v_row, ref_row, ts, lo, hi, buf, taus, rows, pending, lane_passes, scratch
            )
            for j in range(L):
                if sim[_ALIVE * L + j] != 0.0:
                    if lane_passes[j] < 0:
                        status[j] = ACTIVE_SET_FAILED
                        _retire(sim, j)
                    else:
                        passes[j] += lane_passes[j]
            # The reference clips the solver's plan to the box (mpc.plan_step); the
            # next step starts from this active set, one step on.
            for j in range(L):
                sim[_U0 * L + j] = min(max(first_plan[U * L + j], lo), hi)
                sim[_ACTIVE * L + j] = 1.0 if first_plan[FIX * L + j] != 0.0 else 0.0
            for tau in range(n - 1):
                gt = taus[tau]
                gn = taus[tau + 1]
                for j in range(L):
                    fx = gn[FIX * L + j]
                    gt[FIX * L + j] = fx
                    gt[UFIX * L + j] = gn[UFIX * L + j]
                    if fx != 0.0:
                        sim[_ACTIVE * L + j] = 1.0
            last = taus[n - 1]
            for j in range(L):
                last[FIX * L + j] = 0.0
                if sim[_ACTIVE * L + j] != 0.0 and sim[_ALIVE * L + j] != 0.0:
                    constrained[j] += 1
        else:
            first_input_block(v_row, ref_row, ts, buf)
            for j in range(L):
                sim[_U0 * L + j] = buf[U_FIRST * L + j]
                passes[j] += 1 if sim[_ALIVE * L + j] != 0.0 else 0
        # J's input term and the simulation step along the true centreline (eq. 10-11).
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_sim[k], ts)
        dz = D0 * rt0
        # Before the settled rows the input term is 0 (the lane loop stays branch-free).
        qr_k = qr if k >= counted_from else 0.0
        for j in range(L):
            u0 = sim[_U0 * L + j]
            sim[_COST * L + j] += qr_k * u0 * u0
            x0 = sim[_XS0 * L + j]
            x1 = sim[_XS1 * L + j]
            x2 = sim[_XS2 * L + j]
            x3 = sim[_XS3 * L + j]
            sim[_XS0 * L + j] = x0 + a01 * x1 + a02 * x2 + a03 * x3 + B0 * u0 + dz
            sim[_XS1 * L + j] = x1 + a12 * x2 + a13 * x3 + B1 * u0
            sim[_XS2 * L + j] = x2 + a23 * x3 + B2 * u0
            sim[_XS3 * L + j] = x3 + B3 * u0
    for j in range(L):
        cost = sim[_COST * L + j]
        costs[j] = cost
        if status[j] == OK and not math.isfinite(cost):
            status[j] = NOT_FINITE
        counts[j, 0] = constrained[j]
        counts[j, 1] = passes[j]


@njit(cache=True, parallel=True, error_model="numpy")
def population_kernel_blocks(
    cfps, dq, item_section, item_block, offsets, x_init, ts, lo, hi, v_plan, ref_plan,
    delta_d, v_sim, ref_true, costs, status, counts, first_rows, ride, offset_limit,
):  # fmt: skip
    """All (section, candidate block) work items in the given order (longest section
    first, so the threads finish together), in parallel. ``cfps`` (B * BLOCK, 6) is
    the population padded to whole blocks; the outputs are (B * BLOCK, S);
    ``first_rows`` (S,) the rows J leaves out per section, ``ride`` None or the
    (B * BLOCK, S, 6) ride sums, zeroed by the caller."""
    n = v_plan.shape[1]
    for i in prange(item_section.shape[0]):
        s = item_section[i]
        first = item_block[i] * BLOCK
        buf, taus, rows = lane_buffers(n)
        set_weights(buf, cfps[first : first + BLOCK])
        cost = np.empty(BLOCK)
        st = np.empty(BLOCK, dtype=np.int64)
        cnt = np.empty((BLOCK, 2), dtype=np.int64)
        simulate_block(
            buf, taus, rows, dq, offsets[s], offsets[s + 1], x_init[s], ts[s], lo[s], hi[s],
            v_plan, ref_plan, delta_d, v_sim, ref_true, cost, st, cnt, first_rows[s], ride,
            first, s, offset_limit,
        )  # fmt: skip
        for j in range(BLOCK):
            costs[first + j, s] = cost[j]
            status[first + j, s] = st[j]
            counts[first + j, s, 0] = cnt[j, 0]
            counts[first + j, s, 1] = cnt[j, 1]
