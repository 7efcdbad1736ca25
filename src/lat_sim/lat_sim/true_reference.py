"""Heading, curvature and curvature rate of the driven path (paper section 5.1).

The recorded odometry has no curvature rate, so, as in the paper, it comes
from a Kalman filter followed by a Rauch-Tung-Striebel smoother (filterpy).

Model, sampled at Ts with the recorded speed v_k::

    state   s = [theta, kappa, kappa_dot]       (rad, 1/m, 1/(m s))
    theta_{k+1}     = theta_k + v_k Ts kappa_k + v_k Ts^2/2 kappa_dot_k
    kappa_{k+1}     = kappa_k + Ts kappa_dot_k
    kappa_dot_{k+1} = kappa_dot_k + w_k
    w: kappa_ddot as continuous white noise of spectral density q, so
    Q_k = q [[v^2 Ts^5/20, v Ts^4/8, v Ts^3/6],
             [v   Ts^4/8,    Ts^3/3,   Ts^2/2],
             [v   Ts^3/6,    Ts^2/2,   Ts    ]]
    measurements  z = [yaw, yaw_rate / v] with noise sigma_theta, sigma_kappa
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from filterpy.kalman import KalmanFilter, rts_smoother
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class CurvatureFilterModel:
    """Noise levels of the filter model (see the module docstring).

    Defaults suit a GNSS/INS heading (about 2 mrad) and a curvature from a
    yaw-rate gyro (about 1e-4 1/m at highway speed), with road curvature
    changing over clothoids of 50-200 m.
    """

    curvature_accel_psd: float = 1e-7  # q, (1/(m s^2))^2 / Hz
    heading_std_rad: float = 2e-3
    curvature_std_1pm: float = 1e-4


class PathStates(NamedTuple):
    heading_rad: NDArray[np.float64]
    curvature_1pm: NDArray[np.float64]
    curvature_rate_1pms: NDArray[np.float64]


def transition(speed_mps: float, ts: float) -> NDArray[np.float64]:
    v = speed_mps
    return np.array([[1.0, v * ts, v * ts**2 / 2], [0.0, 1.0, ts], [0.0, 0.0, 1.0]])


def process_noise(speed_mps: float, ts: float, psd: float) -> NDArray[np.float64]:
    v = speed_mps
    return psd * np.array(
        [
            [v**2 * ts**5 / 20, v * ts**4 / 8, v * ts**3 / 6],
            [v * ts**4 / 8, ts**3 / 3, ts**2 / 2],
            [v * ts**3 / 6, ts**2 / 2, ts],
        ]
    )


def smooth_path_states(
    speed_mps: ArrayLike,
    heading_rad: ArrayLike,
    curvature_1pm: ArrayLike,
    sample_time_s: float,
    model: CurvatureFilterModel = CurvatureFilterModel(),
) -> PathStates:
    """KF + RTS estimates of theta, kappa, kappa_dot at every sample.

    ``heading_rad`` may wrap at +-pi; it is unwrapped first and the result is
    continuous. ``speed_mps[k]`` is the speed from sample k to k+1.
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    heading = np.unwrap(np.asarray(heading_rad, dtype=np.float64))
    kappa = np.asarray(curvature_1pm, dtype=np.float64)
    n = v.shape[0]
    if heading.shape != (n,) or kappa.shape != (n,) or n < 2:
        raise ValueError("speed, heading and curvature need the same length >= 2")
    ts = float(sample_time_s)
    kf = KalmanFilter(dim_x=3, dim_z=2)
    kf.x = np.array([heading[0], kappa[0], 0.0])
    kf.P = np.diag([model.heading_std_rad**2, model.curvature_std_1pm**2, 1e-6])
    kf.H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    kf.R = np.diag([model.heading_std_rad**2, model.curvature_std_1pm**2])
    # filterpy predicts with Fs[k] into sample k; sample 0 is the prior itself.
    fs = np.empty((n, 3, 3))
    qs = np.empty((n, 3, 3))
    fs[0], qs[0] = np.eye(3), np.zeros((3, 3))
    for k in range(1, n):
        fs[k] = transition(v[k - 1], ts)
        qs[k] = process_noise(v[k - 1], ts, model.curvature_accel_psd)
    measurements = np.column_stack([heading, kappa])
    means, covariances, _, _ = kf.batch_filter(measurements, Fs=fs, Qs=qs)
    smoothed, _, _, _ = rts_smoother(means, covariances, fs, qs)
    return PathStates(smoothed[:, 0].copy(), smoothed[:, 1].copy(), smoothed[:, 2].copy())
