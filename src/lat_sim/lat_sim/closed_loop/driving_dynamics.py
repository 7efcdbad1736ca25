"""Driving dynamics of a closed-loop drive against the desired drive (issue 14); no ROS.

The paper leaves "its impact on perceived driving dynamics" open; these figures
answer it beside J. Per section, over the rows ``k = 0..M-2`` (the M-1 steps of
the closed loop: each has a simulated state, a plan and an input, each stands
for Ts seconds, and each is a step a ROS replay publishes):

- speed ``v_k = v_sim[k]`` (m/s) and longitudinal acceleration
  ``a_k = (v_sim[k+1] - v_sim[k]) / Ts`` (m/s^2, the forward difference over
  the step k -> k+1; in prepared sections it is also what the sim node publishes
  on ``accel``, ``(v_plan[k, 1] - v_plan[k, 0]) / Ts``);
- lateral acceleration ``a_lat = v^2 kappa`` (m/s^2) and lateral jerk
  ``j_lat = d/dt (v^2 kappa) = 2 v a kappa + v^2 kappa_dot`` (m/s^3), of the
  simulated drive with its state's ``kappa = x_k[2]``, ``kappa_dot = x_k[3]``,
  and of the desired drive (the true lane centre driven at the same speeds)
  with ``kappa_true = ref_true[k, 1]``, ``kappa_dot_true = ref_true[k, 2]``;
  positive to the left (kappa > 0 curves left, as d > 0 is left);
- lateral offset ``d_k = x_k[0]`` (m) from the true centre.

Statistics pool the rows of all sections given: ``rms(x) = sqrt(mean(x^2))``,
``p95_abs(x) = percentile(|x|, 95)`` (numpy's default linear interpolation
between order statistics), ``peak_abs(x) = max |x|``, of the simulated values,
the desired values and the error (simulated minus desired); the peak
``max |d_k|``; and the time outside ``+-offset_limit_m``,
``Ts * #{k : |d_k| > limit}`` (s). With ``--settle`` the rows J leaves out are
left out here too (:func:`settled`), so the figures and J describe the same rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult

OFFSET_LIMIT_M = 0.3
PERCENTILE = 95.0


def longitudinal_acceleration(speed_mps: NDArray[np.float64], ts: float) -> NDArray[np.float64]:
    """``a_k = (v_{k+1} - v_k) / Ts`` (m/s^2) for k = 0..len(speed)-2."""
    speed = np.asarray(speed_mps, dtype=np.float64)
    if speed.ndim != 1 or speed.shape[0] < 2 or not ts > 0.0:
        raise ValueError(
            f"the acceleration needs >= 2 speeds and Ts > 0, got shape {speed.shape}, Ts={ts!r}"
        )
    return np.diff(speed) / ts


def lateral_acceleration(
    speed_mps: NDArray[np.float64], curvature: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``a_lat = v^2 kappa`` (m/s^2; v in m/s, kappa in 1/m)."""
    return np.square(speed_mps) * curvature


def lateral_jerk(
    speed_mps: NDArray[np.float64],
    accel_mps2: NDArray[np.float64],
    curvature: NDArray[np.float64],
    curvature_rate: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``j_lat = d/dt (v^2 kappa) = 2 v a kappa + v^2 kappa_dot`` (m/s^3; kappa_dot in 1/(m s))."""
    speed = np.asarray(speed_mps, dtype=np.float64)
    return 2.0 * speed * accel_mps2 * curvature + np.square(speed) * curvature_rate


def time_outside(offset_m: NDArray[np.float64], limit_m: float, ts: float) -> float:
    """Seconds with ``|d| > limit_m``: each row stands for one step of ``ts``."""
    if not limit_m > 0.0:
        raise ValueError(f"the offset limit must be > 0 m, got {limit_m!r}")
    return float(ts * np.count_nonzero(np.abs(offset_m) > limit_m))


class SectionDynamics(NamedTuple):
    """The per-row signals of one section's closed loop, rows k = 0..M-2."""

    name: str
    ts: float
    t_s: NDArray[np.float64]  # time of row k, s (bag time)
    speed_mps: NDArray[np.float64]
    accel_mps2: NDArray[np.float64]
    lateral_offset_m: NDArray[np.float64]  # d of the simulated drive
    lateral_accel_mps2: NDArray[np.float64]
    lateral_jerk_mps3: NDArray[np.float64]
    desired_lateral_accel_mps2: NDArray[np.float64]
    desired_lateral_jerk_mps3: NDArray[np.float64]

    @property
    def rows(self) -> int:
        return int(self.t_s.shape[0])


def section_dynamics(section: PreparedSection, result: ClosedLoopResult) -> SectionDynamics:
    """The driving-dynamics signals of ``result``, the closed loop of ``section``
    (:func:`~lat_sim.closed_loop.simulation.run_closed_loop`; all its rows or the first)."""
    m = int(result.states.shape[0])
    if m < 2 or m > section.steps or result.states.shape != (m, 4):
        raise ValueError(
            f"section {section.name!r} has {section.steps} rows; its closed loop has "
            f"states of shape {result.states.shape}"
        )
    rows = slice(0, m - 1)
    speed = section.v_sim[rows]
    accel = longitudinal_acceleration(section.v_sim[:m], section.ts)
    kappa, kappa_dot = result.states[rows, 2], result.states[rows, 3]
    kappa_true, kappa_dot_true = section.ref_true[rows, 1], section.ref_true[rows, 2]
    return SectionDynamics(
        name=section.name,
        ts=section.ts,
        t_s=section.t[rows],
        speed_mps=speed,
        accel_mps2=accel,
        lateral_offset_m=result.states[rows, 0],
        lateral_accel_mps2=lateral_acceleration(speed, kappa),
        lateral_jerk_mps3=lateral_jerk(speed, accel, kappa, kappa_dot),
        desired_lateral_accel_mps2=lateral_acceleration(speed, kappa_true),
        desired_lateral_jerk_mps3=lateral_jerk(speed, accel, kappa_true, kappa_dot_true),
    )


def settled(drive: SectionDynamics, first_row: int) -> SectionDynamics:
    """``drive`` without its first ``first_row`` rows (those J leaves out with ``--settle``;
    :func:`lat_sim.closed_loop.cost.settle_rows`); at least one row is kept."""
    if first_row <= 0:
        return drive
    if first_row >= drive.rows:
        raise ValueError(
            f"section {drive.name!r}: the settle time leaves out {first_row} of its "
            f"{drive.rows} rows; none would be left"
        )
    return SectionDynamics(
        drive.name, drive.ts, *(np.asarray(values)[first_row:] for values in drive[2:])
    )


def rms(values: NDArray[np.float64]) -> float:
    """``sqrt(mean(x^2))``."""
    return float(np.sqrt(np.mean(np.square(values))))


def p95_abs(values: NDArray[np.float64]) -> float:
    """The 95th percentile of ``|x|`` (numpy's linear interpolation)."""
    return float(np.percentile(np.abs(values), PERCENTILE))


class SignalComparison(NamedTuple):
    """A simulated signal against the desired one (same units as the signal)."""

    rms: float
    p95_abs: float
    error_rms: float
    error_p95_abs: float
    desired_rms: float
    desired_p95_abs: float
    peak_abs: float  # max |x| of the simulated signal

    @classmethod
    def of(cls, simulated: NDArray[np.float64], desired: NDArray[np.float64]) -> SignalComparison:
        error = simulated - desired
        return cls(
            rms=rms(simulated),
            p95_abs=p95_abs(simulated),
            error_rms=rms(error),
            error_p95_abs=p95_abs(error),
            desired_rms=rms(desired),
            desired_p95_abs=p95_abs(desired),
            peak_abs=float(np.max(np.abs(simulated))),
        )


class DrivingDynamics(NamedTuple):
    """The driving-dynamics figures of one planner on a set of sections (module docstring)."""

    rows: int
    duration_s: float
    lateral_acceleration_mps2: SignalComparison
    lateral_jerk_mps3: SignalComparison
    peak_abs_lateral_offset_m: float
    time_outside_offset_s: float
    offset_limit_m: float

    def as_json(self) -> dict[str, object]:
        """The report's form: the two signals as objects, the rest as numbers."""
        out = self._asdict()
        for name in ("lateral_acceleration_mps2", "lateral_jerk_mps3"):
            out[name] = out[name]._asdict()
        return out


def driving_dynamics(
    drives: Sequence[SectionDynamics], offset_limit_m: float = OFFSET_LIMIT_M
) -> DrivingDynamics:
    """The figures over the rows of all ``drives`` pooled (module docstring)."""
    if not drives:
        raise ValueError("driving dynamics need at least one section's closed loop")

    def pooled(field: str) -> NDArray[np.float64]:
        return np.concatenate([getattr(drive, field) for drive in drives])

    offset = pooled("lateral_offset_m")
    return DrivingDynamics(
        rows=int(offset.shape[0]),
        duration_s=float(sum(drive.rows * drive.ts for drive in drives)),
        lateral_acceleration_mps2=SignalComparison.of(
            pooled("lateral_accel_mps2"), pooled("desired_lateral_accel_mps2")
        ),
        lateral_jerk_mps3=SignalComparison.of(
            pooled("lateral_jerk_mps3"), pooled("desired_lateral_jerk_mps3")
        ),
        peak_abs_lateral_offset_m=float(np.max(np.abs(offset))),
        time_outside_offset_s=sum(
            time_outside(drive.lateral_offset_m, offset_limit_m, drive.ts) for drive in drives
        ),
        offset_limit_m=float(offset_limit_m),
    )
