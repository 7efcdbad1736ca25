"""Discretised lateral kinematics in Frenet coordinates (paper eq. 1).

State ``x = [d, theta, kappa, kappa_dot]`` (m, rad, 1/m, 1/(m s)), input
``u = kappa_ddot`` (1/(m s^2)), disturbance ``z = theta_ref`` (rad), the
orientation of the reference curve at the vehicle, held constant over a step.
``d`` is positive to the left of the reference curve.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

STATE_DIM = 4
STATE_NAMES = ("d", "theta", "kappa", "kappa_dot")


class DiscreteModel(NamedTuple):
    """System, input and disturbance matrices, stacked over a leading speed axis."""

    A: NDArray[np.float64]  # (..., 4, 4)
    B: NDArray[np.float64]  # (..., 4)
    D: NDArray[np.float64]  # (..., 4)


def discrete_model(speed_mps: ArrayLike, sample_time_s: float) -> DiscreteModel:
    """A_k, B_k, D_k of paper eq. 1 for each speed in ``speed_mps``.

    The matrices are the exact zero-order-hold discretisation of the chain
    ``d' = v (theta - theta_ref)``, ``theta' = v kappa``, ``kappa'' = u``.
    A scalar speed gives (4, 4), (4,), (4,); an array of shape S gives
    (*S, 4, 4), (*S, 4), (*S, 4).
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    ts = float(sample_time_s)
    A = np.zeros((*v.shape, 4, 4))
    A[..., 0, 0] = 1.0
    A[..., 0, 1] = v * ts
    A[..., 0, 2] = v**2 * ts**2 / 2.0
    A[..., 0, 3] = v**2 * ts**3 / 6.0
    A[..., 1, 1] = 1.0
    A[..., 1, 2] = v * ts
    A[..., 1, 3] = v * ts**2 / 2.0
    A[..., 2, 2] = 1.0
    A[..., 2, 3] = ts
    A[..., 3, 3] = 1.0
    B = np.zeros((*v.shape, 4))
    B[..., 0] = v**2 * ts**4 / 24.0
    B[..., 1] = v * ts**3 / 6.0
    B[..., 2] = ts**2 / 2.0
    B[..., 3] = ts
    D = np.zeros((*v.shape, 4))
    D[..., 0] = -v * ts
    return DiscreteModel(A, B, D)


def step(
    model: DiscreteModel, state: NDArray[np.float64], u: float, z: float
) -> NDArray[np.float64]:
    """One step ``x_{k+1} = A x_k + B u_k + D z_k`` (paper eq. 1) for unstacked matrices."""
    return model.A @ state + model.B * u + model.D * z


@njit(cache=True, inline="always")
def step_model(v: float, ts: float) -> tuple[float, ...]:
    """Non-trivial entries of A_k, B_k, D_k of paper eq. 1 for speed v, as the compiled
    kernels use them: ``a01, a02, a03, a12, a13, a23, b0..b3, d0`` (the entries of
    :func:`discrete_model` off the unit diagonal; a test holds the two equal)."""
    vt = v * ts
    a01 = vt
    a02 = vt * vt / 2.0
    a03 = vt * vt * ts / 6.0
    a12 = vt
    a13 = vt * ts / 2.0
    a23 = ts
    b0 = vt * vt * ts * ts / 24.0
    b1 = vt * ts * ts / 6.0
    b2 = ts * ts / 2.0
    b3 = ts
    d0 = -vt
    return a01, a02, a03, a12, a13, a23, b0, b1, b2, b3, d0
