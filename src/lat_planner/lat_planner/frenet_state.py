"""The planner's problem of one step from what a vehicle knows (design section 4); no ROS.

A vehicle stack gives the planner its pose and motion in frame ``odom``, the
lane centre estimated by the camera as geometry in ``odom``, and the
longitudinal plan (arc lengths and speeds over the horizon). From these the
planner builds the problem of paper eq. 3 itself:

* ``d``: the signed lateral offset of the vehicle from the lane estimate
  (positive to the left), by projecting its position onto the estimate
  (:mod:`lat_planner.lane_geometry`, the same reader ``prepare`` uses);
* ``theta``: the vehicle's yaw, on the 2 pi branch nearest the lane heading at
  the foot point (only differences of headings enter eq. 3);
* ``kappa = yaw rate / v`` (the driven curvature of a planar vehicle);
* ``kappa_dot``: from a measured yaw acceleration ``alpha`` and longitudinal
  acceleration ``a`` (``d(v kappa)/dt = a kappa + v kappa_dot``, so
  ``kappa_dot = (alpha - a kappa) / v``), else from the planner's own previous
  plan at this time, else 0 (:class:`CurvatureRateSource` says which);
* the reference of eq. 4 ``[theta_ref, kappa_ref, kappa_dot_ref]`` read at the
  planned positions ``s_foot + (s_tau - s_0)`` along the estimate, with
  ``kappa_dot_ref = dkappa/ds * v_tau``.

With the recorded data of ``prepare`` this is the offline reference switch
(eq. 8-9) made geometrically: offline, ``Delta_d`` is the offset of the true
centreline point and the reference is read from its foot point; here the
vehicle's own position is projected. The difference is second order in the
lateral offset and the heading error (measured per bag in the README).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_planner.errors import PlannerError
from lat_planner.lane_geometry import Foot, LanePath, LaneReaderOptions, read_lane
from lat_planner.qp import PlanningProblem
from lat_planner.topic_table import LONGITUDINAL_PLAN

DEFAULT_LANE_OPTIONS = LaneReaderOptions()


class InputError(PlannerError, ValueError):
    """An input cannot be used for planning; the message names what and why."""


class CurvatureRateSource(enum.Enum):
    """Where the initial ``kappa_dot`` of a cycle came from."""

    ACCEL = "accel"
    PREVIOUS_PLAN = "previous_plan"
    NONE = "none"


@dataclass(frozen=True)
class VehicleMotion:
    """The vehicle's pose in ``odom`` and its motion (an ``Odometry``'s content)."""

    stamp_ns: int
    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float
    yaw_rate_radps: float

    @property
    def curvature(self) -> float:
        """kappa = yaw rate / v (1/m)."""
        return self.yaw_rate_radps / self.speed_mps


@dataclass(frozen=True)
class Acceleration:
    """Longitudinal acceleration (m/s^2) and yaw acceleration (rad/s^2)."""

    stamp_ns: int
    longitudinal_mps2: float
    yaw_acceleration_radps2: float


@dataclass(frozen=True)
class LongitudinalPlan:
    """The longitudinal planner's horizon: N+1 points tau = 0..N, ``tau * Ts`` apart."""

    stamp_ns: int
    arc_length_m: NDArray[np.float64]  # (N+1,), increasing
    speed_mps: NDArray[np.float64]  # (N+1,), > 0

    @property
    def horizon_steps(self) -> int:
        return int(self.arc_length_m.shape[0]) - 1


@dataclass(frozen=True)
class PreviousPlan:
    """The planner's last published plan: stamp, Ts and its kappa_dot over tau = 0..N."""

    stamp_ns: int
    sample_time_s: float
    curvature_rate: NDArray[np.float64]  # (N+1,)
    curvature_accel: NDArray[np.float64] | None = None  # (N,): the inputs kappa_ddot

    def curvature_accel_at(self, stamp_ns: int) -> float:
        """The input kappa_ddot planned for ``stamp_ns`` (held over its step, as eq. 1
        holds it), 0 outside the plan or without its inputs."""
        if self.curvature_accel is None:
            return 0.0
        tau = math.floor((stamp_ns - self.stamp_ns) * 1e-9 / self.sample_time_s)
        if not 0 <= tau < self.curvature_accel.shape[0]:
            return 0.0
        return float(self.curvature_accel[tau])

    def curvature_rate_at(self, stamp_ns: int) -> float | None:
        """kappa_dot planned for ``stamp_ns`` (linear between plan points), None outside."""
        tau = (stamp_ns - self.stamp_ns) * 1e-9 / self.sample_time_s
        last = self.curvature_rate.shape[0] - 1
        if not 0.0 <= tau <= last:
            return None
        return float(np.interp(tau, np.arange(last + 1), self.curvature_rate))


def check_motion(motion: VehicleMotion, what: str = "odom") -> None:
    """Raise :class:`InputError` unless the pose and motion are finite and v > 0."""
    values = {
        "pose.position.x": motion.x_m,
        "pose.position.y": motion.y_m,
        "yaw": motion.yaw_rad,
        "twist.linear.x": motion.speed_mps,
        "twist.angular.z": motion.yaw_rate_radps,
    }
    for name, value in values.items():
        if not math.isfinite(value):
            raise InputError(f"{what}: {name} is {value}")
    if not motion.speed_mps > 0.0:
        raise InputError(
            f"{what}: speed twist.linear.x = {motion.speed_mps} m/s, the planner needs v > 0 "
            "(its model divides by v; stopped vehicles do not plan)"
        )


def check_plan(
    plan: LongitudinalPlan, horizon_steps: int, what: str = LONGITUDINAL_PLAN.name
) -> None:
    """Raise :class:`InputError` unless the plan has N+1 finite points, s increasing, v > 0."""
    s, v = plan.arc_length_m, plan.speed_mps
    if s.shape != (horizon_steps + 1,) or v.shape != s.shape:
        raise InputError(
            f"{what}: has {s.shape[0]} points, horizon_steps = {horizon_steps} needs "
            f"{horizon_steps + 1}"
        )
    for name, values in (("positions", s), ("velocities", v)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise InputError(f"{what}: {name} of point {int(bad[0])} is {values[bad[0]]}")
    if np.any(v <= 0.0):
        tau = int(np.argmax(v <= 0.0))
        raise InputError(f"{what}: velocity of point {tau} is {v[tau]} m/s, must be > 0")
    if np.any(np.diff(s) < 0.0):
        tau = int(np.argmax(np.diff(s) < 0.0)) + 1
        raise InputError(f"{what}: positions decrease at point {tau} (arc length must not)")


def curvature_rate(
    motion: VehicleMotion, accel: Acceleration | None, previous: PreviousPlan | None
) -> tuple[float, CurvatureRateSource]:
    """The initial kappa_dot and its source (module docstring)."""
    if accel is not None:
        value = (
            accel.yaw_acceleration_radps2 - accel.longitudinal_mps2 * motion.curvature
        ) / motion.speed_mps
        if math.isfinite(value):
            return value, CurvatureRateSource.ACCEL
    if previous is not None:
        planned = previous.curvature_rate_at(motion.stamp_ns)
        if planned is not None and math.isfinite(planned):
            return planned, CurvatureRateSource.PREVIOUS_PLAN
    return 0.0, CurvatureRateSource.NONE


def nearest_branch(angle: float, near: float) -> float:
    """``angle`` shifted by a multiple of 2 pi onto the branch nearest ``near``."""
    return angle + 2.0 * math.pi * round((near - angle) / (2.0 * math.pi))


class FrenetStep(NamedTuple):
    """What a planning cycle derived from its inputs (for the plan and for diagnostics)."""

    problem: PlanningProblem
    foot: Foot  # the vehicle's foot on the lane estimate
    lane: LanePath
    curvature_rate_source: CurvatureRateSource


def vehicle_on_lane(
    motion: VehicleMotion,
    lane_points_xy: NDArray[np.float64],
    lane_options: LaneReaderOptions = DEFAULT_LANE_OPTIONS,
) -> tuple[LanePath, Foot]:
    """The lane estimate read in the vehicle's frame and the vehicle's foot on it: the
    part of :func:`planning_problem` that needs neither the longitudinal plan nor the
    parameters (a node may do it as soon as the pose and the lane estimate are known)."""
    check_motion(motion)
    lane = read_lane(lane_points_xy, (motion.x_m, motion.y_m), motion.yaw_rad, lane_options)
    return lane, lane.foot((motion.x_m, motion.y_m))


def planning_problem(
    motion: VehicleMotion,
    lane_points_xy: NDArray[np.float64],
    plan: LongitudinalPlan,
    kappa_dot: float,
    curvature_rate_source: CurvatureRateSource,
    sample_time_s: float,
    u_min: float,
    u_max: float,
    lane_options: LaneReaderOptions = DEFAULT_LANE_OPTIONS,
    on_lane: tuple[LanePath, Foot] | None = None,
) -> FrenetStep:
    """The problem of eq. 3 at the vehicle's pose against one lane estimate (module
    docstring). Raises :class:`InputError` (or ``LaneGeometryError``) naming the problem:
    a lane that cannot be read, or one that does not reach the planned positions.
    ``on_lane``: :func:`vehicle_on_lane` of the same motion, lane points and options,
    done before (the same values as done here)."""
    lane, foot = on_lane or vehicle_on_lane(motion, lane_points_xy, lane_options)
    sigma = plan.arc_length_m - plan.arc_length_m[0]
    reference = lane.reference(foot.arc_length_m + sigma)
    if not np.all(reference.valid):
        tau = int(np.argmin(reference.valid))
        raise InputError(
            f"lane_model: the estimate does not reach the planned position of step {tau} "
            f"({reference.outside_m[tau]:+.1f} m beyond its points; continued at most "
            f"{lane_options.max_backward_m:g} m back and {lane_options.max_continuation_m:g} m "
            "ahead)"
        )
    theta_ref = np.unwrap(reference.heading_rad)
    theta = nearest_branch(motion.yaw_rad, float(theta_ref[0]))
    profile = np.column_stack(
        [theta_ref, reference.curvature_1pm, reference.curvature_slope_1pm2 * plan.speed_mps]
    )
    problem = PlanningProblem(
        speeds_mps=np.ascontiguousarray(plan.speed_mps[:-1]),
        reference=profile,
        initial_state=np.array([foot.offset_m, theta, motion.curvature, kappa_dot]),
        sample_time_s=float(sample_time_s),
        u_min=float(u_min),
        u_max=float(u_max),
    )
    return FrenetStep(problem, foot, lane, curvature_rate_source)
