"""What the node processes share (lat_planner.ros.runtime): the executors by
name, and the CDR typestore that reads rclpy's bytes with the same values."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def runtime():
    from lat_planner.ros import runtime

    return runtime


def test_executors_by_name(runtime) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        assert set(runtime.EXECUTORS) == {"events", "single_threaded"}
        # rclpy.experimental.EventsExecutor is a C++ class behind a factory, not a type.
        assert type(runtime.make_executor("events", context)).__name__ == "EventsExecutor"
        assert isinstance(runtime.make_executor("single_threaded", context), SingleThreadedExecutor)
    finally:
        rclpy.try_shutdown(context=context)


def test_cdr_typestore_reads_rclpy_bytes_with_the_same_values(runtime) -> None:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.serialization import serialize_message

    msg = Path()
    msg.header.frame_id = "odom"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    for i in range(3):
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y = 0.1 * i, 1 / 3 + i
        pose.pose.orientation.z, pose.pose.orientation.w = 0.6, 0.8
        msg.poses.append(pose)
    decoded = runtime.CDR_TYPESTORE.deserialize_cdr(serialize_message(msg), "nav_msgs/msg/Path")
    assert decoded.header.frame_id == "odom"
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (12, 345)
    for got, want in zip(decoded.poses, msg.poses, strict=True):
        assert (got.pose.position.x, got.pose.position.y) == (
            want.pose.position.x,
            want.pose.position.y,
        )
        assert (got.pose.orientation.z, got.pose.orientation.w) == (0.6, 0.8)
