"""The inputs of a timer-mode planning cycle (design section 4, ``cycle_mode: timer``); no ROS.

A vehicle's sensors do not share stamps: odometry comes at 50 Hz, the camera's
lane estimate at 15 Hz stamped at capture and delivered late, a longitudinal
plan (if any) at its own rate. A timer cycle at clock time t therefore plans
from the newest fresh input of each kind, brought to t:

* the lane estimate, if it is in the vehicle frame (odometry's
  ``child_frame_id``) at its stamp, is moved into ``odom`` with the odometry
  pose at that stamp, interpolated from a short history
  (:func:`lane_in_odom_frame`; there is no tf2 wheel on PyPI, and this is the
  only transform the planner needs);
* the longitudinal profile is the plan resampled to the N+1 points at Ts from
  t (:func:`resample_longitudinal_plan`), or without a fresh plan a
  constant-acceleration profile from the odometry speed
  (:func:`constant_acceleration_plan`);
* the vehicle state at the odometry stamp is advanced to t by eq. 1
  (:func:`advance_motion`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_planner.frenet_state import InputError, LongitudinalPlan, VehicleMotion
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_planner.topic_table import LONGITUDINAL_PLAN
from lat_planner.vehicle_model import discrete_model, step

# The slowest speed a constant-acceleration profile plans with (eq. 1 needs v > 0;
# a decelerating profile is held here instead of reaching 0).
MIN_PROFILE_SPEED_MPS = 0.1


class Pose2D(NamedTuple):
    """A planar pose in ``odom``: position (m) and yaw (rad)."""

    x_m: float
    y_m: float
    yaw_rad: float


class OdometryHistory:
    """The odometry of the last ``span_s`` seconds (by stamp), oldest first.

    Messages come in stamp order from one source; one older than the newest is
    refused by :meth:`add` (the caller reports it), so the history stays sorted."""

    def __init__(self, span_s: float) -> None:
        self.span_ns = round(span_s * NS_PER_S)
        self._motions: deque[VehicleMotion] = deque()

    def __len__(self) -> int:
        return len(self._motions)

    @property
    def newest(self) -> VehicleMotion | None:
        return self._motions[-1] if self._motions else None

    def add(self, motion: VehicleMotion) -> bool:
        """Keep ``motion``; False (and nothing kept) if it is not newer than the newest."""
        if self._motions and motion.stamp_ns <= self._motions[-1].stamp_ns:
            return False
        self._motions.append(motion)
        while self._motions[-1].stamp_ns - self._motions[0].stamp_ns > self.span_ns:
            self._motions.popleft()
        return True

    def pose_at(self, stamp_ns: int) -> Pose2D:
        """The pose at ``stamp_ns``, linear in position and (unwrapped) yaw between the two
        messages around it; InputError outside the history (no extrapolation: a lane
        stamped after the newest odometry waits for the next cycle)."""
        motions = self._motions
        if not motions or not motions[0].stamp_ns <= stamp_ns <= motions[-1].stamp_ns:
            span = (
                f"[{stamp_text(motions[0].stamp_ns)}, {stamp_text(motions[-1].stamp_ns)}]"
                if motions
                else "empty"
            )
            raise InputError(
                f"no odometry pose at stamp {stamp_text(stamp_ns)}: the odometry history "
                f"is {span} (odom_history)"
            )
        stamps = np.fromiter((m.stamp_ns for m in motions), dtype=np.int64, count=len(motions))
        i = int(np.searchsorted(stamps, stamp_ns, side="left"))
        after = motions[i]
        if after.stamp_ns == stamp_ns or i == 0:
            return Pose2D(after.x_m, after.y_m, after.yaw_rad)
        before = motions[i - 1]
        w = (stamp_ns - before.stamp_ns) / (after.stamp_ns - before.stamp_ns)
        turn = math.remainder(after.yaw_rad - before.yaw_rad, 2.0 * math.pi)
        return Pose2D(
            before.x_m + w * (after.x_m - before.x_m),
            before.y_m + w * (after.y_m - before.y_m),
            before.yaw_rad + w * turn,
        )


def lane_in_odom_frame(
    points_xy: NDArray[np.float64], stamp_ns: int, history: OdometryHistory
) -> NDArray[np.float64]:
    """Lane points given in the vehicle frame at ``stamp_ns`` (the camera's), in ``odom``:
    ``p_odom = t + R(yaw) p_vehicle`` with the pose (t, yaw) interpolated from
    ``history`` at that stamp (:meth:`OdometryHistory.pose_at`; InputError outside it)."""
    pose = history.pose_at(stamp_ns)
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    rotation = np.array([[c, -s], [s, c]])
    moved: NDArray[np.float64] = points_xy @ rotation.T + np.array([pose.x_m, pose.y_m])
    return moved


def resample_longitudinal_plan(
    plan_stamp_ns: int,
    offsets_s: NDArray[np.float64],
    arc_length_m: NDArray[np.float64],
    speed_mps: NDArray[np.float64],
    cycle_ns: int,
    horizon_steps: int,
    sample_time_s: float,
    what: str = LONGITUDINAL_PLAN.name,
) -> LongitudinalPlan:
    """A longitudinal plan of any number of points at any spacing as the N+1 points at Ts
    from the cycle time.

    Rule: point i of the plan is at ``t_i = plan stamp + offsets_s[i]``
    (``time_from_start``), strictly increasing; step tau is at ``cycle + tau Ts``. Its
    speed is linear in time between the two points around it, and held at the first
    (last) point's speed before (after) them; its arc length is linear between the
    points, and continued with that held speed outside them. One point is a constant
    speed. InputError for no point, times not increasing, arc lengths decreasing,
    speeds not > 0 or anything not finite."""
    t = np.asarray(offsets_s, dtype=np.float64)
    s = np.asarray(arc_length_m, dtype=np.float64)
    v = np.asarray(speed_mps, dtype=np.float64)
    if t.size == 0 or t.shape != s.shape or t.shape != v.shape:
        raise InputError(f"{what}: needs one or more points with one position and velocity")
    if not (np.isfinite(t).all() and np.isfinite(s).all() and np.isfinite(v).all()):
        raise InputError(f"{what}: a time_from_start, position or velocity is not finite")
    if np.any(np.diff(t) <= 0.0):
        raise InputError(f"{what}: time_from_start must increase from point to point")
    if np.any(np.diff(s) < 0.0):
        raise InputError(f"{what}: positions decrease (arc length must not)")
    if np.any(v <= 0.0):
        raise InputError(f"{what}: a velocity is <= 0 m/s")
    at = (cycle_ns - plan_stamp_ns) / NS_PER_S + np.arange(horizon_steps + 1) * sample_time_s
    speed = np.interp(at, t, v)
    arc = np.interp(at, t, s)
    before, after = at < t[0], at > t[-1]
    arc[before] = s[0] - v[0] * (t[0] - at[before])
    arc[after] = s[-1] + v[-1] * (at[after] - t[-1])
    return LongitudinalPlan(cycle_ns, arc, speed)


def constant_acceleration_plan(
    stamp_ns: int,
    speed_mps: float,
    accel_mps2: float,
    horizon_steps: int,
    sample_time_s: float,
) -> LongitudinalPlan:
    """The profile without a longitudinal plan: ``v_tau = max(v + a tau Ts,
    MIN_PROFILE_SPEED_MPS)`` (a = 0: constant speed), ``s_0 = 0`` and ``s`` the
    trapezoid sum of the speeds (exact while v is linear)."""
    speed = np.maximum(
        speed_mps + accel_mps2 * np.arange(horizon_steps + 1) * sample_time_s,
        MIN_PROFILE_SPEED_MPS,
    )
    arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * sample_time_s)))
    return LongitudinalPlan(stamp_ns, arc, speed)


class AdvancedState(NamedTuple):
    motion: VehicleMotion  # at the cycle time; yaw_rate = v kappa of the advanced kappa
    curvature_rate: float  # kappa_dot at the cycle time


def advance_motion(
    motion: VehicleMotion, curvature_rate: float, curvature_accel: float, to_stamp_ns: int
) -> AdvancedState:
    """The vehicle state at the odometry stamp brought to ``to_stamp_ns`` by eq. 1.

    Eq. 1 is taken against the straight reference through the vehicle's position along
    its heading at the odometry stamp (theta_ref = yaw there): the state [d, theta,
    kappa, kappa_dot] = [0, 0, kappa, kappa_dot] is stepped by the exact hold of
    ``discrete_model(v, dt)`` with the input ``curvature_accel`` (the previous plan's
    kappa_ddot, 0 without one), so the vehicle moves ``v dt`` along that heading and d
    across it; speed held. ``dt`` may be negative (an odometry stamp slightly ahead)."""
    dt = (to_stamp_ns - motion.stamp_ns) / NS_PER_S
    if dt == 0.0:
        return AdvancedState(motion, curvature_rate)
    v = motion.speed_mps
    state = np.array([0.0, 0.0, motion.curvature, curvature_rate])
    d, theta, kappa, kappa_dot = step(discrete_model(v, dt), state, curvature_accel, 0.0)
    c, s = math.cos(motion.yaw_rad), math.sin(motion.yaw_rad)
    forward = v * dt
    advanced = VehicleMotion(
        to_stamp_ns,
        motion.x_m + c * forward - s * d,
        motion.y_m + s * forward + c * d,
        motion.yaw_rad + theta,
        v,
        v * kappa,
    )
    return AdvancedState(advanced, float(kappa_dot))
