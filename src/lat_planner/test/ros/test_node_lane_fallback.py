"""A lane estimate the reader cannot read is dropped at its first use, as prepare drops
it: the cycle plans with the lane estimate of the last plan (both cycle modes).

The node runs in this process, driven through its input callback with serialized
messages (the bytes DDS would hand it) and, in timer mode, its timer callback called
directly; what it publishes is read from the calls it makes to publish a plan or a
failure.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

SPEED_MPS = 20.0


@pytest.fixture
def node_factory(session_domain_id: int) -> Iterator[Any]:
    import rclpy

    made: list[tuple[Any, Any]] = []

    def make(cycle_mode: str, **parameters: float) -> Any:
        from lat_planner.ros.node import PlannerNode
        from rclpy.parameter import Parameter

        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=session_domain_id)  # no executor spins it
        node = PlannerNode(
            context=context,
            namespace="/lane_fallback",
            parameter_overrides=[
                Parameter("cycle_mode", value=cycle_mode),
                *(Parameter(name, value=value) for name, value in parameters.items()),
            ],
        )
        made.append((node, context))
        node.trigger_configure()
        node.trigger_activate()
        node.plans, node.failures = [], []
        output = node.output
        publish_plan, report_failure = output.plan, output.failure

        def record_plan(stamp_ns: int, *args: Any) -> None:
            lane, extra = args[5], args[-1]  # (parameters, step, profile, plan, frame, lane, ..)
            node.plans.append((stamp_ns, lane.stamp_ns, dict(extra)))
            publish_plan(stamp_ns, *args)

        def record_failure(stamp_ns: int, reason: str, message: str, *rest: Any) -> None:
            node.failures.append((stamp_ns, reason, message))
            report_failure(stamp_ns, reason, message, *rest)

        output.plan, output.failure = record_plan, record_failure
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _stamp(header: Any, stamp_ns: int) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    header.frame_id = "odom"


def _odom(stamp_ns: int, x_m: float) -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    msg = Odometry()
    _stamp(msg.header, stamp_ns)
    msg.child_frame_id = "base_link"
    msg.pose.pose.position.x = x_m
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = SPEED_MPS
    return serialize_message(msg)


def _lane(stamp_ns: int, xs: np.ndarray) -> bytes:
    """A straight lane along y = 0 through the points at ``xs``, in that order."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.serialization import serialize_message

    msg = Path()
    _stamp(msg.header, stamp_ns)
    for x in xs:
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x = float(x)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return serialize_message(msg)


def _plan(stamp_ns: int, x_m: float, n: int, ts: float) -> bytes:
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory()
    _stamp(msg.header, stamp_ns)
    msg.joint_names = ["arc_length"]
    for i in range(n + 1):
        point = JointTrajectoryPoint()
        point.positions = [x_m + SPEED_MPS * ts * i]
        point.velocities = [SPEED_MPS]
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(
            round(i * ts * 1e9), 1_000_000_000
        )
        msg.points.append(point)
    return serialize_message(msg)


GOOD_XS = np.arange(-10.0, 200.0, 2.0)
REVERSED_XS = GOOD_XS[::-1]  # the same line, its points from far ahead to behind


def test_the_reversed_lane_cannot_be_read() -> None:
    """The premise: the lane reader refuses the reversed lane at the vehicle's pose."""
    from lat_planner.frenet_state import VehicleMotion, vehicle_on_lane
    from lat_planner.lane_geometry import LaneGeometryError

    motion = VehicleMotion(0, 0.0, 0.0, 0.0, SPEED_MPS, 0.0)
    vehicle_on_lane(motion, np.column_stack([GOOD_XS, 0 * GOOD_XS]))
    with pytest.raises(LaneGeometryError):
        vehicle_on_lane(motion, np.column_stack([REVERSED_XS, 0 * REVERSED_XS]))


def test_lockstep_plans_with_the_lane_before_an_unreadable_one(node_factory: Any) -> None:
    from lat_planner.stamps_and_frames import stamp_text
    from lat_planner.topic_table import LANE_MODEL, LONGITUDINAL_PLAN, ODOM

    node = node_factory("lockstep")
    n, ts = node.parameters.horizon_steps, node.parameters.sample_time
    step_ns = round(ts * 1e9)
    t0 = 10 * 1_000_000_000
    node._on_raw(LANE_MODEL, _lane(t0, GOOD_XS))
    for k in range(3):
        stamp, x = t0 + k * step_ns, SPEED_MPS * ts * k
        if k == 1:  # a newer estimate the reader cannot read
            node._on_raw(LANE_MODEL, _lane(stamp, REVERSED_XS))
        node._on_raw(ODOM, _odom(stamp, x))
        node._on_raw(LONGITUDINAL_PLAN, _plan(stamp, x, n, ts))
    assert node.failures == []
    assert [(s, lane) for s, lane, _ in node.plans] == [(t0 + k * step_ns, t0) for k in range(3)]
    assert "dropped_lane" not in node.plans[0][2]
    dropped = f"{stamp_text(t0 + step_ns)} (out_of_order)"  # the reader's reason
    assert node.plans[1][2] == {"dropped_lane": dropped}
    assert "dropped_lane" not in node.plans[2][2]  # dropped once, not tried again


def test_a_lane_that_planned_before_is_not_dropped_later(node_factory: Any) -> None:
    """Once planned with, a lane that fails at a later pose skips that cycle (prepare cuts
    that row): here the vehicle has left the lane's view sideways by 500 m."""
    from lat_planner.topic_table import LANE_MODEL, LONGITUDINAL_PLAN, ODOM

    node = node_factory("lockstep")
    n, ts = node.parameters.horizon_steps, node.parameters.sample_time
    t0 = 10 * 1_000_000_000
    node._on_raw(LANE_MODEL, _lane(t0, GOOD_XS))
    node._on_raw(ODOM, _odom(t0, 0.0))
    node._on_raw(LONGITUDINAL_PLAN, _plan(t0, 0.0, n, ts))
    assert len(node.plans) == 1
    t1 = t0 + round(ts * 1e9)
    node._on_raw(ODOM, _odom(t1, 1000.0))  # far beyond the lane's end and its continuation
    node._on_raw(LONGITUDINAL_PLAN, _plan(t1, 1000.0, n, ts))
    assert len(node.plans) == 1 and [f[1] for f in node.failures] == ["bad_input"]


def test_timer_mode_plans_with_the_last_plans_lane(node_factory: Any) -> None:
    from lat_planner.topic_table import LANE_MODEL, ODOM

    # generous ages: on a loaded machine the cycle may come long after the inputs
    node = node_factory("timer", max_odom_age=5.0, max_lane_age=5.0)
    now = node.get_clock().now().nanoseconds
    node._on_raw(LANE_MODEL, _lane(now - 30_000_000, GOOD_XS))
    node._on_raw(ODOM, _odom(now - 20_000_000, 0.0))
    node._timer_cycle()
    assert len(node.plans) == 1 and node.failures == [], node.failures
    first_lane = node.plans[0][1]
    node._on_raw(LANE_MODEL, _lane(now - 10_000_000, REVERSED_XS))
    node._on_raw(ODOM, _odom(now - 5_000_000, 0.1))
    node._timer_cycle()
    assert node.failures == [], node.failures
    assert node.plans[1][1] == first_lane
    assert "dropped_lane" in node.plans[1][2], node.plans[1][2]
    assert math.isclose(node.plans[1][0] / 1e9, now / 1e9, abs_tol=1.0)
