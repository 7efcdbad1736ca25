"""Shared fixtures of the planner core tests: independent forms of eq. 1-3."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.qp import PlanningProblem
from lat_planner.weights import CostFunctionParameters
from scipy.linalg import expm

# The paper's DCFP set A (Table 1) as a realistic CFP.
SET_A = (14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


def exact_model(v: float, ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-order hold of the continuous chain by the matrix exponential."""
    augmented = np.zeros((6, 6))
    augmented[0, 1] = v
    augmented[1, 2] = v
    augmented[2, 3] = 1.0
    augmented[3, 4] = 1.0
    augmented[0, 5] = -v
    phi = expm(augmented * ts)
    return phi[:4, :4], phi[:4, 4], phi[:4, 5]


def random_problem(
    rng: np.random.Generator, bound: float = np.inf, horizon: int = 30
) -> PlanningProblem:
    v = rng.uniform(11.0, 28.0) + np.cumsum(rng.normal(0.0, 0.05, horizon))
    s = np.concatenate(([0.0], np.cumsum(v * 0.1)))
    kappa = rng.uniform(-3e-3, 3e-3) + rng.normal(0.0, 1e-4) * s / 100.0
    heading = rng.uniform(-1, 1) + np.cumsum(np.concatenate(([0.0], kappa[:-1] * v * 0.1)))
    reference = np.column_stack(
        [heading, kappa, np.full(horizon + 1, rng.normal(0.0, 1e-4)) * np.mean(v) / 100.0]
    )
    x0 = np.array(
        [
            rng.normal(0.0, 0.3),
            heading[0] + rng.normal(0.0, 0.01),
            kappa[0] + rng.normal(0.0, 5e-4),
            rng.normal(0.0, 5e-4),
        ]
    )
    return PlanningProblem(v, reference, x0, 0.1, -bound, bound)


def random_cfp(rng: np.random.Generator) -> CostFunctionParameters:
    factors = rng.uniform(0.25, 4.0, 5)
    return CostFunctionParameters(
        *(float(w) for w in np.array(SET_A) * factors), decay=float(rng.uniform(0.9, 1.0))
    )


def independent_least_squares(
    problem: PlanningProblem, cfp: CostFunctionParameters
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3 as stacked least squares ``min ||M u - y||^2`` built by simulation.

    Columns of the input-to-state map are the responses to unit inputs,
    simulated step by step with the matrix-exponential model.
    """
    n = problem.horizon_steps
    models = [exact_model(v, problem.sample_time_s) for v in problem.speeds_mps]

    def simulate(x0: np.ndarray, inputs: np.ndarray, disturbance: bool) -> np.ndarray:
        states = [x0]
        for tau, (A, B, D) in enumerate(models):
            z = problem.reference[tau, 0] if disturbance else 0.0
            states.append(A @ states[-1] + B * inputs[tau] + D * z)
        return np.array(states)

    free = simulate(problem.initial_state, np.zeros(n), True)
    columns = [simulate(np.zeros(4), np.eye(n)[j], False) for j in range(n)]
    desired = np.column_stack([np.zeros(n + 1), problem.reference])
    decay = cfp.decay ** np.arange(n + 1)
    root_q = np.sqrt(decay[:, None] * np.array(cfp.as_tuple()[:4])[None, :])
    gain = np.stack([(root_q * c).ravel() for c in columns], axis=1)
    target = (root_q * (desired - free)).ravel()
    root_r = np.diag(np.sqrt(cfp.w_curvature_accel * decay[:n]))
    return np.vstack([gain, root_r]), np.concatenate([target, np.zeros(n)])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20250101)
