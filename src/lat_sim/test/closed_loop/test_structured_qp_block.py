"""The vectorised block of planning QPs (eq. 3) against the scalar structured solve.

Each lane of a block must give the plan of ``structured_qp`` for its
candidate (the reference form): to 1e-12 relative to the plan's scale, over
the tuner's whole box (weights 1e-8..1e8 log-uniform, beta 0.5..1), with
bounds active for some lanes and not for others. And the lane loops must
really be vectorised (packed instructions in the compiled code).
"""

from __future__ import annotations

import re

import lat_sim.closed_loop.structured_qp_block as sqb
import numpy as np
import pytest
from lat_planner.structured_qp import (
    GAIN_COLUMNS,
    NO_SCHEDULE,
    WORK_ROWS,
    plan_bounded,
    riccati_gains,
)
from numba import njit

# The planner tests' QP problem generator (one definition, shared with them).
from src.lat_planner.test.conftest import random_problem


@pytest.fixture
def rng() -> np.random.Generator:
    """The planner tests' seed (the file moved here beside the kernel it tests)."""
    return np.random.default_rng(20250101)


RTOL = 1e-12
L = sqb.BLOCK


def box_cfps(rng: np.random.Generator, count: int) -> np.ndarray:
    """(count, 6) CFP rows from the tuner's box: log-uniform weights, w_kappa_ddot = 1."""
    return np.column_stack(
        [10.0 ** rng.uniform(-8.0, 8.0, (count, 4)), np.ones(count), rng.uniform(0.5, 1.0, count)]
    )


def block_for(problem, cfps: np.ndarray, states: np.ndarray):
    buf, taus, rows = sqb.lane_buffers(problem.horizon_steps)
    sqb.set_weights(buf, cfps)
    for q in range(4):
        buf[(sqb.X0 + q) * L : (sqb.X0 + q + 1) * L] = states[:, q]
    return buf, taus, rows


def lane_rows(taus: np.ndarray, row: int) -> np.ndarray:
    """(BLOCK, N): one per-tau row of every lane."""
    return taus[:, row * L : (row + 1) * L].T


def scalar_plan(problem, cfp: np.ndarray, x0: np.ndarray, fixed=None):
    n = problem.horizon_steps
    u = np.zeros(n)
    fixed = np.zeros(n, dtype=np.int8) if fixed is None else fixed.astype(np.int8)
    u_fixed = np.where(fixed < 0, problem.u_min, problem.u_max).astype(np.float64)
    passes = plan_bounded(
        problem.speeds_mps, problem.reference, problem.sample_time_s, *cfp, NO_SCHEDULE,
        problem.u_min, problem.u_max, x0, u, fixed, u_fixed, np.empty((n, GAIN_COLUMNS)),
        np.empty((WORK_ROWS, n)),
    )  # fmt: skip
    return u, fixed, passes


def assert_plans_equal(got: np.ndarray, expected: np.ndarray) -> None:
    scale = max(np.max(np.abs(expected)), 1e-300)
    assert np.max(np.abs(got - expected)) <= RTOL * scale


def test_first_input_equals_the_scalar_riccati_gains(rng: np.random.Generator) -> None:
    for _ in range(10):
        problem = random_problem(rng)
        cfps = box_cfps(rng, L)
        states = problem.initial_state + rng.normal(0.0, [0.2, 0.01, 5e-4, 5e-4], (L, 4))
        buf, _, _ = block_for(problem, cfps, states)
        sqb.first_input_block(problem.speeds_mps, problem.reference, problem.sample_time_s, buf)
        n = problem.horizon_steps
        gains = np.empty((n, GAIN_COLUMNS))
        for j in range(L):
            riccati_gains(
                problem.speeds_mps, problem.reference, problem.sample_time_s, *cfps[j],
                NO_SCHEDULE, np.zeros(n, dtype=np.int8), np.zeros(n), gains,
            )  # fmt: skip
            expected = gains[0, 4] - gains[0, :4] @ states[j]
            got = buf[sqb.U_FIRST * L + j]
            assert abs(got - expected) <= RTOL * max(abs(expected), 1e-300), (j, cfps[j])


@pytest.mark.parametrize("bound", [2e-3, 1e-2])
def test_bounded_block_equals_plan_bounded_per_lane(rng: np.random.Generator, bound: float) -> None:
    """Mixed blocks: lanes with a free plan and lanes with active bounds side by side,
    from empty and from guessed working sets; passes counted as the scalar form."""
    mixed = 0
    for trial in range(8):
        problem = random_problem(rng, bound=bound)
        cfps = box_cfps(rng, L)
        states = problem.initial_state + rng.normal(0.0, [0.2, 0.01, 5e-4, 5e-4], (L, 4))
        n = problem.horizon_steps
        guesses = np.zeros((L, n), dtype=np.int8)
        if trial % 2:
            guesses[: L // 2, : n // 3] = rng.choice([-1, 0, 1], (L // 2, n // 3))
        buf, taus, rows = block_for(problem, cfps, states)
        taus[:, sqb.FIX * L : (sqb.FIX + 1) * L] = guesses.T
        taus[:, sqb.UFIX * L : (sqb.UFIX + 1) * L] = np.where(
            guesses < 0, problem.u_min, problem.u_max
        ).T
        pending = np.ones(L, dtype=np.int64)
        passes = np.zeros(L, dtype=np.int64)
        sqb.plan_bounded_block(
            problem.speeds_mps, problem.reference, problem.sample_time_s, problem.u_min,
            problem.u_max, buf, taus, rows, pending, passes, sqb.bounded_scratch(n),
        )  # fmt: skip
        plans, sets = lane_rows(taus, sqb.U), lane_rows(taus, sqb.FIX)
        active = []
        for j in range(L):
            expected, fixed, expected_passes = scalar_plan(problem, cfps[j], states[j], guesses[j])
            assert expected_passes > 0
            assert_plans_equal(plans[j], expected)
            np.testing.assert_array_equal(sets[j], fixed)
            assert passes[j] == expected_passes
            active.append(bool(np.any(fixed != 0)))
        mixed += any(active) and not all(active)
    assert mixed >= 3, "the blocks must mix lanes with and without active bounds"


def test_lanes_left_out_are_not_solved(rng: np.random.Generator) -> None:
    problem = random_problem(rng, bound=2e-3)
    cfps = box_cfps(rng, L)
    buf, taus, rows = block_for(problem, cfps, np.tile(problem.initial_state, (L, 1)))
    pending = np.zeros(L, dtype=np.int64)
    passes = np.full(L, 7, dtype=np.int64)
    rounds = sqb.plan_bounded_block(
        problem.speeds_mps, problem.reference, problem.sample_time_s, problem.u_min,
        problem.u_max, buf, taus, rows, pending, passes, sqb.bounded_scratch(30),
    )  # fmt: skip
    assert rounds == 0
    np.testing.assert_array_equal(passes, 0)


def test_padding_lanes_repeat_the_last_candidate() -> None:
    buf, _, _ = sqb.lane_buffers(30)
    cfps = np.arange(18.0).reshape(3, 6) + 1.0
    sqb.set_weights(buf, cfps)
    weights = buf[: 6 * L].reshape(6, L).T
    np.testing.assert_array_equal(weights[:3], cfps)
    np.testing.assert_array_equal(weights[3:], np.tile(cfps[-1], (L - 3, 1)))


@pytest.mark.parametrize("name", ["first_input_block", "riccati_gains_block", "roll_out_block"])
def test_lane_loops_are_vectorised(name: str, rng: np.random.Generator) -> None:
    """Packed double-precision arithmetic (vmulpd/vaddpd on ymm or zmm) in the compiled
    lane loops. Compiled afresh (numba does not show the code of cached functions)."""
    function = njit(error_model="numpy")(getattr(sqb, name).py_func)
    problem = random_problem(rng)
    buf, taus, rows = block_for(problem, box_cfps(rng, L), np.zeros((L, 4)))
    args = (problem.speeds_mps, problem.reference, problem.sample_time_s, buf)
    function(*args) if name == "first_input_block" else function(*args, taus, rows)
    asm = function.inspect_asm(function.signatures[0])
    packed = re.findall(r"\bv(?:mul|add|sub)pd\s[^\n]*%[yz]mm", asm)
    assert len(packed) >= 30, f"{name}: {len(packed)} packed instructions"
    if name != "roll_out_block":
        assert re.search(r"\bvdivpd\s+[^\n]*%[yz]mm", asm), f"{name}: 1/h not vectorised"


def test_the_set_update_is_vectorised(rng: np.random.Generator) -> None:
    """Packed compares and selects (vcmppd; vblendvpd, or AVX-512's vblendmpd; on ymm or
    zmm) in the compiled set update of the active-set rounds (no branch in its lane loop)."""
    function = njit(error_model="numpy")(sqb._update_working_sets.py_func)
    _, taus, rows = sqb.lane_buffers(30)
    pending = np.ones(L, dtype=np.int64)
    changed = np.zeros(L, dtype=np.int64)
    function(taus, rows, 30, -2e-3, 2e-3, 1e-15, False, pending, changed)
    asm = function.inspect_asm(function.signatures[0])
    compares = re.findall(r"\bvcmp\w*pd\s[^\n]*%[yz]mm", asm)
    selects = re.findall(r"\bvblend\w*pd\s[^\n]*%[yz]mm", asm)
    assert len(compares) >= 8 and len(selects) >= 4, (len(compares), len(selects))
