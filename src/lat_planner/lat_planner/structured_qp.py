"""The planning QP (paper eq. 3) solved by its structure: Riccati recursion + exact active set.

Compiled with numba; no ROS. With ``Q_tau = beta^tau diag(w)`` and
``R_tau = beta^tau w_kappa_ddot`` (eq. 5-6) the planning problem of one step
is a time-varying LQ tracking problem with the affine disturbance
``D_tau z_hat_tau`` (eq. 1 with the planned speeds and the estimated
``theta_ref``). Its optimal inputs are the affine feedback
``u_tau = -K_tau x_tau + f_tau`` of a backward Riccati recursion of the tail
value ``V_tau(x) = beta^tau (x' P_tau x - 2 s_tau' x + const)``; the factor
``beta^tau`` is taken out so that ``P_tau``, ``s_tau`` obey the discounted
recursion (no ``beta^N`` underflow for ``beta = 0.5``). Input bounds are
handled exactly: primal-dual active-set rounds from a guessed active set
(:func:`plan_bounded`), then, where they cycle, a dual active-set method
(:func:`solve_box_dual`, guarded by the primal one, :func:`solve_box`, which
terminates); every equality-constrained subproblem (some inputs fixed at a
bound) is one more Riccati pass (a fixed input adds its known ``B u`` to the
disturbance; a pass after a change at input tau redoes only steps tau..0,
:func:`riccati_gains_from`), and the Lagrange multipliers are the input gradients
``dJ_hat/du_tau = 2 beta^tau (R u_tau + B' (P_{tau+1} x_{tau+1} - s_{tau+1}))``.
The result is the unique KKT point, the one ``qp_solver.OsqpSolver`` returns.

This scalar form (one planning problem at a time) is the reference for any
faster kernel; the fast evaluator (``lat_sim.closed_loop.fast_evaluator``)
calls it at every closed-loop step.
"""

# What this file compiles in from other files (test/test_numba_cache_keys.py):
# numba cache key: 025ef681540648cc

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from lat_planner.vehicle_model import step_model

# Tolerances of the active-set method: a free input leaves the box only if it
# is outside by more than this fraction of the box width, a bound input is
# released only if its multiplier has the wrong sign by more than this
# fraction of its rounding scale. Both far below what moves J at 1e-6, and
# far above rounding, so the method cannot cycle on noise.
_BOX_TOL = 1e-12
_MULT_TOL = 1e-10
# Primal-dual active-set rounds before the dual method takes over.
_PDAS_ITERATIONS = 5
# Rows of the ``work`` array of the bounded solvers (N wide).
WORK_ROWS = 5
# Columns of the ``gains`` array (N wide): see :func:`riccati_gains_from`.
GAIN_COLUMNS = 24
# ``wq`` of constant weights (no rows): the kernels then read w0..w3.
NO_SCHEDULE = np.empty((0, 4))


@njit(cache=True, inline="always")
def box_tolerance(lo: float, hi: float) -> float:
    """How far a free input may lie outside [lo, hi] and still count as inside:
    _BOX_TOL of the box width (of 1 where a bound is infinite)."""
    span = hi - lo if math.isfinite(hi - lo) else 1.0
    return _BOX_TOL * span


@njit(cache=True)
def riccati_gains(v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains):
    """Backward Riccati recursion of one planning step (eq. 3 as LQ tracking), whole:
    :func:`riccati_gains_from` from tau = N-1."""
    riccati_gains_from(
        v_row.shape[0] - 1, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed,
        gains,
    )  # fmt: skip


@njit(cache=True)
def riccati_gains_from(top, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains):
    """Backward Riccati recursion of one planning step (eq. 3 as LQ tracking), from
    tau = ``top`` down to 0.

    ``v_row`` (N,) planned speeds, ``ref_row`` (N+1, 3) estimated
    ``[theta, kappa, kappa_dot]``; the state weights are ``w0..w3`` at every tau, or,
    if ``wq`` has rows (N+1, 4), ``wq[tau]`` at tau (a speed schedule; the decay
    beta^tau applies on top, as to constant weights); ``fixed[tau]`` nonzero fixes input tau at
    ``u_fixed[tau]`` (an active bound). Writes per tau into ``gains`` (N,
    :data:`GAIN_COLUMNS`): ``K`` (4), ``f`` (u = f - K x), ``b = beta P_{tau+1} B``
    (4) and ``beta B' s_{tau+1}`` -- these five give the input gradient -- and the
    value ``P_tau`` (upper triangle, 10) and ``s_tau`` (4).

    Why ``top``: the steps tau > top keep what ``gains`` holds, and the recursion
    starts from the value stored at ``top + 1``. An active-set method that
    changed the working set only at inputs <= top since its last pass needs no
    more (the recursion runs backward, so later steps do not see earlier
    inputs), and the numbers are those of a whole pass, bit for bit.
    """
    n = v_row.shape[0]
    scheduled = wq.shape[0] > 0
    if top >= n - 1:
        top = n - 1
        if scheduled:
            w0, w1, w2, w3 = wq[n, 0], wq[n, 1], wq[n, 2], wq[n, 3]
        # Terminal value: ||x - x_des_N||^2_W, x_des = [0, theta, kappa, kappa_dot] (eq. 4).
        p00, p01, p02, p03 = w0, 0.0, 0.0, 0.0
        p11, p12, p13 = w1, 0.0, 0.0
        p22, p23 = w2, 0.0
        p33 = w3
        s0 = 0.0
        s1 = w1 * ref_row[n, 0]
        s2 = w2 * ref_row[n, 1]
        s3 = w3 * ref_row[n, 2]
    else:
        v = gains[top + 1]
        p00, p01, p02, p03 = v[10], v[11], v[12], v[13]
        p11, p12, p13 = v[14], v[15], v[16]
        p22, p23 = v[17], v[18]
        p33 = v[19]
        s0, s1, s2, s3 = v[20], v[21], v[22], v[23]
    for tau in range(top, -1, -1):
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_row[tau], ts)
        dz = D0 * ref_row[tau, 0]  # D z_hat: only its first entry is nonzero
        # Next value, discounted: Pn = beta P_{tau+1}, sn = beta s_{tau+1}.
        n00 = beta * p00
        n01 = beta * p01
        n02 = beta * p02
        n03 = beta * p03
        n11 = beta * p11
        n12 = beta * p12
        n13 = beta * p13
        n22 = beta * p22
        n23 = beta * p23
        n33 = beta * p33
        m0 = beta * s0
        m1 = beta * s1
        m2 = beta * s2
        m3 = beta * s3
        b0 = n00 * B0 + n01 * B1 + n02 * B2 + n03 * B3
        b1 = n01 * B0 + n11 * B1 + n12 * B2 + n13 * B3
        b2 = n02 * B0 + n12 * B1 + n22 * B2 + n23 * B3
        b3 = n03 * B0 + n13 * B1 + n23 * B2 + n33 * B3
        bs = B0 * m0 + B1 * m1 + B2 * m2 + B3 * m3
        g = gains[tau]
        g[5] = b0
        g[6] = b1
        g[7] = b2
        g[8] = b3
        g[9] = bs
        # Free input: u = -(b'(A x + D z) - B' sn) / h, h = R + B' Pn B, and
        # Pt = Pn - b b' / h, e = sn - b (B' sn) / h - Pt D z. Input fixed at a
        # bound u_f: V_tau = stage + beta V_{tau+1}(A x + B u_f + D z), no
        # minimisation, so K = 0, f = u_f, Pt = Pn and e = sn - b u_f - Pn D z:
        # the free formulas with 1/h -> 0 and (B' sn) / h -> u_f. Written as one
        # formula with selects (no branch), as the block kernel computes it.
        hi = 1.0 / (r + B0 * b0 + B1 * b1 + B2 * b2 + B3 * b3)
        bound = fixed[tau] != 0
        hk = 0.0 if bound else hi
        mu = u_fixed[tau] if bound else bs * hi
        g[0] = b0 * hk
        g[1] = (a01 * b0 + b1) * hk
        g[2] = (a02 * b0 + a12 * b1 + b2) * hk
        g[3] = (a03 * b0 + a13 * b1 + a23 * b2 + b3) * hk
        g[4] = u_fixed[tau] if bound else (bs - b0 * dz) * hi
        t00 = n00 - b0 * b0 * hk
        t01 = n01 - b0 * b1 * hk
        t02 = n02 - b0 * b2 * hk
        t03 = n03 - b0 * b3 * hk
        t11 = n11 - b1 * b1 * hk
        t12 = n12 - b1 * b2 * hk
        t13 = n13 - b1 * b3 * hk
        t22 = n22 - b2 * b2 * hk
        t23 = n23 - b2 * b3 * hk
        t33 = n33 - b3 * b3 * hk
        e0 = m0 - b0 * mu - t00 * dz
        e1 = m1 - b1 * mu - t01 * dz
        e2 = m2 - b2 * mu - t02 * dz
        e3 = m3 - b3 * mu - t03 * dz
        # P_tau = W + A' Pt A via the columns c_j = Pt A[:, j] (A is unit upper
        # triangular); only the entries of c_j that the upper triangle needs.
        c10 = a01 * t00 + t01
        c11 = a01 * t01 + t11
        c20 = a02 * t00 + a12 * t01 + t02
        c21 = a02 * t01 + a12 * t11 + t12
        c22 = a02 * t02 + a12 * t12 + t22
        c30 = a03 * t00 + a13 * t01 + a23 * t02 + t03
        c31 = a03 * t01 + a13 * t11 + a23 * t12 + t13
        c32 = a03 * t02 + a13 * t12 + a23 * t22 + t23
        c33 = a03 * t03 + a13 * t13 + a23 * t23 + t33
        if scheduled:  # the stage weights of step tau
            w0, w1, w2, w3 = wq[tau, 0], wq[tau, 1], wq[tau, 2], wq[tau, 3]
        p00 = w0 + t00
        p01 = c10
        p02 = c20
        p03 = c30
        p11 = w1 + a01 * c10 + c11
        p12 = a01 * c20 + c21
        p13 = a01 * c30 + c31
        p22 = w2 + a02 * c20 + a12 * c21 + c22
        p23 = a02 * c30 + a12 * c31 + c32
        p33 = w3 + a03 * c30 + a13 * c31 + a23 * c32 + c33
        # s_tau = W x_des_tau + A' e.
        s0 = e0
        s1 = w1 * ref_row[tau, 0] + a01 * e0 + e1
        s2 = w2 * ref_row[tau, 1] + a02 * e0 + a12 * e1 + e2
        s3 = w3 * ref_row[tau, 2] + a03 * e0 + a13 * e1 + a23 * e2 + e3
        g[10] = p00
        g[11] = p01
        g[12] = p02
        g[13] = p03
        g[14] = p11
        g[15] = p12
        g[16] = p13
        g[17] = p22
        g[18] = p23
        g[19] = p33
        g[20] = s0
        g[21] = s1
        g[22] = s2
        g[23] = s3


@njit(cache=True)
def roll_out(v_row, ref_row, ts, r, beta, gains, x0, u, grad, grad_scale):
    """Planned inputs from ``x0`` with the gains of :func:`_riccati`, and the
    input gradients ``(1/2 beta^-tau) dJ_hat/du_tau`` with their rounding scale."""
    n = v_row.shape[0]
    x0_, x1, x2, x3 = x0[0], x0[1], x0[2], x0[3]
    for tau in range(n):
        g = gains[tau]
        ut = g[4] - (g[0] * x0_ + g[1] * x1 + g[2] * x2 + g[3] * x3)
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_row[tau], ts)
        y0 = x0_ + a01 * x1 + a02 * x2 + a03 * x3 + B0 * ut + D0 * ref_row[tau, 0]
        y1 = x1 + a12 * x2 + a13 * x3 + B1 * ut
        y2 = x2 + a23 * x3 + B2 * ut
        y3 = x3 + B3 * ut
        u[tau] = ut
        grad[tau] = r * ut + g[5] * y0 + g[6] * y1 + g[7] * y2 + g[8] * y3 - g[9]
        grad_scale[tau] = (
            abs(r * ut)
            + abs(g[5] * y0)
            + abs(g[6] * y1)
            + abs(g[7] * y2)
            + abs(g[8] * y3)
            + abs(g[9])
        )
        x0_, x1, x2, x3 = y0, y1, y2, y3


@njit(cache=True)
def solve_with_set(
    top, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains, x0, u, grad,
    scale,
):  # fmt: skip
    """One Riccati pass: the plan ``u`` of the working set ``fixed`` from ``x0``, with its
    input gradients and their rounding scale (:func:`riccati_gains_from` from ``top``,
    then :func:`roll_out`)."""
    riccati_gains_from(top, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains)
    roll_out(v_row, ref_row, ts, r, beta, gains, x0, u, grad, scale)


@njit(cache=True)
def solve_box(
    v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed, u_fixed, gains, work
):
    """Exact box-constrained plan (eq. 3 with bounds) by a primal active-set method.

    On entry ``u`` holds the plan of the working set ``fixed`` (its inputs at
    their bounds ``u_fixed``); free inputs outside the box are clipped and
    join the set, which makes a feasible start. Each iteration solves the
    equality-constrained subproblem (one Riccati pass) and either steps
    towards it until a free input hits a bound (which joins the set) or, at
    its optimum, releases the bound input with the most wrong-signed
    multiplier. Being a descent method on a strictly convex QP it cannot
    cycle (up to degenerate ties). Returns the number of passes, -1 if it
    did not converge; on success ``u`` is the solution.
    """
    n = v_row.shape[0]
    ueq = work[0]
    grad = work[1]
    scale = work[2]
    tol = box_tolerance(lo, hi)
    # Start: the given plan clipped, its clipped inputs added to the working set.
    for tau in range(n):
        if fixed[tau] != 0:
            u[tau] = u_fixed[tau]
        elif u[tau] < lo:
            fixed[tau] = -1
            u[tau] = lo
            u_fixed[tau] = lo
        elif u[tau] > hi:
            fixed[tau] = 1
            u[tau] = hi
            u_fixed[tau] = hi
    for it in range(4 * n + 10):
        solve_with_set(
            n - 1, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains,
            x0, ueq, grad, scale,
        )  # fmt: skip
        # Ratio test along u -> ueq for the free inputs.
        alpha = 1.0
        block = -1
        for tau in range(n):
            if fixed[tau] == 0:
                step = ueq[tau] - u[tau]
                if ueq[tau] > hi + tol and step > 0.0:
                    a = (hi - u[tau]) / step
                    if a < alpha:
                        alpha, block = a, tau
                elif ueq[tau] < lo - tol and step < 0.0:
                    a = (lo - u[tau]) / step
                    if a < alpha:
                        alpha, block = a, tau
        if block >= 0:
            alpha = max(alpha, 0.0)
            for tau in range(n):
                if fixed[tau] == 0:
                    u[tau] += alpha * (ueq[tau] - u[tau])
            bound = hi if ueq[block] > hi else lo
            fixed[block] = 1 if bound == hi else -1
            u[block] = bound
            u_fixed[block] = bound
            continue
        for tau in range(n):
            if fixed[tau] == 0:
                u[tau] = min(max(ueq[tau], lo), hi)
        # At the subproblem's optimum: release the bound input whose multiplier
        # most clearly has the wrong sign (weighted by beta^tau as in J_hat).
        worst = -1
        worst_value = 0.0
        weight = 1.0
        for tau in range(n):
            if fixed[tau] != 0:
                wrong = -grad[tau] if fixed[tau] < 0 else grad[tau]
                if wrong > _MULT_TOL * scale[tau] and wrong * weight > worst_value:
                    worst, worst_value = tau, wrong * weight
            weight *= beta
        if worst < 0:
            return it + 1
        fixed[worst] = 0
    return -1


@njit(cache=True, inline="always")
def dual_pass_limit(n: int) -> int:
    """Passes the dual method may take before the primal method goes on: 4 N + 10."""
    return 4 * n + 10


@njit(cache=True)
def solve_box_dual(
    v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed, u_fixed, gains, work,
    stored,
):  # fmt: skip
    """Exact box-constrained plan (eq. 3 with bounds) by a dual active-set method.

    The dual counterpart of :func:`solve_box` (after Goldfarb and Idnani): the
    working set stays *dual* feasible (every bound input's multiplier has the
    right sign) and the plan approaches the box. On entry ``u``, ``work[1]``
    and ``work[2]`` hold the plan, input gradients and their rounding scale of
    the working set ``fixed`` (the last primal-dual round's), and ``gains`` its
    Riccati recursion if ``stored`` (each pass then recomputes the recursion only
    from the last input whose bound changed, :func:`riccati_gains_from`). Bound inputs with
    a wrong-signed multiplier are released first (repeated until none is left:
    a dual-feasible start). Then, while a free input is outside the box, the
    most violated one is moved onto its bound: the plan and the multipliers
    are affine in that input's value, so the pass with it at the bound gives
    the whole path; if a multiplier of the set changes sign on the way, the
    plan stops there, that input is released, and the move goes on (a partial
    step). On bang-bang plans, where the primal-dual rounds cycle, this adds
    only the bounds the plan needs: a third of the passes the primal method
    takes from the same set (it walks the overshooting free inputs onto the
    box one pass at a time and releases them one by one). Each full step
    raises the dual objective, so the method terminates; with
    :func:`dual_pass_limit` passes as a guard (bang-bang plans whose switch point
    moves one input per two passes can need about N^2; 4 N + 10 is the best of
    the limits tried on the tuner's box, the primal method finishing the rest).
    Returns the number of passes, -1 if it did not finish (``u`` then holds
    the plan of ``fixed`` for the primal method to go on from); on success
    ``u`` is the solution.
    """
    n = v_row.shape[0]
    grad = work[1]
    scale = work[2]
    u_to = work[3]
    grad_to = work[4]
    scale_to = work[0]
    tol = box_tolerance(lo, hi)
    passes = 0
    limit = dual_pass_limit(n)
    # The last input changed since ``gains`` was computed (n - 1: all of it again).
    top = -1 if stored else n - 1
    # A dual-feasible start: release every wrong-signed bound, until none is left.
    while True:
        released = False
        for tau in range(n):
            if fixed[tau] != 0:
                wrong = -grad[tau] if fixed[tau] < 0 else grad[tau]
                if wrong > _MULT_TOL * scale[tau]:
                    fixed[tau] = 0
                    top = max(top, tau)
                    released = True
        if not released:
            break
        if passes == limit:
            return -1
        solve_with_set(
            top, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains, x0,
            u, grad, scale,
        )  # fmt: skip
        top = -1
        passes += 1
    while True:
        # The most violated free input, if any: otherwise u is the KKT point.
        add = -1
        worst = tol
        for tau in range(n):
            if fixed[tau] == 0:
                violation = max(lo - u[tau], u[tau] - hi)
                if violation > worst:
                    add, worst = tau, violation
        if add < 0:
            return passes
        bound = lo if u[add] < lo else hi
        fixed[add] = -1 if bound == lo else 1
        u_fixed[add] = bound
        top = max(top, add)
        while True:
            if passes == limit:
                fixed[add] = 0
                solve_with_set(
                    n - 1, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains,
                    x0, u, grad, scale,
                )  # fmt: skip
                return -1
            solve_with_set(
                top, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains, x0,
                u_to, grad_to, scale_to,
            )  # fmt: skip
            top = -1
            passes += 1
            # Ratio test on the set's multipliers along the path (t from 0 to 1).
            step = 1.0
            drop = -1
            for tau in range(n):
                if fixed[tau] != 0 and tau != add:
                    m0 = -grad[tau] if fixed[tau] < 0 else grad[tau]
                    m1 = -grad_to[tau] if fixed[tau] < 0 else grad_to[tau]
                    if m1 > _MULT_TOL * scale_to[tau] and m1 > m0:
                        t = max(-m0 / (m1 - m0), 0.0)
                        if t < step:
                            step, drop = t, tau
            if drop < 0:
                for tau in range(n):
                    u[tau] = u_to[tau]
                    grad[tau] = grad_to[tau]
                    scale[tau] = scale_to[tau]
                break
            # Partial step: stop where the multiplier of ``drop`` vanishes, release it.
            for tau in range(n):
                u[tau] += step * (u_to[tau] - u[tau])
                grad[tau] += step * (grad_to[tau] - grad[tau])
                scale[tau] = scale_to[tau]
            fixed[drop] = 0
            top = drop


@njit(cache=True)
def plan_bounded(
    v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed, u_fixed, gains, work
):
    """Exact box-constrained plan (eq. 3) from a guessed active set ``fixed``.

    Primal-dual active-set iterations (as ``lat_planner.qp_solver.
    polish_active_set``): solve with the guessed set (one Riccati pass), move
    free inputs that leave the box onto it and release bound inputs whose
    multiplier has the wrong sign, until nothing changes, which is the KKT
    point. The guess is the previous step's active set shifted by one step,
    which is right for most steps of a receding horizon, so a step costs one
    pass. Should the iterations cycle, the dual active-set method
    (:func:`solve_box_dual`) goes on from the last set. Returns the
    number of Riccati passes, -1 on failure; ``u`` receives the plan and
    ``fixed`` its active set.
    """
    return plan_bounded_from(
        0, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed, u_fixed,
        gains, work,
    )  # fmt: skip


@njit(cache=True)
def plan_bounded_from(
    first_round, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed,
    u_fixed, gains, work,
):  # fmt: skip
    """:func:`plan_bounded` from its round ``first_round`` on, for a caller that made
    the rounds before itself with the same arithmetic (the vectorised block kernel,
    :mod:`lat_sim.closed_loop.structured_qp_block`): ``fixed``/``u_fixed`` hold the set the
    next round starts from; with ``first_round = _PDAS_ITERATIONS``, ``u`` is the
    plan of that set, ``work[1]``/``work[2]`` its gradients, and the dual method
    starts at once. Returns what
    ``plan_bounded`` returns (passes counted from round 0).
    """
    n = v_row.shape[0]
    grad = work[1]
    scale = work[2]
    tol = box_tolerance(lo, hi)
    # The first pass here is whole (``gains`` holds nothing of this problem yet);
    # later ones recompute the recursion only from the last input the round changed.
    top = n - 1
    for it in range(first_round, _PDAS_ITERATIONS):
        solve_with_set(
            top, v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, fixed, u_fixed, gains, x0,
            u, grad, scale,
        )  # fmt: skip
        last = it == _PDAS_ITERATIONS - 1
        changed = False
        top = -1
        for tau in range(n):
            new = fixed[tau]
            if fixed[tau] == 0:
                if u[tau] < lo - tol:
                    new = -1
                elif u[tau] > hi + tol:
                    new = 1
            elif fixed[tau] < 0:
                if grad[tau] < -_MULT_TOL * scale[tau]:
                    new = 0
            elif grad[tau] > _MULT_TOL * scale[tau]:
                new = 0
            if new != fixed[tau]:
                changed = True
                if last:
                    break  # keep the set that ``u`` belongs to for the dual method
                top = tau
                fixed[tau] = new
                if new != 0:
                    u_fixed[tau] = lo if new < 0 else hi
        if not changed:
            return it + 1
    # Not settled (primal-dual active sets can cycle on these non-M-matrix
    # Hessians, e.g. bang-bang plans): the dual method goes on from this set,
    # whose plan ``u`` and gradients the last round left; the primal method
    # (which terminates) only if the dual one hits its guard.
    # ``gains`` holds the last round's recursion unless the caller made every round.
    stored = first_round < _PDAS_ITERATIONS
    its = solve_box_dual(
        v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed, u_fixed,
        gains, work, stored,
    )  # fmt: skip
    if its < 0:
        primal = solve_box(
            v_row, ref_row, ts, w0, w1, w2, w3, r, beta, wq, lo, hi, x0, u, fixed, u_fixed,
            gains, work,
        )  # fmt: skip
        # The dual method's passes (its guard), the pass that restored the plan, the primal's.
        return -1 if primal < 0 else _PDAS_ITERATIONS + dual_pass_limit(n) + 1 + primal
    return _PDAS_ITERATIONS + its


def solve_plan(
    speeds_mps: NDArray[np.float64],
    reference: NDArray[np.float64],
    initial_state: NDArray[np.float64],
    sample_time_s: float,
    weights: tuple[float, float, float, float, float],
    decay: float,
    u_min: float,
    u_max: float,
    state_weights: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], int]:
    """The exact plan ``u_hat*`` (N,) of one planning problem (eq. 3) and the number of
    Riccati passes it took (-1: the active-set method did not converge; the plan is then
    not valid). Arguments as :class:`lat_planner.qp.PlanningProblem` holds them;
    ``state_weights`` (N+1, 4), if given, are the state weights of each tau before the
    decay (a speed schedule), in place of ``weights[:4]``."""
    v_row = np.ascontiguousarray(speeds_mps, dtype=np.float64)
    ref_row = np.ascontiguousarray(reference, dtype=np.float64)
    x0 = np.ascontiguousarray(initial_state, dtype=np.float64)
    n = v_row.shape[0]
    if ref_row.shape != (n + 1, 3) or x0.shape != (4,):
        raise ValueError(
            f"reference must be ({n + 1}, 3) and initial_state (4,) for {n} speeds, got "
            f"{ref_row.shape} and {x0.shape}"
        )
    w0, w1, w2, w3, r = (float(w) for w in weights)
    wq = NO_SCHEDULE if state_weights is None else np.ascontiguousarray(state_weights, np.float64)
    if wq.shape[0] and wq.shape != (n + 1, 4):
        raise ValueError(f"state_weights must be ({n + 1}, 4) for {n} speeds, got {wq.shape}")
    u = np.zeros(n)
    fixed = np.zeros(n, dtype=np.int8)
    u_fixed = np.zeros(n)
    gains = np.empty((n, GAIN_COLUMNS))
    work = np.empty((WORK_ROWS, n))
    passes = plan_bounded(
        v_row, ref_row, float(sample_time_s), w0, w1, w2, w3, r, float(decay), wq,
        float(u_min), float(u_max), x0, u, fixed, u_fixed, gains, work,
    )  # fmt: skip
    return np.clip(u, u_min, u_max), int(passes)


@njit(cache=True)
def _roll_states(v_row, ref_row, ts, x0, u, out):
    x0_, x1, x2, x3 = x0[0], x0[1], x0[2], x0[3]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = x0_, x1, x2, x3
    for tau in range(v_row.shape[0]):
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_row[tau], ts)
        ut = u[tau]
        y0 = x0_ + a01 * x1 + a02 * x2 + a03 * x3 + B0 * ut + D0 * ref_row[tau, 0]
        y1 = x1 + a12 * x2 + a13 * x3 + B1 * ut
        y2 = x2 + a23 * x3 + B2 * ut
        y3 = x3 + B3 * ut
        x0_, x1, x2, x3 = y0, y1, y2, y3
        out[tau + 1, 0], out[tau + 1, 1], out[tau + 1, 2], out[tau + 1, 3] = x0_, x1, x2, x3


def rollout_states(
    speeds_mps: NDArray[np.float64],
    reference: NDArray[np.float64],
    initial_state: NDArray[np.float64],
    sample_time_s: float,
    inputs: NDArray[np.float64],
) -> NDArray[np.float64]:
    """States x_hat_0..N (N+1, 4) of eq. 1 from ``initial_state`` under ``inputs``."""
    out = np.empty((speeds_mps.shape[0] + 1, 4))
    _roll_states(
        np.ascontiguousarray(speeds_mps, dtype=np.float64),
        np.ascontiguousarray(reference, dtype=np.float64),
        float(sample_time_s),
        np.ascontiguousarray(initial_state, dtype=np.float64),
        np.ascontiguousarray(inputs, dtype=np.float64),
        out,
    )
    return out
