"""The closed-loop cost J of a section (paper eq. 11, DCFP of eq. 12-13; design section 2)."""

from __future__ import annotations

import math

import numpy as np
from lat_planner.weights import DesiredCostFunctionParameters
from numpy.typing import NDArray


def settle_rows(settle_s: float, ts: float) -> int:
    """Rows J leaves out at the start of a section with ``--settle settle_s`` (s): the rows
    k with ``k Ts < settle_s`` (the closed loop still runs them; 0 s, the paper's J, leaves
    none out). A tolerance of 1e-9 rows keeps ``2.0 / 0.05`` at 40 rows, not 41."""
    if not (math.isfinite(settle_s) and settle_s >= 0.0):
        raise ValueError(f"the settle time must be a number >= 0 s, got {settle_s!r}")
    return max(0, math.ceil(settle_s / ts - 1e-9))


def stage_costs(
    states: NDArray[np.float64],
    desired: NDArray[np.float64],
    inputs: NDArray[np.float64],
    dcfp: DesiredCostFunctionParameters,
) -> NDArray[np.float64]:
    """The terms of J (eq. 11) per row k: ``||x_k - x_des_k||^2_Q + R u*_k^2`` (the last
    row, which has no input, its state term only), shape (M,). J is their sum
    (:func:`closed_loop_cost`); a report splits it by speed band with them."""
    _check_shapes(states, desired, inputs)
    with np.errstate(over="ignore", invalid="ignore"):
        error = states - desired
        costs = error**2 @ dcfp.state_weights()
        costs[:-1] += dcfp.w_curvature_accel * inputs**2
    return costs


def _check_shapes(
    states: NDArray[np.float64], desired: NDArray[np.float64], inputs: NDArray[np.float64]
) -> None:
    if states.shape != desired.shape or inputs.shape != (states.shape[0] - 1,):
        raise ValueError(
            f"J needs M states, M desired states and M-1 inputs, got {states.shape}, "
            f"{desired.shape}, {inputs.shape}"
        )


def closed_loop_cost(
    states: NDArray[np.float64],
    desired: NDArray[np.float64],
    inputs: NDArray[np.float64],
    dcfp: DesiredCostFunctionParameters,
    first_row: int = 0,
) -> float:
    """J_w = sum_{k=0}^{M-1} ||x_k - x_des_k||^2_Q + sum_{k=0}^{M-2} R u*_k^2.

    ``states`` and ``desired`` have M rows, ``inputs`` M-1 (the last row of a
    section has a state but no input). ``first_row`` (:func:`settle_rows`): the sums
    start at k = first_row instead of 0.
    """
    # Overflow shows as an infinite J, which the evaluator reports; no warnings.
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.sum(stage_costs(states, desired, inputs, dcfp)[first_row:]))
