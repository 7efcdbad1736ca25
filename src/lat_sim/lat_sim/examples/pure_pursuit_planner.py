"""A pure-pursuit lateral planner node, written the way a team outside this project
would write one: plain rclpy, typed messages, its own topic names (``lane``, ``odom``),
a ``geometry_msgs/TwistStamped`` command on ``cmd`` and its parameters' ranges in their
descriptors. It imports nothing of lat_planner, lat_sim or lat_tuner: the tool must
tune it through its spec (``pure_pursuit.yaml`` beside it) alone.

Each ``odom`` message is answered with one command stamped like it: the lookahead
point at distance ``L = max(min_lookahead, speed * lookahead_time)`` along the newest
lane, in the vehicle frame (x, y), gives the pure-pursuit curvature ``2 y / (x^2 + y^2)``;
``preview_points`` such points at L/P, 2L/P, ..., L are averaged, scaled by
``curvature_gain`` and low-pass filtered with ``smoothing``. The filter starts again
when time jumps back (a new drive).

Run::

    python3 -m lat_sim.examples.pure_pursuit_planner --ros-args -p lookahead_time:=1.2
"""

from __future__ import annotations

import math
import sys

import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def _yaw(q: object) -> float:
    x, y, z, w = (getattr(q, a) for a in ("x", "y", "z", "w"))
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class PurePursuitPlanner(Node):
    def __init__(self) -> None:
        super().__init__("pure_pursuit")
        self._declare("lookahead_time", 2.5, 0.2, 4.0, "lookahead as time at the speed (s)")
        self._declare("min_lookahead", 4.0, 1.0, 30.0, "shortest lookahead distance (m)")
        self._declare("curvature_gain", 1.0, 0.3, 2.0, "gain on the pursuit curvature")
        self._declare("smoothing", 0.0, 0.0, 0.95, "low-pass factor of the command")
        self.declare_parameter(
            "preview_points",
            1,
            ParameterDescriptor(
                description="lookahead points averaged",
                integer_range=[IntegerRange(from_value=1, to_value=5, step=1)],
            ),
        )
        self.declare_parameter("frame_id", "base_link")
        self._lane: Path | None = None
        self._filtered: float | None = None
        self._last_stamp = -1.0
        self._pub = self.create_publisher(TwistStamped, "cmd", 10)
        self.create_subscription(Path, "lane", self._on_lane, 10)
        self.create_subscription(Odometry, "odom", self._on_odom, 10)

    def _declare(self, name: str, default: float, low: float, high: float, text: str) -> None:
        self.declare_parameter(
            name,
            default,
            ParameterDescriptor(
                description=text,
                floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
            ),
        )

    def _on_lane(self, msg: Path) -> None:
        self._lane = msg

    def _on_odom(self, msg: Odometry) -> None:
        lane = self._lane
        if lane is None or len(lane.poses) < 2:
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp < self._last_stamp:  # time jumped back: another drive
            self._filtered = None
        self._last_stamp = stamp
        p = msg.pose.pose
        x0, y0, yaw = p.position.x, p.position.y, _yaw(p.orientation)
        speed = msg.twist.twist.linear.x
        get = self.get_parameter
        lookahead = max(get("min_lookahead").value, speed * get("lookahead_time").value)
        count = int(get("preview_points").value)
        points = [(q.pose.position.x, q.pose.position.y) for q in lane.poses]
        if lane.header.frame_id != msg.header.frame_id:  # in the vehicle frame
            x0, y0, yaw = 0.0, 0.0, 0.0
        nearest = min(range(len(points)), key=lambda i: math.dist(points[i], (x0, y0)))
        curvatures = []
        for i in range(1, count + 1):
            gx, gy = self._ahead(points, nearest, lookahead * i / count)
            dx, dy = gx - x0, gy - y0
            lx = math.cos(yaw) * dx + math.sin(yaw) * dy
            ly = -math.sin(yaw) * dx + math.cos(yaw) * dy
            curvatures.append(2.0 * ly / max(lx * lx + ly * ly, 1e-6))
        command = get("curvature_gain").value * sum(curvatures) / count
        alpha = get("smoothing").value
        if self._filtered is not None:
            command = alpha * self._filtered + (1.0 - alpha) * command
        self._filtered = command
        out = TwistStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = get("frame_id").value
        out.twist.linear.x = speed
        out.twist.angular.z = speed * command
        self._pub.publish(out)

    @staticmethod
    def _ahead(
        points: list[tuple[float, float]], start: int, distance: float
    ) -> tuple[float, float]:
        """The point ``distance`` along the polyline from vertex ``start`` (its end beyond)."""
        left = distance
        for i in range(start, len(points) - 1):
            step = math.dist(points[i], points[i + 1])
            if step >= left and step > 0:
                t = left / step
                return (
                    points[i][0] + t * (points[i + 1][0] - points[i][0]),
                    points[i][1] + t * (points[i + 1][1] - points[i][1]),
                )
            left -= step
        return points[-1]


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=sys.argv if args is None else args)
    node = PurePursuitPlanner()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
