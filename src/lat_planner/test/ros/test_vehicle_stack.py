"""The planner in a vehicle stack (issue 20's acceptance test; the integrator's example).

An independent rclpy stack, written from the message definitions only (no code of this
project on its side): odometry at 50 Hz, a camera's lane ``nav_msgs/Path`` at 15 Hz in
``base_link`` stamped at capture and published 60 ms late, no longitudinal plan, no
accel, a vehicle on a circle of R = 150 m at 20 m/s. The planner, started with
``cycle_mode:=timer``, must plan at least 8 times a second once settled, with curvature
along tau = 10..30 within 10 % of 1/R, and publish an OK ``/diagnostics`` summary at
most 3 times a second; the same with RELIABLE publishers and with the lane in ``odom``.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

RADIUS_M = 150.0
SPEED_MPS = 20.0
ODOM_PERIOD_S = 0.02
LANE_PERIOD_S = 1.0 / 15.0
LANE_DELAY_S = 0.06
NAMESPACE = "/vehicle_stack"
SETTLE_S = 1.0
MEASURE_S = 2.0


def pose_on_circle(t_s: float) -> tuple[float, float, float]:
    """x, y, yaw in odom at time t of a vehicle turning left about (0, R)."""
    phi = SPEED_MPS * t_s / RADIUS_M
    return RADIUS_M * math.sin(phi), RADIUS_M * (1.0 - math.cos(phi)), phi


class VehicleStack:
    """Publishes what a vehicle's localisation and lane camera publish, on their own
    clocks; collects the planner's trajectories and its /diagnostics summaries."""

    def __init__(
        self,
        reliable: bool,
        lane_frame: str,
        planner: str = "lat_planner",
        plan_points: int = 0,
        sim_clock: tuple[float, float] | None = None,
    ) -> None:
        """``sim_clock`` (start s, rate): the stack publishes ``/clock`` from there at that
        rate of wall time, and its own clock (stamps, timers) is that simulated time."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from trajectory_msgs.msg import JointTrajectory

        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.sim_clock = sim_clock
        self.node = rclpy.create_node(
            "vehicle",
            namespace=NAMESPACE,
            context=self.context,
            parameter_overrides=[Parameter("use_sim_time", value=sim_clock is not None)],
        )
        self.wall_start = time.monotonic()
        if sim_clock is not None:
            self.clock_pub = self.node.create_publisher(Clock, "/clock", 10)
            self._publish_clock()  # the node's clock reads it from the first spin on
        qos = (
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            if reliable
            else qos_profile_sensor_data
        )
        self.odom_pub = self.node.create_publisher(Odometry, "odom", qos)
        self.lane_pub = self.node.create_publisher(Path, "lane_model", qos)
        self.lane_frame = lane_frame
        self.start = time.monotonic()
        self.clock_origin_ns = self.node.get_clock().now().nanoseconds
        self.pending_lanes: list[tuple[float, Path]] = []
        self.trajectories: list[tuple[float, list[float]]] = []  # (received at, kappa per tau)
        self.trajectory_stamps_ns: list[int] = []
        self.summaries: list[tuple[float, int, str]] = []  # (received at, level, message)
        planner = f"{NAMESPACE}/{planner}"
        self.node.create_subscription(
            JointTrajectory,
            f"{planner}/trajectory",
            self._on_trajectory,
            10,
        )
        self.node.create_subscription(
            DiagnosticArray,
            "/diagnostics",
            lambda m: self.summaries.extend(
                (time.monotonic(), s.level[0] if isinstance(s.level, bytes) else s.level, s.message)
                for s in m.status
                if s.name == planner
            ),
            10,
        )
        self.statuses: list[dict[str, str]] = []  # the planner's ~/cycle_status values
        self.node.create_subscription(
            DiagnosticArray,
            f"{planner}/cycle_status",
            lambda m: self.statuses.extend({kv.key: kv.value for kv in s.values} for s in m.status),
            10,
        )
        self.plan_points = plan_points
        if plan_points:  # a longitudinal planner: points 0.5 s apart at 10 Hz
            self.plan_pub = self.node.create_publisher(JointTrajectory, "longitudinal_plan", qos)
            self.node.create_timer(0.1, self._publish_plan)
        self.node.create_timer(ODOM_PERIOD_S, self._publish_odom)
        self.node.create_timer(LANE_PERIOD_S, self._capture_lane)
        self.node.create_timer(0.005, self._deliver_lanes)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_trajectory(self, msg: object) -> None:
        self.trajectories.append((time.monotonic(), [p.positions[0] for p in msg.points]))  # type: ignore[attr-defined]  # rclpy's untyped objects
        stamp = msg.header.stamp  # type: ignore[attr-defined]  # rclpy's untyped objects
        self.trajectory_stamps_ns.append(stamp.sec * 1_000_000_000 + stamp.nanosec)

    def _publish_clock(self) -> None:
        """``/clock`` = start + rate * wall seconds since the stack began."""
        from rosgraph_msgs.msg import Clock

        assert self.sim_clock is not None
        start_s, rate = self.sim_clock
        now_ns = int((start_s + rate * (time.monotonic() - self.wall_start)) * 1e9)
        msg = Clock()
        self._stamp(msg.clock, now_ns)
        self.clock_pub.publish(msg)

    def _now(self) -> tuple[int, float]:
        now_ns = self.node.get_clock().now().nanoseconds
        return now_ns, (now_ns - self.clock_origin_ns) / 1e9

    @staticmethod
    def _stamp(msg_stamp: object, ns: int) -> None:
        msg_stamp.sec, msg_stamp.nanosec = divmod(ns, 1_000_000_000)  # type: ignore[attr-defined]  # rclpy's untyped objects

    def _publish_odom(self) -> None:
        from nav_msgs.msg import Odometry

        now_ns, t = self._now()
        x, y, yaw = pose_on_circle(t)
        msg = Odometry()
        self._stamp(msg.header.stamp, now_ns)
        msg.header.frame_id = "odom"
        msg.child_frame_id = "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
        msg.pose.pose.orientation.z = math.sin(yaw / 2.0)
        msg.pose.pose.orientation.w = math.cos(yaw / 2.0)
        msg.twist.twist.linear.x = SPEED_MPS
        msg.twist.twist.angular.z = SPEED_MPS / RADIUS_M
        self.odom_pub.publish(msg)

    def _publish_plan(self) -> None:
        """Constant speed, ``plan_points`` points 0.5 s apart (not the planner's N+1 at Ts)."""
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        now_ns, _ = self._now()
        msg = JointTrajectory()
        self._stamp(msg.header.stamp, now_ns)
        msg.joint_names = ["arc_length"]
        for i in range(self.plan_points):
            point = JointTrajectoryPoint()
            point.positions = [SPEED_MPS * 0.5 * i]
            point.velocities = [SPEED_MPS]
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(
                i * 500_000_000, 10**9
            )
            msg.points.append(point)
        self.plan_pub.publish(msg)

    def _capture_lane(self) -> None:
        """The lane centre (the circle) as the camera sees it now: 2 m apart from 10 m
        behind to 120 m ahead, in ``lane_frame``; delivered LANE_DELAY_S later."""
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path

        now_ns, t = self._now()
        x0, y0, yaw0 = pose_on_circle(t)
        msg = Path()
        self._stamp(msg.header.stamp, now_ns)
        msg.header.frame_id = self.lane_frame
        c, s = math.cos(yaw0), math.sin(yaw0)
        for k in range(-5, 61):
            phi = yaw0 + 2.0 * k / RADIUS_M
            px, py = RADIUS_M * math.sin(phi), RADIUS_M * (1.0 - math.cos(phi))
            heading = phi
            if self.lane_frame == "base_link":  # R(yaw0)^T (p - t)
                dx, dy = px - x0, py - y0
                px, py, heading = c * dx + s * dy, -s * dx + c * dy, phi - yaw0
            pose = PoseStamped()
            pose.header = msg.header
            pose.pose.position.x, pose.pose.position.y = px, py
            pose.pose.orientation.z = math.sin(heading / 2.0)
            pose.pose.orientation.w = math.cos(heading / 2.0)
            msg.poses.append(pose)
        self.pending_lanes.append((time.monotonic() + LANE_DELAY_S, msg))

    def _deliver_lanes(self) -> None:
        now = time.monotonic()
        while self.pending_lanes and self.pending_lanes[0][0] <= now:
            self.lane_pub.publish(self.pending_lanes.pop(0)[1])

    def run(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if self.sim_clock is not None:
                self._publish_clock()
            self.executor.spin_once(timeout_sec=0.005)

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def timer_planner(session_domain_id: int) -> Iterator[object]:
    from lat_planner.ros.launch import start_planner

    config = Path(__file__).resolve().parents[2] / "config" / "planner.yaml"
    process = start_planner(
        config,
        namespace=NAMESPACE,
        parameters={"cycle_mode": "timer"},
        domain_id=session_domain_id,
    )
    yield process
    process.close()


@pytest.mark.parametrize(
    ("reliable", "lane_frame"),
    [(False, "base_link"), (True, "base_link"), (False, "odom")],
    ids=["best_effort-base_link", "reliable-base_link", "best_effort-odom"],
)
def test_a_vehicle_stack_gets_plans_of_the_circle(
    timer_planner: object, reliable: bool, lane_frame: str
) -> None:
    stack = VehicleStack(reliable, lane_frame)
    try:
        deadline = time.monotonic() + 30.0
        while (
            stack.odom_pub.get_subscription_count() < 1
            or stack.node.count_publishers(f"{NAMESPACE}/lat_planner/trajectory") < 1
        ):
            assert timer_planner.poll() is None, timer_planner.exit_reason()  # type: ignore[attr-defined]  # rclpy's untyped objects
            assert time.monotonic() < deadline, "the planner did not connect"
            stack.executor.spin_once(timeout_sec=0.05)
        begin = time.monotonic()
        stack.run(SETTLE_S + MEASURE_S + 0.2)
    finally:
        stack.close()
    settled = begin + SETTLE_S
    window = [k for t, k in stack.trajectories if settled <= t < settled + MEASURE_S]
    skipped = Counter(v["reason"] for v in stack.statuses if "reason" in v)
    assert len(window) >= 8 * MEASURE_S, (len(window), skipped, stack.summaries[-3:])
    for kappa in window:
        along = kappa[10:31]
        assert len(along) == 21
        assert all(abs(k * RADIUS_M - 1.0) <= 0.1 for k in along), along
    span = stack.summaries[-1][0] - begin if stack.summaries else 0.0
    assert len(stack.summaries) <= 3 * max(span, 1.0) + 1, len(stack.summaries)
    after = [(level, message) for t, level, message in stack.summaries if t >= settled + 1.0]
    assert after, "no /diagnostics summary once settled"
    assert all(level == 0 for level, _ in after), after


def test_replays_refuse_a_planner_in_timer_mode(timer_planner: object) -> None:
    import rclpy
    from lat_sim.ros import sim_node

    context = sim_node.init_context()
    try:
        node = sim_node.SimNode(context=context, namespace=NAMESPACE)
        with pytest.raises(sim_node.ReplayError, match=r"cycle_mode 'timer'.*lockstep"):
            node.wait_for_planner(30.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGINT"])
def test_a_signal_while_it_plans_ends_it_cleanly(signal_name: str, session_domain_id: int) -> None:
    """Signals at random moments of planning (fed by the vehicle stack in timer mode, in
    a namespace of its own): each try exits 0 within 2 s with no traceback."""
    import random
    import signal

    from lat_planner.ros.launch import start_planner

    config = Path(__file__).resolve().parents[2] / "config" / "planner.yaml"
    rng = random.Random(20)
    for attempt in range(3):
        process = start_planner(
            config,
            namespace=NAMESPACE,
            parameters={"cycle_mode": "timer"},
            ros_args=["-r", f"__node:=signal_{attempt}"],
            domain_id=session_domain_id,
        )
        stack = VehicleStack(reliable=False, lane_frame="base_link", planner=f"signal_{attempt}")
        try:
            deadline = time.monotonic() + 30.0
            while not stack.trajectories:
                assert process.poll() is None, process.exit_reason()
                assert time.monotonic() < deadline, "no plan"
                stack.executor.spin_once(timeout_sec=0.01)
            stack.run(rng.uniform(0.0, 0.3))
            process.popen.send_signal(getattr(signal, signal_name))
            sent = time.monotonic()
            while process.poll() is None and time.monotonic() - sent < 5.0:
                stack.executor.spin_once(timeout_sec=0.01)
            waited = time.monotonic() - sent
            code, log = process.poll(), process.exit_reason(5000)
        finally:
            stack.close()
            process.close()
        assert code == 0, (attempt, log)
        assert waited < 2.0, (attempt, waited)
        assert "Traceback" not in log, (attempt, log)


@pytest.mark.parametrize(
    ("plan_points", "lane_frame", "speed_source", "lane_source"),
    [
        (0, "base_link", "constant_speed", "vehicle_frame"),
        (8, "odom", "longitudinal_plan", "odom_frame"),
    ],
)
def test_the_cycle_status_names_the_sources(
    timer_planner: object, plan_points: int, lane_frame: str, speed_source: str, lane_source: str
) -> None:
    """A plan of 8 points 0.5 s apart is resampled and used; without one, constant speed."""
    stack = VehicleStack(False, lane_frame, plan_points=plan_points)
    try:
        deadline = time.monotonic() + 30.0
        while stack.odom_pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the planner did not connect"
            stack.executor.spin_once(timeout_sec=0.05)
        stack.run(1.5)
    finally:
        stack.close()
    planned = [v for v in stack.statuses if "solve_time_s" in v][-5:]
    assert len(planned) == 5, stack.statuses[-3:]
    for values in planned:
        assert values["speed_source"] == speed_source, values
        assert values["lane_source"] == lane_source, values
        assert values["curvature_rate_source"] == "previous_plan", values
        assert float(values["cycle_time_s"]) > 0.0


SIM_START_S = 5000.0
SIM_RATE = 0.5


def test_use_sim_time_plans_on_the_simulated_clock(session_domain_id: int) -> None:
    """With ``use_sim_time:=true`` the timer cycle runs on ``/clock``: at half speed it
    plans about 5 times per wall second (10 Hz of simulated time), each trajectory
    stamped with the simulated cycle time, and the plan follows the circle."""
    from lat_planner.ros.launch import start_planner

    config = Path(__file__).resolve().parents[2] / "config" / "planner.yaml"
    process = start_planner(
        config,
        namespace=NAMESPACE,
        parameters={"cycle_mode": "timer", "use_sim_time": "true"},
        ros_args=["-r", "__node:=sim_time"],
        domain_id=session_domain_id,
    )
    stack = VehicleStack(False, "base_link", planner="sim_time", sim_clock=(SIM_START_S, SIM_RATE))
    try:
        deadline = time.monotonic() + 30.0
        while not stack.trajectories:
            assert process.poll() is None, process.exit_reason()
            assert time.monotonic() < deadline, ("no plan on sim time", stack.statuses[-3:])
            stack.run(0.05)
        begin = time.monotonic()
        stack.run(SETTLE_S + MEASURE_S)
        wall_end = time.monotonic()
    finally:
        stack.close()
        process.close()
    settled = begin + SETTLE_S
    window = [k for t, k in stack.trajectories if settled <= t < settled + MEASURE_S]
    per_wall_s = len(window) / MEASURE_S
    assert 0.7 * 10 * SIM_RATE <= per_wall_s <= 1.3 * 10 * SIM_RATE, per_wall_s
    sim_end_s = SIM_START_S + SIM_RATE * (wall_end - stack.wall_start)
    stamps_s = [ns / 1e9 for ns in stack.trajectory_stamps_ns]
    assert all(SIM_START_S <= t <= sim_end_s + 0.1 for t in stamps_s), (stamps_s[:3], sim_end_s)
    # one cycle per Ts of simulated time (the median: a loaded machine's /clock comes in
    # uneven steps, and a cycle fires at the first clock past its deadline)
    steps = [b - a for a, b in itertools.pairwise(stamps_s)]
    assert abs(statistics.median(steps) - 0.1) < 0.01, steps
    for kappa in window:
        assert all(abs(k * RADIUS_M - 1.0) <= 0.1 for k in kappa[10:31]), kappa
