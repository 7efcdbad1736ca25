"""The planner's topics: the one definition of what each message carries (design section 4).

Every field keeps its message type's own meaning, so a raw bag, RViz,
Foxglove and a vehicle stack work unchanged. Names are relative: a node
started with ``--ros-args -r __ns:=/car1`` lives entirely in ``/car1``
(``/diagnostics`` stays absolute, by convention).

Inputs of the planner node:

``odom`` (``nav_msgs/Odometry``): the vehicle as localisation reports it,
    exactly what raw bags hold as ``/vehicle/odom``. ``header.frame_id``
    ``odom`` (the frame of the lane model), ``child_frame_id`` ``base_link``;
    ``pose.pose``: position and yaw of the vehicle's reference point in
    ``odom``; ``twist.twist`` in ``base_link``: ``linear.x`` = speed v (m/s,
    > 0), ``angular.z`` = yaw rate (rad/s), from which kappa = yaw rate / v.
``lane_model`` (``nav_msgs/Path``): the estimated lane centre as geometry in
    ``odom`` (the raw bags' ``/lane_model``): poses ordered along the lane from
    where the estimate starts (behind, at or ahead of the vehicle) to its view
    range; ``header.stamp`` = time of the estimate. Only the positions are
    read (:mod:`lat_planner.lane_geometry` says why).
``longitudinal_plan`` (``trajectory_msgs/JointTrajectory``): joint
    ``arc_length``, N+1 points tau = 0..N, ``positions = [s_tau]`` (m, along
    the path, any origin), ``velocities = [v_tau]`` (m/s, > 0),
    ``time_from_start = tau Ts``; N and Ts must be the node's
    ``horizon_steps`` and ``sample_time``.
``accel`` (``geometry_msgs/AccelWithCovarianceStamped``, optional), as
    localisation stacks publish it, in ``base_link``: ``accel.accel.linear.x``
    = longitudinal acceleration a (m/s^2), ``accel.accel.angular.z`` = yaw
    acceleration alpha (rad/s^2); kappa_dot = (alpha - a kappa) / v.

A planning cycle runs for each stamp S at which both ``odom`` and
``longitudinal_plan`` (and ``accel`` if ``wait_for_accel``) have arrived,
against the newest lane estimate stamped at or before S
(:mod:`lat_planner.ros.lockstep_cycle` and :mod:`lat_planner.ros.timer_planning` have
the rules).

Outputs, stamped S:

``~/trajectory`` (``JointTrajectory``): joint ``curvature``; N+1 points tau
    = 0..N, ``positions = [kappa]`` (1/m), ``velocities = [kappa_dot]``
    (1/(m s)), ``accelerations = [kappa_ddot]`` (1/(m s^2), the planned
    input; empty on the last point, which has a state but no input),
    ``time_from_start = tau Ts``.
``~/path`` (``nav_msgs/Path``, frame ``odom``): the planned path as
    geometry: at tau, the lane estimate's point at the planned arc length,
    moved by the planned offset d_tau to its left, with yaw theta_tau.
``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``): one status per cycle,
    named after the node's full name: solve time, QP status, the source of
    kappa_dot, the lane stamp used, or the reason a cycle was skipped.

Exactness of a round trip (what makes a ROS replay differ from the offline
closed loop besides the geometry): float64 fields travel unchanged; headings
pass through quaternions (about 1 ulp); kappa through ``v kappa / v`` (at most
2 ulp); the stamp is ``round(t * 1e9)`` ns.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import AccelWithCovarianceStamped, PoseStamped, Quaternion
from nav_msgs.msg import Odometry, Path
from numpy.typing import NDArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from lat_planner.frenet_state import (
    Acceleration,
    FrenetStep,
    InputError,
    LongitudinalPlan,
    VehicleMotion,
    check_plan,
)
from lat_planner.ros.runtime import CDR_TYPESTORE
from lat_planner.stamps_and_frames import (
    join_ns,
    seconds_to_ns,
    split_ns,
    stamp_text,
    yaw_quaternion,
)
from lat_planner.stamps_and_frames import quaternion_yaw as planar_yaw
from lat_planner.topic_table import ACCEL, LANE_MODEL, LONGITUDINAL_PLAN, ODOM

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
ARC_LENGTH_JOINT = "arc_length"
CURVATURE_JOINT = "curvature"
QUATERNION_NORM_TOL = 1e-6


# -- small conversions -------------------------------------------------------


def stamp_to_ns(stamp: Any) -> int:
    return join_ns(stamp.sec, stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


def _duration(ns: int) -> Duration:
    sec, nanosec = split_ns(ns)
    return Duration(sec=sec, nanosec=nanosec)


def quaternion_yaw(q: Any) -> float:
    """Yaw of an orientation message (:func:`lat_planner.stamps_and_frames.quaternion_yaw`)."""
    return planar_yaw(q.x, q.y, q.z, q.w)


def _set_yaw(q: Quaternion, yaw_rad: float) -> None:
    q.x, q.y, q.z, q.w = yaw_quaternion(yaw_rad)


def _fail(topic: str, stamp_ns: int, problem: str) -> InputError:
    return InputError(f"{topic} at stamp {stamp_text(stamp_ns)}: {problem}")


def _unit_yaw(topic: str, stamp_ns: int, what: str, q: Any) -> float:
    values = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    if not np.all(np.isfinite(values)):
        raise _fail(topic, stamp_ns, f"{what} is not finite")
    norm = float(np.linalg.norm(values))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise _fail(topic, stamp_ns, f"{what} has norm {norm:.6g}, not a unit quaternion")
    return quaternion_yaw(q)


# -- decoding (planner side) -------------------------------------------------


def decode_odometry(msg: Any, topic: str = ODOM.name) -> VehicleMotion:
    """The vehicle's pose in ``odom`` and its speed and yaw rate; InputError if unusable."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    pose, twist = msg.pose.pose, msg.twist.twist
    motion = VehicleMotion(
        stamp_ns,
        float(pose.position.x),
        float(pose.position.y),
        _unit_yaw(topic, stamp_ns, "pose.pose.orientation", pose.orientation),
        float(twist.linear.x),
        float(twist.angular.z),
    )
    values = [motion.x_m, motion.y_m, motion.speed_mps, motion.yaw_rate_radps]
    if not np.all(np.isfinite(values)):
        raise _fail(topic, stamp_ns, "position or twist is not finite")
    if not motion.speed_mps > 0.0:
        raise _fail(
            topic, stamp_ns, f"speed twist.linear.x = {motion.speed_mps} m/s; planning needs v > 0"
        )
    return motion


class LaneEstimate(NamedTuple):
    """A lane model message as the planner keeps it: stamp, frame and its positions."""

    stamp_ns: int
    frame_id: str
    points_xy: NDArray[np.float64]  # (P, 2)


def decode_lane_model(
    msg: Any, topic: str = LANE_MODEL.name, max_points: int | None = None
) -> LaneEstimate:
    """The positions of a lane path (``rclpy`` or rosbags message); InputError if unusable,
    or if it has more than ``max_points`` poses (checked before any is read: the work
    of a cycle stays bounded)."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    poses = msg.poses
    if max_points is not None and len(poses) > max_points:
        raise _fail(
            topic, stamp_ns, f"has {len(poses)} poses, more than max_lane_points = {max_points}"
        )
    if len(poses) < 2:
        raise _fail(topic, stamp_ns, f"has {len(poses)} poses, a lane needs several")
    points = np.array([(p.pose.position.x, p.pose.position.y) for p in poses], dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise _fail(topic, stamp_ns, f"position of pose {int(bad[0])} is not finite")
    return LaneEstimate(stamp_ns, str(msg.header.frame_id), points)


def decode_longitudinal_plan(
    msg: Any, horizon_steps: int, sample_time_s: float, topic: str = LONGITUDINAL_PLAN.name
) -> LongitudinalPlan:
    """Arc lengths and speeds of the N+1 plan points; InputError unless N, Ts and joint fit."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    if list(msg.joint_names) != [ARC_LENGTH_JOINT]:
        raise _fail(
            topic,
            stamp_ns,
            f"joint_names must be ['{ARC_LENGTH_JOINT}'], got {list(msg.joint_names)}",
        )
    n = int(horizon_steps)
    if len(msg.points) != n + 1:
        raise _fail(
            topic,
            stamp_ns,
            f"has {len(msg.points)} points; horizon_steps = {n} needs {n + 1} (tau = 0..N)",
        )
    step_ns = seconds_to_ns(sample_time_s)
    arc = np.empty(n + 1)
    speed = np.empty(n + 1)
    for tau, point in enumerate(msg.points):
        if len(point.positions) != 1 or len(point.velocities) != 1:
            raise _fail(topic, stamp_ns, f"point {tau} needs one position and one velocity")
        offset = join_ns(point.time_from_start.sec, point.time_from_start.nanosec)
        if abs(offset - tau * step_ns) > 1:
            raise _fail(
                topic,
                stamp_ns,
                f"point {tau} time_from_start is {stamp_text(offset)} s, not {tau} * "
                f"sample_time = {tau * sample_time_s:.6g} s",
            )
        arc[tau] = point.positions[0]
        speed[tau] = point.velocities[0]
    plan = LongitudinalPlan(stamp_ns, arc, speed)
    check_plan(plan, n, f"{topic} at stamp {stamp_text(stamp_ns)}")
    return plan


class PlanPoints(NamedTuple):
    """A longitudinal plan of any number of points as it came (timer mode resamples it:
    :func:`lat_planner.timer_cycle.resample_longitudinal_plan`)."""

    stamp_ns: int
    offsets_s: NDArray[np.float64]  # time_from_start of each point, s
    arc_length_m: NDArray[np.float64]
    speed_mps: NDArray[np.float64]


def decode_plan_points(msg: Any, topic: str = LONGITUDINAL_PLAN.name) -> PlanPoints:
    """The points of a ``longitudinal_plan`` whatever their number and spacing; InputError
    unless the joint is ``arc_length`` and each point has one position and one velocity
    (the resampling checks the rest)."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    if list(msg.joint_names) != [ARC_LENGTH_JOINT]:
        raise _fail(
            topic,
            stamp_ns,
            f"joint_names must be ['{ARC_LENGTH_JOINT}'], got {list(msg.joint_names)}",
        )
    count = len(msg.points)
    offsets, arc, speed = np.empty(count), np.empty(count), np.empty(count)
    for i, point in enumerate(msg.points):
        if len(point.positions) != 1 or len(point.velocities) != 1:
            raise _fail(topic, stamp_ns, f"point {i} needs one position and one velocity")
        offsets[i] = join_ns(point.time_from_start.sec, point.time_from_start.nanosec) / 1e9
        arc[i] = point.positions[0]
        speed[i] = point.velocities[0]
    return PlanPoints(stamp_ns, offsets, arc, speed)


def decode_accel(msg: Any, topic: str = ACCEL.name) -> Acceleration:
    """Longitudinal and yaw acceleration; InputError if not finite."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    accel = msg.accel.accel
    values = (float(accel.linear.x), float(accel.angular.z))
    if not np.all(np.isfinite(values)):
        raise _fail(topic, stamp_ns, "accel.accel.linear.x or angular.z is not finite")
    return Acceleration(stamp_ns, *values)


# -- encoding (sim and play side: what a vehicle publishes) ------------------


def encode_odometry(stamp_ns: int, motion: VehicleMotion, out: Odometry | None = None) -> Odometry:
    """``odom`` of a vehicle at ``motion`` (refills ``out`` if given)."""
    msg = out if out is not None else Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = ODOM_FRAME
    msg.child_frame_id = BASE_FRAME
    pose = msg.pose.pose
    pose.position.x = float(motion.x_m)
    pose.position.y = float(motion.y_m)
    _set_yaw(pose.orientation, motion.yaw_rad)
    msg.twist.twist.linear.x = float(motion.speed_mps)
    msg.twist.twist.angular.z = float(motion.yaw_rate_radps)
    return msg


def encode_accel(
    stamp_ns: int, accel: Acceleration, out: AccelWithCovarianceStamped | None = None
) -> AccelWithCovarianceStamped:
    msg = out if out is not None else AccelWithCovarianceStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = BASE_FRAME
    msg.accel.accel.linear.x = float(accel.longitudinal_mps2)
    msg.accel.accel.angular.z = float(accel.yaw_acceleration_radps2)
    return msg


def _trajectory_points(
    msg: JointTrajectory, count: int, step_ns: int
) -> list[JointTrajectoryPoint]:
    points = msg.points
    if len(points) != count or (
        count > 1
        and join_ns(points[1].time_from_start.sec, points[1].time_from_start.nanosec) != step_ns
    ):
        msg.points = [
            JointTrajectoryPoint(time_from_start=_duration(tau * step_ns)) for tau in range(count)
        ]
    points_now: list[JointTrajectoryPoint] = msg.points  # typed: the messages are untyped
    return points_now


def encode_longitudinal_plan(
    stamp_ns: int,
    arc_length_m: NDArray[np.float64],
    speed_mps: NDArray[np.float64],
    sample_time_s: float,
    out: JointTrajectory | None = None,
) -> JointTrajectory:
    """``longitudinal_plan`` with N+1 points (refills ``out`` if given)."""
    msg = out if out is not None else JointTrajectory()
    msg.joint_names = [ARC_LENGTH_JOINT]
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = BASE_FRAME
    points = _trajectory_points(msg, arc_length_m.shape[0], seconds_to_ns(sample_time_s))
    for point, s, v in zip(points, arc_length_m.tolist(), speed_mps.tolist(), strict=True):
        point.positions = [s]
        point.velocities = [v]
    return msg


def _path_poses(path: Path, count: int) -> list[PoseStamped]:
    if len(path.poses) != count:
        path.poses = [PoseStamped() for _ in range(count)]
    poses: list[PoseStamped] = path.poses  # typed: the messages are untyped
    return poses


def encode_path(
    stamp_ns: int,
    points_xy: NDArray[np.float64],
    headings_rad: NDArray[np.float64],
    frame_id: str = ODOM_FRAME,
    out: Path | None = None,
) -> Path:
    """A ``nav_msgs/Path`` of points with headings (lane models, centre lines, plans)."""
    msg = out if out is not None else Path()
    stamp = ns_to_stamp(stamp_ns)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    for pose_stamped, (x, y), yaw in zip(
        _path_poses(msg, points_xy.shape[0]), points_xy.tolist(), headings_rad.tolist(), strict=True
    ):
        pose_stamped.header.stamp = stamp
        pose_stamped.header.frame_id = frame_id
        pose_stamped.pose.position.x = x
        pose_stamped.pose.position.y = y
        _set_yaw(pose_stamped.pose.orientation, yaw)
    return msg


# -- outputs of the planner --------------------------------------------------


def encode_trajectory(
    stamp_ns: int,
    states: NDArray[np.float64],
    inputs: NDArray[np.float64],
    sample_time_s: float,
    out: JointTrajectory | None = None,
) -> JointTrajectory:
    """``~/trajectory``: kappa, kappa_dot, kappa_ddot at tau = 0..N (refills ``out``)."""
    msg = out if out is not None else JointTrajectory()
    msg.joint_names = [CURVATURE_JOINT]
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = BASE_FRAME
    n = inputs.shape[0]
    points = _trajectory_points(msg, n + 1, seconds_to_ns(sample_time_s))
    accelerations = inputs.tolist()
    for tau, (kappa, kappa_dot) in enumerate(states[:, 2:4].tolist()):
        point = points[tau]
        point.positions = [kappa]
        point.velocities = [kappa_dot]
        point.accelerations = [accelerations[tau]] if tau < n else []
    return msg


def planned_path_geometry(
    step: FrenetStep, plan: LongitudinalPlan, states: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points (N+1, 2) in ``odom`` and yaws of the plan: the lane estimate's point at the
    planned arc length, moved by the planned d to its left, heading theta."""
    arc = step.foot.arc_length_m + plan.arc_length_m - plan.arc_length_m[0]
    centre, heading = step.lane.position(arc)
    normal = np.column_stack([-np.sin(heading), np.cos(heading)])
    return centre + states[:, :1] * normal, states[:, 1]


class DecodedTrajectory(NamedTuple):
    stamp_ns: int
    curvature: NDArray[np.float64]  # (N+1, 3): kappa, kappa_dot, kappa_ddot (NaN at tau = N)

    @property
    def first_input(self) -> float:
        return float(self.curvature[0, 2])


def decode_trajectory(msg: Any, topic: str = "trajectory") -> DecodedTrajectory:
    stamp_ns = stamp_to_ns(msg.header.stamp)
    if list(msg.joint_names) != [CURVATURE_JOINT] or not msg.points:
        raise _fail(topic, stamp_ns, f"needs joint '{CURVATURE_JOINT}' and points")
    rows = np.full((len(msg.points), 3), np.nan)
    for tau, point in enumerate(msg.points):
        if len(point.positions) != 1 or len(point.velocities) != 1:
            raise _fail(topic, stamp_ns, f"point {tau} needs one position and one velocity")
        rows[tau, 0] = point.positions[0]
        rows[tau, 1] = point.velocities[0]
        if len(point.accelerations):
            rows[tau, 2] = point.accelerations[0]
    return DecodedTrajectory(stamp_ns, rows)


# -- serialized messages: CDR bytes through rosbags (the nodes' hot path) ----
#
# The planner and the sim publish bytes (``Publisher.publish(bytes)``, rclpy's
# raw publishing) and decode what they receive with rosbags' CDR
# deserialiser: the same field values as the message objects above
# (test_topics compares them field by field), without rclpy's conversion of
# every field to a Python object and back (about 3 times the time for a
# 31-point JointTrajectory). A :class:`CdrWriter` refills rosbags messages it
# keeps, so each node owns its writer (not shared between threads).

_TYPES = CDR_TYPESTORE.types
_EMPTY = np.empty(0)
TYPE_NAMES = {
    Odometry: ODOM.type_name,
    AccelWithCovarianceStamped: ACCEL.type_name,
    JointTrajectory: LONGITUDINAL_PLAN.type_name,
    Path: LANE_MODEL.type_name,
}


def _cdr_header(frame_id: str) -> Any:
    return _TYPES["std_msgs/msg/Header"](
        stamp=_TYPES["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=frame_id
    )


def _cdr_stamp(header: Any, stamp_ns: int) -> None:
    header.stamp.sec, header.stamp.nanosec = split_ns(stamp_ns)


def _cdr_vector(name: str) -> Any:
    return _TYPES[f"geometry_msgs/msg/{name}"](x=0.0, y=0.0, z=0.0)


def _cdr_pose() -> Any:
    return _TYPES["geometry_msgs/msg/Pose"](
        position=_cdr_vector("Point"),
        orientation=_TYPES["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )


def _cdr_set_yaw(q: Any, yaw_rad: float) -> None:
    q.x, q.y, q.z, q.w = yaw_quaternion(yaw_rad)


class CdrWriter:
    """The topics' messages as CDR bytes (rosbags), from rosbags messages kept and refilled."""

    def __init__(self) -> None:
        self._odometry: Any = None
        self._accel: Any = None
        self._trajectories: dict[str, tuple[tuple[int, int, int], Any]] = {}
        self._paths: dict[str, Any] = {}
        self._diagnostics: Any = None

    @staticmethod
    def _serialize(msg: Any) -> bytes:
        return bytes(CDR_TYPESTORE.serialize_cdr(msg, msg.__msgtype__))

    def odometry(self, stamp_ns: int, motion: VehicleMotion) -> bytes:
        """:func:`encode_odometry`, serialized."""
        if self._odometry is None:
            self._odometry = _TYPES["nav_msgs/msg/Odometry"](
                header=_cdr_header(ODOM_FRAME),
                child_frame_id=BASE_FRAME,
                pose=_TYPES["geometry_msgs/msg/PoseWithCovariance"](
                    pose=_cdr_pose(), covariance=np.zeros(36)
                ),
                twist=_TYPES["geometry_msgs/msg/TwistWithCovariance"](
                    twist=_TYPES["geometry_msgs/msg/Twist"](
                        linear=_cdr_vector("Vector3"), angular=_cdr_vector("Vector3")
                    ),
                    covariance=np.zeros(36),
                ),
            )
        msg = self._odometry
        _cdr_stamp(msg.header, stamp_ns)
        pose = msg.pose.pose
        pose.position.x = float(motion.x_m)
        pose.position.y = float(motion.y_m)
        _cdr_set_yaw(pose.orientation, motion.yaw_rad)
        msg.twist.twist.linear.x = float(motion.speed_mps)
        msg.twist.twist.angular.z = float(motion.yaw_rate_radps)
        return self._serialize(msg)

    def accel(self, stamp_ns: int, accel: Acceleration) -> bytes:
        """:func:`encode_accel`, serialized."""
        if self._accel is None:
            self._accel = _TYPES["geometry_msgs/msg/AccelWithCovarianceStamped"](
                header=_cdr_header(BASE_FRAME),
                accel=_TYPES["geometry_msgs/msg/AccelWithCovariance"](
                    accel=_TYPES["geometry_msgs/msg/Accel"](
                        linear=_cdr_vector("Vector3"), angular=_cdr_vector("Vector3")
                    ),
                    covariance=np.zeros(36),
                ),
            )
        msg = self._accel
        _cdr_stamp(msg.header, stamp_ns)
        msg.accel.accel.linear.x = float(accel.longitudinal_mps2)
        msg.accel.accel.angular.z = float(accel.yaw_acceleration_radps2)
        return self._serialize(msg)

    def _trajectory(self, joint: str, count: int, step_ns: int, inputs: int) -> Any:
        """A JointTrajectory of ``count`` points ``step_ns`` apart, the first ``inputs`` with
        one acceleration (refilled by the caller)."""
        shape = (count, step_ns, inputs)
        kept = self._trajectories.get(joint)
        if kept is not None and kept[0] == shape:
            return kept[1]
        points = []
        for tau in range(count):
            sec, nanosec = split_ns(tau * step_ns)
            points.append(
                _TYPES["trajectory_msgs/msg/JointTrajectoryPoint"](
                    positions=np.zeros(1),
                    velocities=np.zeros(1),
                    accelerations=np.zeros(1) if tau < inputs else _EMPTY,
                    effort=_EMPTY,
                    time_from_start=_TYPES["builtin_interfaces/msg/Duration"](
                        sec=sec, nanosec=nanosec
                    ),
                )
            )
        msg = _TYPES["trajectory_msgs/msg/JointTrajectory"](
            header=_cdr_header(BASE_FRAME), joint_names=[joint], points=points
        )
        self._trajectories[joint] = (shape, msg)
        return msg

    def longitudinal_plan(
        self,
        stamp_ns: int,
        arc_length_m: NDArray[np.float64],
        speed_mps: NDArray[np.float64],
        sample_time_s: float,
    ) -> bytes:
        """:func:`encode_longitudinal_plan`, serialized."""
        count = arc_length_m.shape[0]
        msg = self._trajectory(ARC_LENGTH_JOINT, count, seconds_to_ns(sample_time_s), 0)
        _cdr_stamp(msg.header, stamp_ns)
        for point, s, v in zip(msg.points, arc_length_m.tolist(), speed_mps.tolist(), strict=True):
            point.positions[0] = s
            point.velocities[0] = v
        return self._serialize(msg)

    def trajectory(
        self,
        stamp_ns: int,
        states: NDArray[np.float64],
        inputs: NDArray[np.float64],
        sample_time_s: float,
    ) -> bytes:
        """:func:`encode_trajectory`, serialized."""
        n = inputs.shape[0]
        msg = self._trajectory(CURVATURE_JOINT, n + 1, seconds_to_ns(sample_time_s), n)
        _cdr_stamp(msg.header, stamp_ns)
        points = msg.points
        for point, (kappa, kappa_dot) in zip(points, states[:, 2:4].tolist(), strict=True):
            point.positions[0] = kappa
            point.velocities[0] = kappa_dot
        for point, u in zip(points, inputs.tolist(), strict=False):
            point.accelerations[0] = u
        return self._serialize(msg)

    def path(
        self,
        stamp_ns: int,
        points_xy: NDArray[np.float64],
        headings_rad: NDArray[np.float64],
        frame_id: str = ODOM_FRAME,
        key: str = "path",
    ) -> bytes:
        """:func:`encode_path`, serialized (``key`` names a message kept of its own)."""
        msg: Any = self._paths.get(key)  # a rosbags nav_msgs/msg/Path
        count = points_xy.shape[0]
        if msg is None or len(msg.poses) != count:
            header = _cdr_header(frame_id)  # the path's and every pose's: the same values
            poses = [
                _TYPES["geometry_msgs/msg/PoseStamped"](header=header, pose=_cdr_pose())
                for _ in range(count)
            ]
            msg = self._paths[key] = _TYPES["nav_msgs/msg/Path"](header=header, poses=poses)
        msg.header.frame_id = frame_id
        _cdr_stamp(msg.header, stamp_ns)
        for pose_stamped, (x, y), yaw in zip(
            msg.poses, points_xy.tolist(), headings_rad.tolist(), strict=True
        ):
            pose = pose_stamped.pose
            pose.position.x = x
            pose.position.y = y
            _cdr_set_yaw(pose.orientation, yaw)
        return self._serialize(msg)

    def diagnostics(
        self,
        stamp_ns: int,
        level: int | bytes,
        name: str,
        message: str,
        values: list[tuple[str, str]],
    ) -> bytes:
        """A ``DiagnosticArray`` of one status (``hardware_id`` = ``name``), serialized."""
        array = self._diagnostics
        if array is None:
            status = _TYPES["diagnostic_msgs/msg/DiagnosticStatus"](
                level=0, name="", message="", hardware_id="", values=[]
            )
            array = self._diagnostics = _TYPES["diagnostic_msgs/msg/DiagnosticArray"](
                header=_cdr_header(""), status=[status]
            )
        status = array.status[0]
        status.level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
        status.name = status.hardware_id = name
        status.message = message
        pairs = status.values
        if len(pairs) != len(values):
            pairs[:] = [_TYPES["diagnostic_msgs/msg/KeyValue"](key="", value="") for _ in values]
        for pair, (key, value) in zip(pairs, values, strict=True):
            pair.key = key
            pair.value = value
        _cdr_stamp(array.header, stamp_ns)
        return self._serialize(array)


class CdrReader:
    """Decodes CDR bytes of one message type with rosbags' deserialiser (several times
    faster than rclpy's message objects), or with rclpy's where rosbags refuses them:
    rclpy's own serializer leaves spare bytes after each empty float64[] (a
    JointTrajectory point's effort) and rosbags checks the length. After such a message
    rclpy's decoder goes first for the next ``RCLPY_FIRST_MESSAGES`` (a publisher of
    rclpy messages pays no failed attempt each time), then rosbags' again. Both give the
    same field values; raises what the second decoder raised when neither reads it."""

    RCLPY_FIRST_MESSAGES = 100

    def __init__(self, msg_type: type, type_name: str | None = None) -> None:
        self.msg_type = msg_type
        self.type_name = type_name or TYPE_NAMES[msg_type]
        self._rclpy_first = 0  # messages left for which rclpy's decoder goes first

    def _rosbags(self, data: bytes) -> Any:
        return CDR_TYPESTORE.deserialize_cdr(data, self.type_name)

    def _rclpy(self, data: bytes) -> Any:
        from rclpy.serialization import deserialize_message

        return deserialize_message(data, self.msg_type)

    def __call__(self, data: bytes) -> Any:
        if self._rclpy_first:
            self._rclpy_first -= 1
            try:
                return self._rclpy(data)
            except Exception:
                return self._rosbags(data)
        try:
            return self._rosbags(data)
        except Exception:
            msg = self._rclpy(data)
            self._rclpy_first = self.RCLPY_FIRST_MESSAGES
            return msg
