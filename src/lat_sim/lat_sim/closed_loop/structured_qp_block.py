"""The planning QP (paper eq. 3) of a block of candidate CFPs at once, vectorised.

A tuner evaluates a population of CFPs on the same data: at every closed-loop
step all candidates' planning problems share the planned speeds (so A_tau,
B_tau, D_tau of eq. 1) and the estimated references, and differ only in the
weights and decay (eq. 5-6) and in the initial state. Here the candidates are
the inner dimension: a block of :data:`BLOCK` candidates advances through the
horizon together, the model of each horizon step is computed once for the
block, and every quantity of the recursion is a row of :data:`BLOCK` lanes
(struct of arrays, :func:`lane_buffers`). Each inner loop runs over the lanes
with no branch (an input fixed at a bound is a select), so LLVM vectorises it.

What it takes, found with LLVM's vectorisation remarks
(``llvmlite.binding.set_option("", "-pass-remarks-missed=loop-vectorize")``):
``error_model="numpy"`` (Python's error model puts a zero-division branch
before every ``1 / h``); 16 lanes, not 8 (a loop of fewer than 16 iterations
counts as "tiny" and is vectorised only if it needs no run-time alias check,
and the lane loops need one between their two buffers); and the row layout of
:func:`lane_buffers`. On the project's machine (Rocket Lake, AVX-512) LLVM
emits 256-bit ``ymm`` code, its default preference for that CPU:
``vmulpd``/``vaddpd``/``vsubpd``/``vdivpd`` on 4 lanes, four registers per
block, in the Riccati recursion (:func:`first_input_block`,
:func:`riccati_gains_block`) and the roll-out (:func:`roll_out_block`), and
``vcmppd``/``vblendmpd`` in the set update of the active-set rounds
(:func:`_update_working_sets`); the scalar fallback stays scalar.
test_structured_qp_block checks the packed instructions. (512-bit code, with
``NUMBA_CPU_FEATURES`` set to the host's features plus ``-prefer-256-bit``,
was about 20 % faster in a micro-benchmark; it is not set here, because it is
a process-wide setting that changes every compiled function and the cache.)

The arithmetic is that of :mod:`lat_planner.structured_qp`, operation for
operation and in the same order (no fast-math, so no fused multiply-adds):
each lane gives the scalar kernel's numbers bit for bit here (tests hold
1e-12), and the scalar form stays the reference. Input bounds stay exact per
candidate: the primal-dual active-set rounds of
:func:`lat_planner.structured_qp.plan_bounded` run for the block with a
working set per lane (lanes that have settled are recomputed with their
unchanged set, which reproduces their plan), and the few lanes left unsettled
go on alone in :func:`lat_planner.structured_qp.plan_bounded_from` (the same
rounds, then the dual method), exactly as the scalar kernel.
"""

# What this file compiles in from other files (test/test_numba_cache_keys.py):
# numba cache key: 33b212849fb865ac

from __future__ import annotations

from typing import Any

import numpy as np
from lat_planner.structured_qp import (
    _MULT_TOL,
    _PDAS_ITERATIONS,
    GAIN_COLUMNS,
    WORK_ROWS,
    box_tolerance,
    plan_bounded_from,
)
from lat_planner.vehicle_model import step_model
from lat_planner.weights import (
    CFP_WIDTH,
    DECAY,
    W_D,
    W_KAPPA,
    W_KAPPA_DDOT,
    W_KAPPA_DOT,
    W_THETA,
)
from numba import njit
from numpy.typing import NDArray

BLOCK = 16  # candidates per block (see above why not 8)
# Unsettled lanes at most that finish their active-set rounds alone (scalar).
SCALAR_LANES = 4

# Rows of the lane buffer (each BLOCK lanes wide). Fixed rows first: the
# candidates' weights and decay (eq. 5-6), the planning initial state
# x_k^(k) (eq. 8), the Riccati value P (upper triangle) and s.
# The weight rows follow the CFP row's columns (lat_planner.weights.CFP_COLUMNS).
W0, W1, W2, W3, R, BETA = W_D, W_THETA, W_KAPPA, W_KAPPA_DOT, W_KAPPA_DDOT, DECAY
X0, X1, X2, X3 = 6, 7, 8, 9
P00, P01, P02, P03, P11, P12, P13, P22, P23, P33 = 10, 11, 12, 13, 14, 15, 16, 17, 18, 19
S0, S1, S2, S3 = 20, 21, 22, 23
# first_input_block: the gains of tau = 0 (u = f - K x) and the plan's first input.
FK0, FK1, FK2, FK3, FF, U_FIRST = 24, 25, 26, 27, 28, 29
FIXED_ROWS = 30
# Then per horizon step tau, TAU_ROWS rows in ``taus[tau]``: the
# gains (u = f - K x), b = beta P_{tau+1} B and beta B' s_{tau+1} (for the
# input gradient), the working set (-1/0/+1 as float, the bound value), the
# plan, its gradient and the gradient's rounding scale.
K0, K1, K2, K3, F, PB0, PB1, PB2, PB3, BS = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
FIX, UFIX, U, GRAD, SCALE = 10, 11, 12, 13, 14
TAU_ROWS = 15

_KERNEL: dict[str, Any] = {"cache": True, "error_model": "numpy"}


@njit(**_KERNEL)
def lane_buffers(
    horizon_steps: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Zeroed lane buffers for a horizon of N steps: ``buf`` (the fixed rows),
    ``taus`` (N, TAU_ROWS * BLOCK; the rows of each horizon step) and ``rows``
    (``rows[tau] = tau``).

    Why this shape: LLVM vectorises a lane loop only if its accesses cannot
    overlap. With flat rows at constant offsets every access is one of two base
    pointers (``buf``, the row ``taus[rows[tau]]``) plus a constant, which one
    run-time check settles (an offset that depends on tau inside one array
    needs a check per pair of accesses, and LLVM gives up). The row is found
    through ``rows``, a value read from memory: with ``taus[tau]`` LLVM
    recognises the row address as an induction variable of the horizon loop,
    hoists the check out of it with a test that the rows ascend, and the
    backward Riccati loop always fails that test and runs scalar.
    """
    return (
        np.zeros(FIXED_ROWS * BLOCK),
        np.zeros((horizon_steps, TAU_ROWS * BLOCK)),
        np.arange(horizon_steps),
    )


@njit(**_KERNEL)
def bounded_scratch(horizon_steps: int):
    """Work arrays of :func:`plan_bounded_block`: per-lane flags, and one lane's plan,
    working set, gains and state for the scalar rounds (and the empty ``wq`` that
    tells them the weights are constant)."""
    n = horizon_steps
    return (
        np.zeros(BLOCK, dtype=np.int64),
        np.zeros(n),
        np.zeros(n, dtype=np.int8),
        np.zeros(n),
        np.zeros((n, GAIN_COLUMNS)),
        np.zeros((WORK_ROWS, n)),
        np.zeros(4),
        np.empty((0, 4)),
    )


@njit(**_KERNEL)
def set_weights(buf, cfps):
    """Lanes 0..len(cfps)-1 get the CFP rows ``(w_d, w_theta, w_kappa, w_kappa_dot,
    w_kappa_ddot, beta)``; the lanes after them repeat the last row (a valid
    candidate whose results the caller ignores, so padding never makes NaN)."""
    count = cfps.shape[0]
    for j in range(BLOCK):
        c = min(j, count - 1)
        for q in range(CFP_WIDTH):
            buf[(W0 + q) * BLOCK + j] = cfps[c, q]


@njit(**_KERNEL)
def _terminal_value(ref_row, n, buf):
    """P_N, s_N: ||x - x_des_N||^2_W with x_des = [0, theta, kappa, kappa_dot] (eq. 4)."""
    L = BLOCK
    rn0 = ref_row[n, 0]
    rn1 = ref_row[n, 1]
    rn2 = ref_row[n, 2]
    for j in range(L):
        buf[P00 * L + j] = buf[W0 * L + j]
        buf[P01 * L + j] = 0.0
        buf[P02 * L + j] = 0.0
        buf[P03 * L + j] = 0.0
        buf[P11 * L + j] = buf[W1 * L + j]
        buf[P12 * L + j] = 0.0
        buf[P13 * L + j] = 0.0
        buf[P22 * L + j] = buf[W2 * L + j]
        buf[P23 * L + j] = 0.0
        buf[P33 * L + j] = buf[W3 * L + j]
        buf[S0 * L + j] = 0.0
        buf[S1 * L + j] = buf[W1 * L + j] * rn0
        buf[S2 * L + j] = buf[W2 * L + j] * rn1
        buf[S3 * L + j] = buf[W3 * L + j] * rn2


@njit(**_KERNEL)
def first_input_block(v_row, ref_row, ts, buf):
    """Unbounded plans of all lanes (eq. 3 without bounds): writes u*_0 = f_0 - K_0 x
    into row ``U_FIRST``, from the initial states in rows ``X0..X3``.

    The Riccati recursion of ``structured_qp.riccati_gains`` for free inputs,
    keeping only what the first input needs (no gains per tau are stored).
    """
    L = BLOCK
    n = v_row.shape[0]
    _terminal_value(ref_row, n, buf)
    for tau in range(n - 1, -1, -1):
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_row[tau], ts)
        dz = D0 * ref_row[tau, 0]
        r0 = ref_row[tau, 0]
        r1 = ref_row[tau, 1]
        r2 = ref_row[tau, 2]
        for j in range(L):
            _, _, _, _, _, k0, k1, k2, k3, f = _lane_step(
                buf, j, a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, dz, r0, r1, r2, False, 0.0
            )
            # The gains of this tau (the last written are tau = 0's).
            buf[FK0 * L + j] = k0
            buf[FK1 * L + j] = k1
            buf[FK2 * L + j] = k2
            buf[FK3 * L + j] = k3
            buf[FF * L + j] = f
    for j in range(L):
        buf[U_FIRST * L + j] = buf[FF * L + j] - (
            buf[FK0 * L + j] * buf[X0 * L + j]
            + buf[FK1 * L + j] * buf[X1 * L + j]
            + buf[FK2 * L + j] * buf[X2 * L + j]
            + buf[FK3 * L + j] * buf[X3 * L + j]
        )


@njit(cache=True, error_model="numpy", inline="always")
def _store_value(
    buf, j, a01, a02, a03, a12, a13, a23, r0, r1, r2,
    t00, t01, t02, t03, t11, t12, t13, t22, t23, t33, e0, e1, e2, e3,
):  # fmt: skip
    """P_tau = W + A' Pt A, s_tau = W x_des_tau + A' e (as structured_qp.riccati_gains)."""
    L = BLOCK
    c10 = a01 * t00 + t01
    c11 = a01 * t01 + t11
    c20 = a02 * t00 + a12 * t01 + t02
    c21 = a02 * t01 + a12 * t11 + t12
    c22 = a02 * t02 + a12 * t12 + t22
    c30 = a03 * t00 + a13 * t01 + a23 * t02 + t03
    c31 = a03 * t01 + a13 * t11 + a23 * t12 + t13
    c32 = a03 * t02 + a13 * t12 + a23 * t22 + t23
    c33 = a03 * t03 + a13 * t13 + a23 * t23 + t33
    w0 = buf[W0 * L + j]
    w1 = buf[W1 * L + j]
    w2 = buf[W2 * L + j]
    w3 = buf[W3 * L + j]
    buf[P00 * L + j] = w0 + t00
    buf[P01 * L + j] = c10
    buf[P02 * L + j] = c20
    buf[P03 * L + j] = c30
    buf[P11 * L + j] = w1 + a01 * c10 + c11
    buf[P12 * L + j] = a01 * c20 + c21
    buf[P13 * L + j] = a01 * c30 + c31
    buf[P22 * L + j] = w2 + a02 * c20 + a12 * c21 + c22
    buf[P23 * L + j] = a02 * c30 + a12 * c31 + c32
    buf[P33 * L + j] = w3 + a03 * c30 + a13 * c31 + a23 * c32 + c33
    buf[S0 * L + j] = e0
    buf[S1 * L + j] = w1 * r0 + a01 * e0 + e1
    buf[S2 * L + j] = w2 * r1 + a02 * e0 + a12 * e1 + e2
    buf[S3 * L + j] = w3 * r2 + a03 * e0 + a13 * e1 + a23 * e2 + e3


@njit(cache=True, error_model="numpy", inline="always")
def _lane_step(
    buf, j, a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, dz, r0, r1, r2, bound, uf
):  # fmt: skip
    """One step tau of ``structured_qp.riccati_gains_from`` for lane j, operation for
    operation: from the value P_{tau+1}, s_{tau+1} in the lane's P and S rows to
    P_tau, s_tau there; returns ``b = beta P_{tau+1} B`` (4), ``beta B' s_{tau+1}``
    and the gains ``K`` (4), ``f`` (u = f - K x). ``bound``: the input is fixed at
    ``uf`` (the one formula for free and bound inputs, with selects, no branch, so
    the lane loops that inline this vectorise)."""
    L = BLOCK
    beta = buf[BETA * L + j]
    n00 = beta * buf[P00 * L + j]
    n01 = beta * buf[P01 * L + j]
    n02 = beta * buf[P02 * L + j]
    n03 = beta * buf[P03 * L + j]
    n11 = beta * buf[P11 * L + j]
    n12 = beta * buf[P12 * L + j]
    n13 = beta * buf[P13 * L + j]
    n22 = beta * buf[P22 * L + j]
    n23 = beta * buf[P23 * L + j]
    n33 = beta * buf[P33 * L + j]
    m0 = beta * buf[S0 * L + j]
    m1 = beta * buf[S1 * L + j]
    m2 = beta * buf[S2 * L + j]
    m3 = beta * buf[S3 * L + j]
    b0 = n00 * B0 + n01 * B1 + n02 * B2 + n03 * B3
    b1 = n01 * B0 + n11 * B1 + n12 * B2 + n13 * B3
    b2 = n02 * B0 + n12 * B1 + n22 * B2 + n23 * B3
    b3 = n03 * B0 + n13 * B1 + n23 * B2 + n33 * B3
    bs = B0 * m0 + B1 * m1 + B2 * m2 + B3 * m3
    hi = 1.0 / (buf[R * L + j] + B0 * b0 + B1 * b1 + B2 * b2 + B3 * b3)
    hk = 0.0 if bound else hi
    mu = uf if bound else bs * hi
    k0 = b0 * hk
    k1 = (a01 * b0 + b1) * hk
    k2 = (a02 * b0 + a12 * b1 + b2) * hk
    k3 = (a03 * b0 + a13 * b1 + a23 * b2 + b3) * hk
    f = uf if bound else (bs - b0 * dz) * hi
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
    _store_value(
        buf, j, a01, a02, a03, a12, a13, a23, r0, r1, r2,
        t00, t01, t02, t03, t11, t12, t13, t22, t23, t33, e0, e1, e2, e3,
    )  # fmt: skip
    return b0, b1, b2, b3, bs, k0, k1, k2, k3, f


@njit(**_KERNEL)
def riccati_gains_block(v_row, ref_row, ts, buf, taus, rows):
    """``structured_qp.riccati_gains`` for every lane, with each lane's working set
    (row ``FIX``, bound values ``UFIX``): gains of every tau into the tau rows."""
    L = BLOCK
    n = v_row.shape[0]
    _terminal_value(ref_row, n, buf)
    for tau in range(n - 1, -1, -1):
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_row[tau], ts)
        dz = D0 * ref_row[tau, 0]
        r0 = ref_row[tau, 0]
        r1 = ref_row[tau, 1]
        r2 = ref_row[tau, 2]
        gt = taus[rows[tau]]
        for j in range(L):
            b0, b1, b2, b3, bs, k0, k1, k2, k3, f = _lane_step(
                buf, j, a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, dz, r0, r1, r2,
                gt[FIX * L + j] != 0.0, gt[UFIX * L + j],
            )  # fmt: skip
            gt[PB0 * L + j] = b0
            gt[PB1 * L + j] = b1
            gt[PB2 * L + j] = b2
            gt[PB3 * L + j] = b3
            gt[BS * L + j] = bs
            gt[K0 * L + j] = k0
            gt[K1 * L + j] = k1
            gt[K2 * L + j] = k2
            gt[K3 * L + j] = k3
            gt[F * L + j] = f


@njit(**_KERNEL)
def roll_out_block(v_row, ref_row, ts, buf, taus, rows):
    """``structured_qp.roll_out`` for every lane: plans (row ``U``), input gradients
    ``(1/2 beta^-tau) dJ_hat/du_tau`` (``GRAD``) and their rounding scale (``SCALE``)
    from the initial states in ``X0..X3`` with the gains of :func:`riccati_gains_block`.
    The states of the roll-out go through the P rows (free again after the recursion)."""
    L = BLOCK
    n = v_row.shape[0]
    for j in range(L):
        buf[P00 * L + j] = buf[X0 * L + j]
        buf[P01 * L + j] = buf[X1 * L + j]
        buf[P02 * L + j] = buf[X2 * L + j]
        buf[P03 * L + j] = buf[X3 * L + j]
    for tau in range(n):
        a01, a02, a03, a12, a13, a23, B0, B1, B2, B3, D0 = step_model(v_row[tau], ts)
        dz = D0 * ref_row[tau, 0]
        gt = taus[rows[tau]]
        for j in range(L):
            x0 = buf[P00 * L + j]
            x1 = buf[P01 * L + j]
            x2 = buf[P02 * L + j]
            x3 = buf[P03 * L + j]
            r = buf[R * L + j]
            ut = gt[F * L + j] - (
                gt[K0 * L + j] * x0
                + gt[K1 * L + j] * x1
                + gt[K2 * L + j] * x2
                + gt[K3 * L + j] * x3
            )
            y0 = x0 + a01 * x1 + a02 * x2 + a03 * x3 + B0 * ut + dz
            y1 = x1 + a12 * x2 + a13 * x3 + B1 * ut
            y2 = x2 + a23 * x3 + B2 * ut
            y3 = x3 + B3 * ut
            g5 = gt[PB0 * L + j]
            g6 = gt[PB1 * L + j]
            g7 = gt[PB2 * L + j]
            g8 = gt[PB3 * L + j]
            g9 = gt[BS * L + j]
            gt[U * L + j] = ut
            gt[GRAD * L + j] = r * ut + g5 * y0 + g6 * y1 + g7 * y2 + g8 * y3 - g9
            gt[SCALE * L + j] = (
                abs(r * ut) + abs(g5 * y0) + abs(g6 * y1) + abs(g7 * y2) + abs(g8 * y3)
                + abs(g9)
            )  # fmt: skip
            buf[P00 * L + j] = y0
            buf[P01 * L + j] = y1
            buf[P02 * L + j] = y2
            buf[P03 * L + j] = y3


@njit(**_KERNEL)
def _update_working_sets(taus, rows, n, lo, hi, tol, last, pending, changed):
    """One primal-dual round's set update of each pending lane (as ``plan_bounded``):
    free inputs outside the box join the set, bound inputs with a wrong-signed
    multiplier leave it; ``changed[j]`` says whether lane j's set changed. On the
    ``last`` round nothing is changed, so each set stays the one its plan belongs
    to (for the dual method). Written with selects, no branch, so the lane loop
    vectorises (a lane that is not pending keeps its set)."""
    L = BLOCK
    for j in range(L):
        changed[j] = 0
    for tau in range(n):
        gt = taus[rows[tau]]
        for j in range(L):
            fx = gt[FIX * L + j]
            u = gt[U * L + j]
            limit = _MULT_TOL * gt[SCALE * L + j]
            g = gt[GRAD * L + j]
            free = fx == 0.0
            release = (fx < 0.0 and g < -limit) or (fx > 0.0 and g > limit)
            new = -1.0 if (free and u < lo - tol) else (1.0 if (free and u > hi + tol) else fx)
            new = 0.0 if release else new
            new = new if pending[j] != 0 else fx
            changed[j] = 1 if new != fx else changed[j]
            # A bound input's UFIX is its bound already, so writing it again is harmless.
            gt[FIX * L + j] = fx if last else new
            gt[UFIX * L + j] = (
                gt[UFIX * L + j] if (last or new == 0.0) else (lo if new < 0.0 else hi)
            )


@njit(**_KERNEL)
def plan_bounded_block(v_row, ref_row, ts, lo, hi, buf, taus, rows, pending, passes, scratch):
    """Exact box-constrained plans (eq. 3) of the lanes with ``pending[j]`` nonzero,
    each from its guessed working set (row ``FIX``), as ``structured_qp.plan_bounded``.

    The primal-dual active-set rounds run for the whole block while more than
    :data:`SCALAR_LANES` lanes are unsettled (a vector round costs about as much
    as that many scalar ones; the first round always runs vectorised, and most
    lanes settle in it: their guessed set was right). The lanes left go on
    alone from the same round in ``structured_qp.plan_bounded_from`` (the same
    rounds, then the dual method), so each lane's plan is the scalar
    kernel's. ``passes[j]`` receives lane j's Riccati passes as the scalar
    kernel counts them (-1: the active-set method failed); row ``U`` the plans,
    ``FIX`` and ``UFIX`` the active sets; ``scratch`` is :func:`bounded_scratch`'s
    (allocated once per block, not per step). Returns the vectorised rounds made.
    """
    L = BLOCK
    n = v_row.shape[0]
    tol = box_tolerance(lo, hi)
    changed, u, fixed, u_fixed, gains, work, x, no_schedule = scratch
    left = 0
    for j in range(L):
        if pending[j] != 0:
            left += 1
        passes[j] = 0
    rounds = 0
    while left > 0 and rounds < _PDAS_ITERATIONS and (rounds == 0 or left > SCALAR_LANES):
        riccati_gains_block(v_row, ref_row, ts, buf, taus, rows)
        roll_out_block(v_row, ref_row, ts, buf, taus, rows)
        _update_working_sets(
            taus, rows, n, lo, hi, tol, rounds == _PDAS_ITERATIONS - 1, pending, changed
        )
        rounds += 1
        for j in range(L):
            if pending[j] != 0 and changed[j] == 0:
                pending[j] = 0
                passes[j] = rounds
                left -= 1
    if left > 0:
        for j in range(L):
            if pending[j] == 0:
                continue
            for tau in range(n):
                gt = taus[rows[tau]]
                u[tau] = gt[U * L + j]
                fixed[tau] = np.int8(gt[FIX * L + j])
                u_fixed[tau] = gt[UFIX * L + j]
                # The dual method starts from the last round's gradients (rounds
                # == _PDAS_ITERATIONS: that round left the set as it was).
                work[1, tau] = gt[GRAD * L + j]
                work[2, tau] = gt[SCALE * L + j]
            for q in range(4):
                x[q] = buf[(X0 + q) * L + j]
            passes[j] = plan_bounded_from(
                rounds, v_row, ref_row, ts, buf[W0 * L + j], buf[W1 * L + j],
                buf[W2 * L + j], buf[W3 * L + j], buf[R * L + j], buf[BETA * L + j],
                no_schedule, lo, hi, x, u, fixed, u_fixed, gains, work,
            )  # fmt: skip
            for tau in range(n):
                gt = taus[rows[tau]]
                gt[U * L + j] = u[tau]
                gt[FIX * L + j] = float(fixed[tau])
                gt[UFIX * L + j] = u_fixed[tau]
            pending[j] = 0
    return rounds
