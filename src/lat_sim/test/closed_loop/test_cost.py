"""The closed-loop cost J of a section (design section 2, paper eq. 11):
J = sum_{k=0..M-1} ||x_k - x_des_k||^2_Q + sum_{k=0..M-2} R u*_k^2."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.cost import closed_loop_cost

DCFP = DesiredCostFunctionParameters(2.0, 3.0, 5.0, 7.0, 11.0)


def test_small_case_by_hand() -> None:
    """M = 3 rows: three state errors (k = 0, 1, 2), two inputs (k = 0, 1)."""
    states = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 1.0], [0.5, 0.0, 3.0, 0.0]])
    desired = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    inputs = np.array([0.1, -0.2])
    # k=0: 2*1^2; k=1: 3*1^2 + 7*1^2; k=2: 2*0.5^2 + 5*2^2; inputs: 11*(0.01 + 0.04)
    expected = 2.0 + (3.0 + 7.0) + (0.5 + 20.0) + 11.0 * 0.05
    assert closed_loop_cost(states, desired, inputs, DCFP) == pytest.approx(expected, rel=1e-15)


def test_the_last_row_counts_its_state_and_has_no_input() -> None:
    m = 5
    desired = np.zeros((m, 4))
    last = np.zeros((m, 4))
    last[m - 1, 0] = 1.0  # an error only at k = M-1
    assert closed_loop_cost(last, desired, np.zeros(m - 1), DCFP) == 2.0
    first = np.zeros((m, 4))
    first[0, 0] = 1.0  # and one only at k = 0
    assert closed_loop_cost(first, desired, np.zeros(m - 1), DCFP) == 2.0
    inputs = np.zeros(m - 1)
    inputs[m - 2] = 1.0  # the input of k = M-2, the last one
    assert closed_loop_cost(desired, desired, inputs, DCFP) == 11.0


@pytest.mark.parametrize(
    ("states", "desired", "inputs"),
    [((3, 4), (3, 4), (3,)), ((3, 4), (3, 4), (1,)), ((3, 4), (2, 4), (2,))],
)
def test_shapes_must_be_m_states_and_m_minus_1_inputs(states, desired, inputs) -> None:
    with pytest.raises(ValueError, match="J needs M states, M desired states and M-1 inputs"):
        closed_loop_cost(np.zeros(states), np.zeros(desired), np.zeros(inputs), DCFP)


def test_each_weight_weighs_only_its_own_state() -> None:
    # DCFP weights are > 0 (eq. 13); a tiny weight makes its state's error negligible.
    dcfp = DesiredCostFunctionParameters(1e-300, 1.0, 1e-300, 1e-300, 1e-300)
    states = np.array([[5.0, 0.0, 9.0, 9.0], [5.0, 0.5, 9.0, 9.0]])
    assert closed_loop_cost(states, np.zeros((2, 4)), np.array([3.0]), dcfp) == 0.25


def test_overflow_is_an_infinite_cost_without_warnings() -> None:
    states = np.array([[1e200, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert closed_loop_cost(states, np.zeros((2, 4)), np.zeros(1), DCFP) == np.inf


def test_stage_costs_are_the_terms_that_sum_to_j() -> None:
    from lat_sim.closed_loop.cost import stage_costs

    rng = np.random.default_rng(3)
    states, desired, inputs = rng.normal(size=(6, 4)), rng.normal(size=(6, 4)), rng.normal(size=5)
    dcfp = DesiredCostFunctionParameters(1.0, 2.0, 3.0, 4.0, 5.0)
    terms = stage_costs(states, desired, inputs, dcfp)
    assert terms.shape == (6,)
    by_hand = ((states - desired) ** 2 * [1, 2, 3, 4]).sum(axis=1)
    by_hand[:5] += 5.0 * inputs**2
    np.testing.assert_allclose(terms, by_hand, rtol=1e-15)
    assert float(terms.sum()) == pytest.approx(closed_loop_cost(states, desired, inputs, dcfp))
