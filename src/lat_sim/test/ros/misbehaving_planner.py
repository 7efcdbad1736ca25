"""A planner node for the tests that misbehaves on request (``-p mode:=...``):

* ``good``: answers each odom with a TwistStamped of curvature ``gain * 1e-3``;
* ``silent``: never answers;
* ``not_finite``: answers with angular.z = NaN;
* ``crash``: exits with status 3 at the ``crash_after``-th odom it gets;
* ``wrong_stamp``: answers stamped one second late;
* ``no_plan``: answers with an ERROR status on ``status`` (DiagnosticArray, stamped like
  the odom), no command, as this project's planner does when its QP fails;
* ``stateful``: like ``good``, its curvature growing with every odom it ever got (state
  kept across sections: a second replay of a section differs from the first).

Its parameter callback refuses ``gain`` above 5 with a reason of its own.
Run: python misbehaving_planner.py --ros-args -p mode:=crash
"""

from __future__ import annotations

import math
import os
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class MisbehavingPlanner(Node):
    def __init__(self) -> None:
        super().__init__("misbehaving")
        self.declare_parameter("mode", "good")
        self.declare_parameter("crash_after", 20)
        self.declare_parameter(
            "gain",
            1.0,
            ParameterDescriptor(
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=10.0)]
            ),
        )
        self.add_on_set_parameters_callback(self._check)
        self._odoms = 0
        self._pub = self.create_publisher(TwistStamped, "cmd", 10)
        self._status = self.create_publisher(DiagnosticArray, "status", 10)
        self.create_subscription(Path, "lane", lambda msg: None, 10)
        self.create_subscription(Odometry, "odom", self._on_odom, 10)

    def _check(self, parameters: list) -> SetParametersResult:
        for p in parameters:
            if p.name == "gain" and p.value > 5.0:
                return SetParametersResult(successful=False, reason="gain above 5 oscillates")
        return SetParametersResult(successful=True)

    def _on_odom(self, msg: Odometry) -> None:
        self._odoms += 1
        mode = self.get_parameter("mode").value
        if mode == "silent":
            return
        if mode == "no_plan":
            array = DiagnosticArray()
            array.header.stamp = msg.header.stamp
            array.status = [
                DiagnosticStatus(
                    level=DiagnosticStatus.ERROR, name="misbehaving", message="QP failed"
                )
            ]
            self._status.publish(array)
            return
        if mode == "crash" and self._odoms >= self.get_parameter("crash_after").value:
            os._exit(3)
        out = TwistStamped()
        out.header.stamp = msg.header.stamp
        if mode == "wrong_stamp":
            out.header.stamp.sec += 1
        speed = msg.twist.twist.linear.x
        out.twist.linear.x = speed
        curvature = math.nan if mode == "not_finite" else self.get_parameter("gain").value * 1e-3
        if mode == "stateful":
            curvature *= 1.0 + self._odoms / 1000.0
        out.twist.angular.z = speed * curvature
        self._pub.publish(out)


def main() -> None:
    rclpy.init(args=sys.argv)
    node = MisbehavingPlanner()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
