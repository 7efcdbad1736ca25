"""The closed-loop cost J of a section (paper eq. 11, DCFP of eq. 12-13; DESIGN section 2)."""

from __future__ import annotations

import numpy as np
from lat_planner.weights import DesiredCostFunctionParameters
from numpy.typing import NDArray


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
) -> float:
    """J_w = sum_{k=0}^{M-1} ||x_k - x_des_k||^2_Q + sum_{k=0}^{M-2} R u*_k^2.

    ``states`` and ``desired`` have M rows, ``inputs`` M-1 (the last row of a
    section has a state but no input).
    """
    # Overflow shows as an infinite J, which the evaluator reports; no warnings.
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.sum(stage_costs(states, desired, inputs, dcfp)))
