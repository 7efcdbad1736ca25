"""The planner's topics (lat_planner.ros.topics): every encoder and its decoder round
trip exactly up to the rounding the module names (headings through a quaternion),
refill the message they are given, set the frames odom / base_link; every unusable
input raises InputError naming topic and stamp; the planned path is the lane
estimate's geometry moved by d to its left. rclpy message classes, no node."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

pytestmark = pytest.mark.ros

STAMP_NS = 1_735_689_612_345_678_901
STAMP_TEXT = "1735689612.345678901"
TS = 0.1
N = 30


@pytest.fixture(scope="module")
def topics():
    pytest.importorskip("rclpy")
    from lat_planner.ros import topics

    return topics


def raises_at(topics, topic: str, problem: str, stamp_text: str = STAMP_TEXT):
    """pytest.raises(InputError) whose message starts with ``topic at stamp S:`` and has
    ``problem`` (a regular expression) after it."""
    return pytest.raises(
        topics.InputError, match=f"^{re.escape(topic)} at stamp {re.escape(stamp_text)}: {problem}"
    )


def motion(**changes: float):
    from lat_planner.frenet_state import VehicleMotion

    values = {
        "x_m": 1234.5678901234,
        "y_m": -987.654321,
        "yaw_rad": 2.0255344966378663,
        "speed_mps": 21.37,
        "yaw_rate_radps": 0.0123456789,
    }
    return VehicleMotion(STAMP_NS, **{**values, **changes})


def plan_arrays(n: int = N, v0: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    speeds = v0 + 0.05 * np.arange(n + 1) - 1e-3 * np.arange(n + 1) ** 2
    arc = 512.25 + np.concatenate(([0.0], np.cumsum(speeds[:-1] * TS)))
    return arc, speeds


# -- stamps -----------------------------------------------------------------


def test_stamps_round_trip(topics) -> None:
    stamp = topics.ns_to_stamp(STAMP_NS)
    assert (stamp.sec, stamp.nanosec) == (1_735_689_612, 345_678_901)
    assert topics.stamp_to_ns(stamp) == STAMP_NS
    assert topics.stamp_text(STAMP_NS) == STAMP_TEXT
    assert topics.stamp_text(5_000_000_007) == "5.000000007"
    assert topics.seconds_to_ns(0.1) == 100_000_000


# -- odom -------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, 2.0255344966378663, math.pi - 1e-9, -3.1])
def test_odometry_round_trip(topics, yaw: float) -> None:
    sent = motion(yaw_rad=yaw)
    msg = topics.encode_odometry(STAMP_NS, sent)
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    assert topics.stamp_to_ns(msg.header.stamp) == STAMP_NS
    back = topics.decode_odometry(msg)
    assert back.stamp_ns == STAMP_NS
    assert (back.x_m, back.y_m) == (sent.x_m, sent.y_m)
    assert abs(back.yaw_rad - yaw) <= 1e-15
    assert (back.speed_mps, back.yaw_rate_radps) == (sent.speed_mps, sent.yaw_rate_radps)


def test_odometry_yaw_beyond_pi_comes_back_on_its_principal_branch(topics) -> None:
    back = topics.decode_odometry(topics.encode_odometry(STAMP_NS, motion(yaw_rad=3.5)))
    assert back.yaw_rad == pytest.approx(3.5 - 2 * math.pi, abs=1e-15)


def test_odometry_is_refilled_in_place(topics) -> None:
    first = topics.encode_odometry(STAMP_NS, motion())
    again = topics.encode_odometry(STAMP_NS + 100_000_000, motion(x_m=5.0), out=first)
    assert again is first
    assert topics.stamp_to_ns(again.header.stamp) == STAMP_NS + 100_000_000
    assert topics.decode_odometry(again).x_m == 5.0


def set_orientation(msg, x: float, y: float, z: float, w: float) -> None:
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = x, y, z, w


@pytest.mark.parametrize(
    ("corrupt", "problem"),
    [
        (
            lambda m: set_orientation(m, 0.0, 0.0, 0.0, 2.0),
            "pose.pose.orientation has norm 2, not a unit quaternion",
        ),
        (
            lambda m: set_orientation(m, 0.0, 0.0, 0.0, 0.0),
            "pose.pose.orientation has norm 0, not a unit quaternion",
        ),
        (
            lambda m: set_orientation(m, 0.0, 0.0, math.nan, 1.0),
            "pose.pose.orientation is not finite",
        ),
        (
            lambda m: setattr(m.twist.twist.linear, "x", 0.0),
            re.escape("speed twist.linear.x = 0.0 m/s; planning needs v > 0"),
        ),
        (
            lambda m: setattr(m.twist.twist.linear, "x", -3.0),
            re.escape("speed twist.linear.x = -3.0 m/s; planning needs v > 0"),
        ),
        (lambda m: setattr(m.pose.pose.position, "x", math.nan), "position or twist is not finite"),
        (lambda m: setattr(m.pose.pose.position, "y", math.inf), "position or twist is not finite"),
        (
            lambda m: setattr(m.twist.twist.angular, "z", math.nan),
            "position or twist is not finite",
        ),
    ],
)
def test_bad_odometry_raises_naming_topic_and_stamp(topics, corrupt, problem: str) -> None:
    msg = topics.encode_odometry(STAMP_NS, motion())
    corrupt(msg)
    with raises_at(topics, "odom", problem):
        topics.decode_odometry(msg)
    with raises_at(topics, "/car1/odom", problem):
        topics.decode_odometry(msg, "/car1/odom")


# -- accel ------------------------------------------------------------------


def test_accel_round_trip_and_refill(topics) -> None:
    from lat_planner.frenet_state import Acceleration

    sent = Acceleration(STAMP_NS, -1.2345678901, 0.0098765432)
    msg = topics.encode_accel(STAMP_NS, sent)
    assert msg.header.frame_id == "base_link"
    assert topics.decode_accel(msg) == sent
    later = Acceleration(STAMP_NS + 1, 0.5, -0.25)
    assert topics.encode_accel(STAMP_NS + 1, later, out=msg) is msg
    assert topics.decode_accel(msg) == later


def test_bad_accel_raises_naming_topic_and_stamp(topics) -> None:
    from lat_planner.frenet_state import Acceleration

    msg = topics.encode_accel(STAMP_NS, Acceleration(STAMP_NS, math.nan, 0.0))
    with raises_at(topics, "accel", "accel.accel.linear.x or angular.z is not finite"):
        topics.decode_accel(msg)


# -- longitudinal_plan ------------------------------------------------------


def test_longitudinal_plan_round_trip(topics) -> None:
    arc, speeds = plan_arrays()
    msg = topics.encode_longitudinal_plan(STAMP_NS, arc, speeds, TS)
    assert list(msg.joint_names) == ["arc_length"] and len(msg.points) == N + 1
    assert msg.header.frame_id == "base_link"
    for tau, point in enumerate(msg.points):
        assert topics.stamp_to_ns(point.time_from_start) == tau * 100_000_000
    back = topics.decode_longitudinal_plan(msg, N, TS)
    assert back.stamp_ns == STAMP_NS and back.horizon_steps == N
    np.testing.assert_array_equal(back.arc_length_m, arc)
    np.testing.assert_array_equal(back.speed_mps, speeds)


def test_longitudinal_plan_is_refilled_with_the_right_size(topics) -> None:
    arc, speeds = plan_arrays()
    msg = topics.encode_longitudinal_plan(STAMP_NS, arc, speeds, TS)
    arc20, speeds20 = plan_arrays(20, 15.0)
    assert topics.encode_longitudinal_plan(STAMP_NS + 1, arc20, speeds20, TS, out=msg) is msg
    assert len(msg.points) == 21
    np.testing.assert_array_equal(topics.decode_longitudinal_plan(msg, 20, TS).speed_mps, speeds20)
    # Same size, other Ts: the times are rewritten too.
    assert topics.encode_longitudinal_plan(STAMP_NS, arc20, speeds20, 0.05, out=msg) is msg
    assert topics.stamp_to_ns(msg.points[20].time_from_start) == 1_000_000_000
    assert topics.decode_longitudinal_plan(msg, 20, 0.05).horizon_steps == 20


def set_joint(msg) -> None:
    msg.joint_names = ["s"]


def drop_point(msg) -> None:
    msg.points = msg.points[:-1]


def drop_velocity(msg) -> None:
    msg.points[4].velocities = []


def shift_time(msg) -> None:
    msg.points[2].time_from_start.nanosec += 2


def set_velocity(value: float):
    def corrupt(msg) -> None:
        msg.points[3].velocities = [value]

    return corrupt


def decrease_position(msg) -> None:
    msg.points[5].positions = [msg.points[4].positions[0] - 0.01]


@pytest.mark.parametrize(
    ("corrupt", "problem"),
    [
        (set_joint, re.escape("joint_names must be ['arc_length'], got ['s']")),
        (
            drop_point,
            re.escape("has 30 points; horizon_steps = 30 needs 31 (tau = 0..N)"),
        ),
        (drop_velocity, "point 4 needs one position and one velocity"),
        (
            shift_time,
            re.escape("point 2 time_from_start is 0.200000002 s, not 2 * sample_time = 0.2 s"),
        ),
        (set_velocity(0.0), re.escape("velocity of point 3 is 0.0 m/s, must be > 0")),
        (set_velocity(-1.0), re.escape("velocity of point 3 is -1.0 m/s, must be > 0")),
        (set_velocity(math.nan), "velocities of point 3 is nan"),
        (decrease_position, re.escape("positions decrease at point 5 (arc length must not)")),
    ],
)
def test_bad_longitudinal_plan_raises_naming_topic_and_stamp(topics, corrupt, problem: str) -> None:
    arc, speeds = plan_arrays()
    msg = topics.encode_longitudinal_plan(STAMP_NS, arc, speeds, TS)
    corrupt(msg)
    with raises_at(topics, "longitudinal_plan", problem):
        topics.decode_longitudinal_plan(msg, N, TS)


def test_longitudinal_plan_must_fit_the_nodes_horizon_and_sample_time(topics) -> None:
    arc, speeds = plan_arrays()
    msg = topics.encode_longitudinal_plan(STAMP_NS, arc, speeds, TS)
    with raises_at(
        topics, "/car1/longitudinal_plan", re.escape("has 31 points; horizon_steps = 20 needs 21")
    ):
        topics.decode_longitudinal_plan(msg, 20, TS, "/car1/longitudinal_plan")
    with raises_at(
        topics,
        "longitudinal_plan",
        re.escape("point 1 time_from_start is 0.100000000 s, not 1 * sample_time = 0.2 s"),
    ):
        topics.decode_longitudinal_plan(msg, N, 0.2)


# -- lane_model and paths ---------------------------------------------------


def lane_arrays(count: int = 40) -> tuple[np.ndarray, np.ndarray]:
    s = np.arange(count) * 2.0
    points = np.column_stack([100.0 + s, -50.0 + 1e-3 * s**2])
    return points, np.arctan(2e-3 * s)


def test_path_round_trip_through_the_lane_model_decoder(topics) -> None:
    points, headings = lane_arrays()
    msg = topics.encode_path(STAMP_NS, points, headings)
    assert msg.header.frame_id == "odom" and len(msg.poses) == points.shape[0]
    assert all(p.header.frame_id == "odom" for p in msg.poses)
    assert all(topics.stamp_to_ns(p.header.stamp) == STAMP_NS for p in msg.poses)
    yaws = np.array([topics.quaternion_yaw(p.pose.orientation) for p in msg.poses])
    np.testing.assert_allclose(yaws, headings, rtol=0, atol=1e-15)
    lane = topics.decode_lane_model(msg)
    assert (lane.stamp_ns, lane.frame_id) == (STAMP_NS, "odom")
    np.testing.assert_array_equal(lane.points_xy, points)


def test_path_is_refilled_with_the_right_size(topics) -> None:
    points, headings = lane_arrays(40)
    msg = topics.encode_path(STAMP_NS, points, headings)
    fewer, fewer_headings = lane_arrays(12)
    again = topics.encode_path(STAMP_NS + 5, fewer + 1.0, fewer_headings, "map", out=msg)
    assert again is msg and len(msg.poses) == 12
    assert msg.header.frame_id == "map" and msg.poses[0].header.frame_id == "map"
    lane = topics.decode_lane_model(msg)
    assert lane.stamp_ns == STAMP_NS + 5
    np.testing.assert_array_equal(lane.points_xy, fewer + 1.0)


def test_bad_lane_model_raises_naming_topic_and_stamp(topics) -> None:
    points, headings = lane_arrays()
    one = topics.encode_path(STAMP_NS, points[:1], headings[:1])
    with raises_at(topics, "lane_model", "has 1 poses, a lane needs several"):
        topics.decode_lane_model(one)
    empty = topics.encode_path(STAMP_NS, points[:0], headings[:0])
    with raises_at(topics, "/car1/lane_model", "has 0 poses"):
        topics.decode_lane_model(empty, "/car1/lane_model")
    msg = topics.encode_path(STAMP_NS, points, headings)
    msg.poses[7].pose.position.y = math.nan
    with raises_at(topics, "lane_model", "position of pose 7 is not finite"):
        topics.decode_lane_model(msg)


# -- trajectory -------------------------------------------------------------


def test_trajectory_round_trip(topics, rng: np.random.Generator) -> None:
    states = rng.normal(0.0, 1e-3, (N + 1, 4))
    inputs = rng.normal(0.0, 1e-3, N)
    msg = topics.encode_trajectory(STAMP_NS, states, inputs, TS)
    assert list(msg.joint_names) == ["curvature"] and len(msg.points) == N + 1
    assert msg.header.frame_id == "base_link"
    assert topics.stamp_to_ns(msg.points[3].time_from_start) == 300_000_000
    assert len(msg.points[-1].accelerations) == 0  # a state, no input
    decoded = topics.decode_trajectory(msg)
    assert decoded.stamp_ns == STAMP_NS and decoded.curvature.shape == (N + 1, 3)
    np.testing.assert_array_equal(decoded.curvature[:, :2], states[:, 2:4])
    np.testing.assert_array_equal(decoded.curvature[:-1, 2], inputs)
    assert math.isnan(decoded.curvature[N, 2])
    assert decoded.first_input == inputs[0]


def test_trajectory_is_refilled_with_the_right_size(topics, rng: np.random.Generator) -> None:
    msg = topics.encode_trajectory(STAMP_NS, rng.normal(size=(N + 1, 4)), rng.normal(size=N), TS)
    states, inputs = rng.normal(size=(21, 4)), rng.normal(size=20)
    assert topics.encode_trajectory(STAMP_NS + 1, states, inputs, TS, out=msg) is msg
    assert len(msg.points) == 21
    decoded = topics.decode_trajectory(msg)
    assert decoded.stamp_ns == STAMP_NS + 1
    np.testing.assert_array_equal(decoded.curvature[:-1, 2], inputs)
    assert math.isnan(decoded.curvature[20, 2])


def test_bad_trajectory_raises_naming_topic_and_stamp(topics) -> None:
    from trajectory_msgs.msg import JointTrajectory

    arc, speeds = plan_arrays()
    plan = topics.encode_longitudinal_plan(STAMP_NS, arc, speeds, TS)
    with raises_at(topics, "/car1/lat_planner/trajectory", "needs joint 'curvature' and points"):
        topics.decode_trajectory(plan, "/car1/lat_planner/trajectory")
    empty = JointTrajectory(joint_names=["curvature"])
    empty.header.stamp = topics.ns_to_stamp(STAMP_NS)
    with raises_at(topics, "trajectory", "needs joint 'curvature' and points"):
        topics.decode_trajectory(empty)


# -- the planned path -------------------------------------------------------


def test_planned_path_is_the_lane_moved_by_d_to_its_left(topics, rng: np.random.Generator):
    from lat_planner.frenet_state import CurvatureRateSource, LongitudinalPlan, planning_problem

    origin, heading = np.array([10.0, 5.0]), 0.3
    along = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-math.sin(heading), math.cos(heading)])
    lane_points = origin + np.arange(60)[:, None] * 2.0 * along
    vehicle = origin + 20.0 * along + 0.4 * left
    arc, speeds = plan_arrays()  # s_0 = 512.25: the plan's arc lengths have any origin
    plan = LongitudinalPlan(STAMP_NS, arc, speeds)
    sent = motion(x_m=vehicle[0], y_m=vehicle[1], yaw_rad=heading + 0.01)
    step = planning_problem(
        sent, lane_points, plan, 0.0, CurvatureRateSource.NONE, TS, -math.inf, math.inf
    )
    assert step.foot.offset_m == pytest.approx(0.4, abs=1e-9)
    assert step.foot.arc_length_m == pytest.approx(20.0, abs=1e-9)
    states = np.column_stack(
        [rng.normal(0.0, 0.3, N + 1), heading + rng.normal(0.0, 0.01, N + 1), np.zeros((N + 1, 2))]
    )
    points, yaws = topics.planned_path_geometry(step, plan, states)
    assert points.shape == (N + 1, 2)
    arc_on_lane = 20.0 + arc - arc[0]
    want = origin + arc_on_lane[:, None] * along + states[:, :1] * left
    np.testing.assert_allclose(points, want, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(yaws, states[:, 1])


# -- bytes both ways: CdrWriter and CdrReader (rosbags) ---------------------


def assert_same_message(got, want, where: str = "msg") -> None:
    """Every field of two rclpy messages equal (arrays element by element, NaN as NaN)."""
    assert type(got) is type(want), where
    if hasattr(want, "get_fields_and_field_types"):
        for name in want.get_fields_and_field_types():
            assert_same_message(getattr(got, name), getattr(want, name), f"{where}.{name}")
    elif isinstance(want, np.ndarray):
        np.testing.assert_array_equal(got, want, err_msg=where)
    elif isinstance(want, (list, tuple)) or hasattr(want, "typecode"):
        assert len(got) == len(want), where
        for i, (a, b) in enumerate(zip(got, want, strict=True)):
            assert_same_message(a, b, f"{where}[{i}]")
    else:
        assert got == want or (got != got and want != want), (where, got, want)


def test_cdr_writer_bytes_are_the_encoders_messages(topics, rng: np.random.Generator) -> None:
    from lat_planner.frenet_state import Acceleration
    from rclpy.serialization import deserialize_message

    writer = topics.CdrWriter()
    for n, stamp in ((N, STAMP_NS), (20, STAMP_NS + 7), (N, 42)):  # refilled, resized, again
        m = motion(yaw_rad=float(rng.uniform(-4, 4)))
        accel = Acceleration(stamp, *rng.normal(size=2))
        arc, speeds = plan_arrays(n)
        states, inputs = rng.normal(size=(n + 1, 4)), rng.normal(size=n)
        points, headings = lane_arrays(n + 5)
        pairs = [
            (writer.odometry(stamp, m), topics.encode_odometry(stamp, m)),
            (writer.accel(stamp, accel), topics.encode_accel(stamp, accel)),
            (
                writer.longitudinal_plan(stamp, arc, speeds, TS),
                topics.encode_longitudinal_plan(stamp, arc, speeds, TS),
            ),
            (
                writer.trajectory(stamp, states, inputs, TS),
                topics.encode_trajectory(stamp, states, inputs, TS),
            ),
            (
                writer.path(stamp, points, headings, "map"),
                topics.encode_path(stamp, points, headings, "map"),
            ),
        ]
        for data, want in pairs:
            assert isinstance(data, bytes)
            assert_same_message(deserialize_message(data, type(want)), want, type(want).__name__)


def test_cdr_writer_diagnostics(topics) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.serialization import deserialize_message

    writer = topics.CdrWriter()
    for level, values in ((DiagnosticStatus.ERROR, [("stamp", "1.5")]), (0, [("a", "b")] * 3)):
        data = writer.diagnostics(STAMP_NS, level, "/car1/lat_planner", "no plan: é", values)
        msg = deserialize_message(data, DiagnosticArray)
        assert topics.stamp_to_ns(msg.header.stamp) == STAMP_NS and len(msg.status) == 1
        status = msg.status[0]
        assert status.level == (level if isinstance(level, bytes) else bytes([level]))
        assert status.name == status.hardware_id == "/car1/lat_planner"
        assert status.message == "no plan: é"
        assert [(kv.key, kv.value) for kv in status.values] == values


def test_cdr_reader_reads_rosbags_and_rclpy_bytes_alike(topics) -> None:
    from rclpy.serialization import serialize_message
    from rosbags.serde import SerdeError

    arc, speeds = plan_arrays()
    writer = topics.CdrWriter()
    ours = writer.longitudinal_plan(STAMP_NS, arc, speeds, TS)
    rclpys = serialize_message(topics.encode_longitudinal_plan(STAMP_NS, arc, speeds, TS))
    reader = topics.CdrReader(topics.JointTrajectory)
    first = topics.CdrReader.RCLPY_FIRST_MESSAGES
    # rosbags refuses rclpy's bytes (spare bytes after each empty effort): rclpy's decoder
    # reads them and goes first for the next RCLPY_FIRST_MESSAGES, whatever their bytes.
    for data, rclpy_first_left in (
        (ours, 0),
        (rclpys, first),
        (ours, first - 1),
        (rclpys, first - 2),
    ):
        plan = topics.decode_longitudinal_plan(reader(data), N, TS)
        np.testing.assert_array_equal(plan.arc_length_m, arc)
        np.testing.assert_array_equal(plan.speed_mps, speeds)
        assert reader._rclpy_first == rclpy_first_left
    with pytest.raises(SerdeError):  # neither reads it: the second decoder's error
        reader(b"\x00\x01\x00\x00garbage")
