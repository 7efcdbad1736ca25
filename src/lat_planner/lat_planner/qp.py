"""The planning QP of one step (paper eq. 2-4), condensed to the inputs.

Eliminating the states with the model of eq. 1 turns eq. 3 into a box
constrained QP in the N inputs ``u = [u_k, ..., u_{k+N-1}]``::

    x_hat = F + G u          (free response F, input-to-state map G)
    J_hat = sum_tau ||x_hat_tau - x_des_tau||^2_{Q_tau} + sum_tau R_tau u_tau^2
          = u' H u + 2 g' u + const,     u_min <= u <= u_max
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_planner.vehicle_model import STATE_DIM, discrete_model
from lat_planner.weights import PlannerWeights


@dataclass(frozen=True)
class PlanningProblem:
    """Horizon data of one planning step k (paper eq. 3-4).

    speeds_mps: (N,) planned speeds of the horizon steps k..k+N-1.
    reference: (N+1, 3) estimated ``[theta_ref, kappa_ref, kappa_dot_ref]``
        at the planned positions, tau = 0..N; column 0 is also the
        disturbance ``z_hat`` of eq. 3, x_des of eq. 4 is ``[0, *reference]``.
    initial_state: (4,) ``x_k^{(k)}``, relative to the lane estimated at k.
    u_min, u_max: bounds of kappa_ddot, 1/(m s^2); may be infinite.
    """

    speeds_mps: NDArray[np.float64]
    reference: NDArray[np.float64]
    initial_state: NDArray[np.float64]
    sample_time_s: float
    u_min: float
    u_max: float

    @property
    def horizon_steps(self) -> int:
        return int(self.speeds_mps.shape[0])

    def desired_states(self) -> NDArray[np.float64]:
        """x_des of eq. 4, shape (N+1, 4): ``[0, theta_ref, kappa_ref, kappa_dot_ref]``."""
        desired = np.zeros((self.horizon_steps + 1, STATE_DIM))
        desired[:, 1:] = self.reference
        return desired


class StatePrediction(NamedTuple):
    """``x_hat = free + gain @ u`` over tau = 0..N."""

    free: NDArray[np.float64]  # (N+1, 4)
    gain: NDArray[np.float64]  # (N+1, 4, N)


class CondensedQP(NamedTuple):
    """``min u' H u + 2 g' u`` subject to ``lower <= u <= upper``.

    Also in square-root form ``min ||root u - target||^2`` (``H = root' root``,
    ``g = -root' target``), which keeps twice the digits of H on badly
    conditioned problems (weights 16 orders of magnitude apart).
    """

    hessian: NDArray[np.float64]  # (N, N), symmetric positive definite
    gradient: NDArray[np.float64]  # (N,)
    lower: NDArray[np.float64]  # (N,)
    upper: NDArray[np.float64]  # (N,)
    root: NDArray[np.float64]  # (4 (N+1) + N, N)
    target: NDArray[np.float64]  # (4 (N+1) + N,)


def predict_states(problem: PlanningProblem) -> StatePrediction:
    """Free response and input gain of the states over the horizon (eq. 1 unrolled)."""
    n = problem.horizon_steps
    model = discrete_model(problem.speeds_mps, problem.sample_time_s)
    disturbance = problem.reference[:n, 0]
    free = np.empty((n + 1, STATE_DIM))
    gain = np.zeros((n + 1, STATE_DIM, n))
    free[0] = problem.initial_state
    for tau in range(n):
        A = model.A[tau]
        free[tau + 1] = A @ free[tau] + model.D[tau] * disturbance[tau]
        gain[tau + 1, :, :tau] = A @ gain[tau, :, :tau]
        gain[tau + 1, :, tau] = model.B[tau]
    return StatePrediction(free, gain)


def condense(
    problem: PlanningProblem, cfp: PlannerWeights, prediction: StatePrediction | None = None
) -> CondensedQP:
    """H, g and the input bounds of eq. 3 for one planning step (``prediction``: the
    problem's :func:`predict_states`, if the caller has it already)."""
    n = problem.horizon_steps
    state_weights, input_weights = cfp.horizon_weights(n, problem.speeds_mps)
    if prediction is None:
        prediction = predict_states(problem)
    error = prediction.free - problem.desired_states()
    root_state = np.sqrt(state_weights)
    root = np.vstack(
        [
            (prediction.gain * root_state[:, :, None]).reshape(-1, n),
            np.diag(np.sqrt(input_weights)),
        ]
    )
    target = np.concatenate([-(root_state * error).ravel(), np.zeros(n)])
    hessian = root.T @ root
    gradient = -(root.T @ target)
    lower = np.full(n, float(problem.u_min))
    upper = np.full(n, float(problem.u_max))
    return CondensedQP(hessian, gradient, lower, upper, root, target)


def planned_states(
    problem: PlanningProblem,
    inputs: NDArray[np.float64],
    prediction: StatePrediction | None = None,
) -> NDArray[np.float64]:
    """States x_hat_{k..k+N} that ``inputs`` produce from the problem's initial state
    (``prediction``: the problem's :func:`predict_states`, if the caller has it already)."""
    if prediction is None:
        prediction = predict_states(problem)
    return prediction.free + prediction.gain @ inputs


def planner_objective(
    problem: PlanningProblem, cfp: PlannerWeights, inputs: NDArray[np.float64]
) -> float:
    """J_hat of eq. 2 evaluated directly on the state trajectory (for checks)."""
    state_weights, input_weights = cfp.horizon_weights(problem.horizon_steps, problem.speeds_mps)
    error = planned_states(problem, inputs) - problem.desired_states()
    return float(np.sum(state_weights * error**2) + np.sum(input_weights * inputs**2))
