"""Output converters: a planner node's output message -> the command the simulation
integrates (design section 11); no ROS.

A converter is a function ``(message, vehicle) -> Command``: ``message`` is the decoded
output (attribute access as in rclpy's message classes), ``vehicle`` the simulated
vehicle's state at the step (:class:`VehicleAtStep`). Built in:

* ``geometry_msgs/msg/TwistStamped``: curvature = angular.z / linear.x (the odometry's
  speed where |linear.x| < :data:`MIN_SPEED_MPS`);
* ``trajectory_msgs/msg/JointTrajectory``: this project's plan (joint ``curvature``;
  positions kappa, velocities kappa_dot, accelerations kappa_ddot): its first input
  kappa_ddot, exactly what the offline closed loop applies;
* ``nav_msgs/msg/Path``: the path's curvature at the vehicle (the heading change per arc
  length over the segments around the point nearest to the vehicle), in ``odom`` or in
  the vehicle frame.

Users add their own through the entry-point group ``lat_tuner.output_converters``: the
entry point's name is the message type (``my_msgs/msg/Steering``), its object the
converter function (docs/planner_spec.md has a complete example package).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from importlib import metadata
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_sim.errors import SimError

ENTRY_POINT_GROUP = "lat_tuner.output_converters"
MIN_SPEED_MPS = 0.1
CURVATURE_JOINT = "curvature"  # this project's plan (lat_planner.ros.topics)
ODOM_FRAME = "odom"


class ConverterError(SimError):
    """An output message that does not give a command (named by the caller)."""


class VehicleAtStep(NamedTuple):
    """The simulated vehicle at a step, as a converter may need it."""

    stamp_ns: int
    x_m: float  # pose in odom
    y_m: float
    yaw_rad: float
    speed_mps: float
    curvature: float  # the driven curvature (state kappa)
    curvature_rate: float  # kappa_dot


class Command(NamedTuple):
    """What the planner commands at a step: a curvature to drive over the next sample
    (``input`` None), or this project's first input kappa_ddot (``input``); ``path``: the
    planned path (x, y in odom) where the message carries one, for plots."""

    curvature: float
    input: float | None = None
    path: NDArray[np.float64] | None = None


Converter = Callable[[Any, VehicleAtStep], Command]


def twist_stamped(msg: Any, vehicle: VehicleAtStep) -> Command:
    """``geometry_msgs/msg/TwistStamped``: angular.z / linear.x."""
    speed = float(msg.twist.linear.x)
    if abs(speed) < MIN_SPEED_MPS:
        speed = vehicle.speed_mps
    if abs(speed) < MIN_SPEED_MPS:
        raise ConverterError("linear.x and the odometry's speed are both near 0")
    return Command(float(msg.twist.angular.z) / speed)


def joint_trajectory(msg: Any, vehicle: VehicleAtStep) -> Command:
    """``trajectory_msgs/msg/JointTrajectory``: this project's plan, its first input."""
    if list(msg.joint_names) != [CURVATURE_JOINT] or not len(msg.points):
        raise ConverterError(f"needs joint {CURVATURE_JOINT!r} and points")
    first = msg.points[0]
    if not len(first.positions):
        raise ConverterError("point 0 has no position")
    curvature = float(first.positions[0])
    u = float(first.accelerations[0]) if len(first.accelerations) else None
    return Command(curvature, u)


def path_curvature(msg: Any, vehicle: VehicleAtStep) -> Command:
    """``nav_msgs/msg/Path``: the curvature at the point nearest to the vehicle."""
    poses = msg.poses
    if len(poses) < 3:
        raise ConverterError(f"a path of {len(poses)} poses: at least 3 give a curvature")
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in poses], dtype=float)
    if str(msg.header.frame_id) in ("", ODOM_FRAME):
        origin = np.array([vehicle.x_m, vehicle.y_m])
    else:  # the vehicle frame: the vehicle at its origin
        origin = np.zeros(2)
    segments = np.diff(xy, axis=0)
    lengths = np.hypot(segments[:, 0], segments[:, 1])
    if np.any(lengths <= 0.0):
        raise ConverterError("the path has two equal consecutive poses")
    headings = np.unwrap(np.arctan2(segments[:, 1], segments[:, 0]))
    nearest = int(np.argmin(np.hypot(*(xy - origin).T)))
    i = min(max(nearest, 1), len(segments) - 1)  # the two segments around a vertex
    turn = headings[i] - headings[i - 1]
    kappa = turn / (0.5 * (lengths[i] + lengths[i - 1]))
    return Command(float(kappa), None, xy)


BUILT_IN: Mapping[str, Converter] = {
    "geometry_msgs/msg/TwistStamped": twist_stamped,
    "trajectory_msgs/msg/JointTrajectory": joint_trajectory,
    "nav_msgs/msg/Path": path_curvature,
}


def installed_converters() -> dict[str, Converter]:
    """Every converter: the built-in ones, then those of installed packages (an entry
    point of the group ``lat_tuner.output_converters`` may replace a built-in one)."""
    converters: dict[str, Converter] = dict(BUILT_IN)
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            function = entry.load()
        except Exception as err:  # a broken plug-in: named, not a traceback
            raise SimError(
                f"output converter {entry.name} ({entry.value}) of the entry-point group "
                f"{ENTRY_POINT_GROUP} cannot be loaded: {type(err).__name__}: {err}"
            ) from err
        if not callable(function):
            raise SimError(f"output converter {entry.name} ({entry.value}) is not a function")
        converters[entry.name] = function
    return converters


def converter_for(type_name: str) -> Converter:
    """The converter of ``type_name`` (``pkg/msg/Type``)."""
    converters = installed_converters()
    try:
        return converters[type_name]
    except KeyError:
        raise SimError(
            f"no output converter for {type_name} (known: {', '.join(sorted(converters))})"
        ) from None


def is_known_output_type(type_name: str) -> bool:
    return type_name in installed_converters()


def checked_command(command: Command, where: str) -> Command:
    """``command``, or a :class:`ConverterError` naming a NaN or infinite value."""
    values = [command.curvature] + ([command.input] if command.input is not None else [])
    if not all(math.isfinite(v) for v in values):
        raise ConverterError(f"{where}: the command is not finite ({command.curvature!r})")
    return command
