"""The generic lock-step replay (design section 11): any planner node, fed as its spec
says, one step at a time, its command integrated along the true centreline.

For every step k of a prepared section: the lane estimate (``nav_msgs/Path``, in odom
or in the vehicle frame at the step's simulated pose; sent again only when it changes
in odom, and acknowledged before anything else of the step is sent, so it reaches the
node before the step's odometry), then the odometry, then the optional accel and
longitudinal plan, then ``clock`` at the step's stamp. Every section starts at
one clock origin (:data:`CLOCK_ORIGIN_NS`: time jumps back between sections, ``reset:
clock``), its stamps moved by one offset. The output that answers the step
is the one stamped like it (``match: stamp``) or the first after the step's inputs
(``match: next``); a step without one within the spec's ``timeout_s`` fails the
candidate, naming the topic, the stamp and what the node does publish. The command is
integrated by :func:`lat_sim.closed_loop.commanded_loop.run_commanded_loop`, and J is
the one ``evaluate`` computes.

The planner's parameters go through its parameter services: described and read once it
is up (:meth:`LockstepReplay.declared_parameters`) and set in one atomic call per
candidate (:meth:`LockstepReplay.set_parameters`).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from lat_planner.node_process import NodeProcess
from lat_planner.ros.runtime import CDR_TYPESTORE, FASTDDS_PROFILES_ENV, make_executor
from lat_planner.ros.topics import BASE_FRAME, CdrWriter
from lat_planner.stamps_and_frames import split_ns, stamp_text
from numpy.typing import NDArray
from rcl_interfaces.msg import ParameterType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future

from lat_sim.closed_loop.commanded_loop import run_commanded_loop
from lat_sim.closed_loop.section import PreparedSection, SectionGeometry
from lat_sim.closed_loop.simulation import ClosedLoopResult
from lat_sim.errors import SimError
from lat_sim.planners.converters import (
    Command,
    Converter,
    ConverterError,
    VehicleAtStep,
    checked_command,
)
from lat_sim.planners.failures import (
    CandidateFailedError,
    CandidateRefusedError,
    NodeCrashedError,
    ReplayCancelledError,
)
from lat_sim.planners.spec import (
    DeclaredParameter,
    LaneFrame,
    OutputMatch,
    ParameterKind,
    PlannerSpec,
)
from lat_sim.ros.lane_messages import LaneMessages
from lat_sim.ros.sim_node import section_geometry, vehicle_inputs

RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# The first step of a node may compile, load, warm up: up to FIRST_STEP_FACTOR times the
# spec's timeout_s, at most FIRST_STEP_TIMEOUT_S (and never less than timeout_s).
FIRST_STEP_TIMEOUT_S = 30.0
FIRST_STEP_FACTOR = 6.0
# The first step of a young connection is sent again after this long without an answer
# (a first message lost); long enough that a node slow to answer its first step (imports,
# compiles) is not sent it twice: a node that keeps state would see it twice.
RESEND_AFTER_S = 2.0
# Every section starts at this clock time (1000 s; its lanes may be stamped before it):
# from one section to the next time jumps back, so a node that resets its state when
# time jumps back (a new drive) does, and every candidate sees the same stamps.
CLOCK_ORIGIN_NS = 1000 * 1_000_000_000
STATUS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"  # a spec's output.status
LANE_ACK_TIMEOUT_S = 5.0
# rclpy's C++ EventsExecutor: several times less overhead per wait than the Python
# SingleThreadedExecutor, which rebuilt its wait set at every spin_once.
REPLAY_EXECUTOR = "events"
SLOW_ACK_S = 0.5  # an acknowledgement this slow: the Fast DDS profile is not in use
SPIN_SLICE_S = 0.1  # the longest wait without looking at ``cancel`` and the process


def message_class(type_name: str) -> type:
    """The rclpy class of ``pkg/msg/Type``."""
    package, _, name = type_name.split("/")
    cls: type = getattr(importlib.import_module(f"{package}.msg"), name)
    return cls


def lane_in_vehicle_frame(
    points: NDArray[np.float64], x_m: float, y_m: float, yaw_rad: float
) -> NDArray[np.float64]:
    """Lane poses (x, y, heading) in odom moved into the vehicle frame at a pose."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    dx, dy = points[:, 0] - x_m, points[:, 1] - y_m
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, points[:, 2] - yaw_rad))


def declared_parameter(name: str, descriptor: Any, value: Any) -> DeclaredParameter:
    """A node's descriptor and value (rcl_interfaces messages) as the spec checks them."""
    kinds = {
        ParameterType.PARAMETER_DOUBLE: ParameterKind.DOUBLE,
        ParameterType.PARAMETER_INTEGER: ParameterKind.INTEGER,
    }
    kind = kinds.get(value.type, ParameterKind.OTHER)
    python_value = Parameter.from_parameter_msg(_named(name, value)).value
    low = high = None
    if descriptor.floating_point_range:
        low = float(descriptor.floating_point_range[0].from_value)
        high = float(descriptor.floating_point_range[0].to_value)
    elif descriptor.integer_range:
        low = float(descriptor.integer_range[0].from_value)
        high = float(descriptor.integer_range[0].to_value)
    type_text = Parameter.Type(value.type).name.lower()
    return DeclaredParameter(name, kind, python_value, low, high, type_text)


def _named(name: str, value: Any) -> Any:
    from rcl_interfaces.msg import Parameter as ParameterMsg

    return ParameterMsg(name=name, value=value)


class LockstepReplay(Node):
    """Feeds one planner node in one namespace (module docstring). Its own attributes and
    methods are named so that none shadows rclpy's ``Node`` (``_parameters``, ``_clock``,
    ``wait_for_node`` and ``set_parameters`` are rclpy's)."""

    def __init__(
        self,
        spec: PlannerSpec,
        namespace: str,
        context: Any,
        cancel: threading.Event | None = None,
    ) -> None:
        """``cancel``: set by another thread, the replay stops at its next wait."""
        super().__init__("lat_tuning_replay", namespace=namespace, context=context)
        self.spec = spec
        self.cancel = cancel or threading.Event()
        inputs = spec.inputs
        path_cls, odom_cls = (
            message_class("nav_msgs/msg/Path"),
            message_class("nav_msgs/msg/Odometry"),
        )
        self._lane_pub = self.create_publisher(path_cls, inputs.lane, RELIABLE)
        self._odom_pub = self.create_publisher(odom_cls, inputs.odometry, RELIABLE)
        self._accel_pub = self._plan_pub = None
        if inputs.accel is not None:
            cls = message_class("geometry_msgs/msg/AccelWithCovarianceStamped")
            self._accel_pub = self.create_publisher(cls, inputs.accel, RELIABLE)
        if inputs.longitudinal_plan is not None:
            cls = message_class("trajectory_msgs/msg/JointTrajectory")
            self._plan_pub = self.create_publisher(cls, inputs.longitudinal_plan, RELIABLE)
        self._clock_pub = self.create_publisher(
            message_class("rosgraph_msgs/msg/Clock"), "clock", RELIABLE
        )
        self.output_topic = self.resolve_topic_name(spec.output.topic)
        self._output_cls = message_class(spec.output.type_name)
        self._decode = self._decoder(spec.output.type_name)
        self._outputs: list[tuple[int, bytes]] = []  # (arrival number, bytes) since the step
        self._arrivals = 0
        self.create_subscription(
            self._output_cls, spec.output.topic, self._on_output, RELIABLE, raw=True
        )
        self._refusals: dict[int, str] = {}  # stamp -> the message of a status not OK
        if spec.output.status is not None:
            self.create_subscription(
                message_class(STATUS_TYPE), spec.output.status, self._on_status, RELIABLE,
                raw=True,
            )  # fmt: skip
        self.node_fqn = f"{namespace.rstrip('/')}/{spec.node}"
        self._planner_parameters_client = AsyncParameterClient(self, self.node_fqn)
        self._executor = make_executor(REPLAY_EXECUTOR, context=context)
        self._executor.add_node(self)
        self._writer = CdrWriter()
        self._lanes = LaneMessages(self._writer, "lane")
        self._clock_msg = self._clock_message()
        self.process: NodeProcess | None = None
        self._published_lane: tuple[str, int] | None = None
        self._offset_ns = 0  # the section's stamps moved onto the clock origin
        self._warned_slow_ack = False
        self.young = True  # no step answered since the node (re)started

    # -- plumbing --------------------------------------------------------------------

    def _decoder(self, type_name: str) -> Callable[[bytes], Any]:
        if type_name in CDR_TYPESTORE.types:  # rosbags: several times faster
            return lambda data: CDR_TYPESTORE.deserialize_cdr(data, type_name)
        return lambda data: deserialize_message(data, self._output_cls)

    def _clock_message(self) -> Any:
        return message_class("rosgraph_msgs/msg/Clock")()

    def _on_output(self, data: bytes) -> None:
        self._arrivals += 1
        self._outputs.append((self._arrivals, data))

    def _on_status(self, data: bytes) -> None:
        try:
            msg: Any = CDR_TYPESTORE.deserialize_cdr(data, STATUS_TYPE)
        except Exception:  # not a status array: the output decides the step
            return
        stamp = msg.header.stamp
        for status in msg.status:
            if int(status.level) != 0:  # diagnostic_msgs/DiagnosticStatus.OK
                self._refusals[int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)] = str(
                    status.message
                )

    def spin_for(self, seconds: float) -> None:
        self._executor.spin_once(timeout_sec=max(0.0, seconds))

    def _await(self, future: Future, timeout_s: float, what: str) -> Any:
        self._executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise SimError(
                f"node {self.node_fqn}: no answer to {what} within {timeout_s:g} s"
                + self._process_note()
            )
        return future.result()

    def _process_note(self) -> str:
        process = self.process
        if process is None:
            return ""
        code = process.poll()
        state = "running" if code is None else f"exited with {code}"
        tail = process.last_lines()
        return f" (its process {state}; it wrote: {tail or 'nothing'})"

    def check_alive(self, where: str) -> None:
        process = self.process
        if process is not None and process.poll() is not None:
            raise NodeCrashedError(
                f"{where}: the planner node's process ended (exit {process.poll()}): "
                f"{process.last_lines() or 'it wrote nothing'}"
            )

    # -- the node's start and its parameters -------------------------------------------

    def wait_for_planner(self, timeout_s: float) -> None:
        """Until the node is in the graph, its parameter services answer and its inputs
        are subscribed; a :class:`SimError` naming node, command and its last lines."""
        deadline = time.monotonic() + timeout_s
        name, namespace = self.spec.node, self.get_namespace()
        while True:
            self.check_alive(f"starting node {self.node_fqn}")
            found = (name, namespace) in self.get_node_names_and_namespaces()
            ready = (
                found
                and self._planner_parameters_client.services_are_ready()
                and self._lane_pub.get_subscription_count() > 0
                and self._odom_pub.get_subscription_count() > 0
            )
            if ready:
                self.young = True
                return
            if time.monotonic() > deadline:
                command = " ".join(self.process.command) if self.process else "(not started)"
                what = "its parameter services and inputs" if found else "it in the graph"
                raise SimError(
                    f"node {self.node_fqn} did not come up within {timeout_s:g} s (waited for "
                    f"{what}); command: {command}" + self._process_note()
                )
            self.spin_for(0.05)

    def planner_declarations(self, timeout_s: float = 10.0) -> dict[str, DeclaredParameter]:
        """Every parameter the node declares, with its descriptor's range and value."""
        listed = self._await(
            self._planner_parameters_client.list_parameters(), timeout_s, "list_parameters"
        )
        names = sorted(listed.result.names)
        described = self._await(
            self._planner_parameters_client.describe_parameters(names),
            timeout_s,
            "describe_parameters",
        )
        values = self._await(
            self._planner_parameters_client.get_parameters(names), timeout_s, "get_parameters"
        )
        return {
            name: declared_parameter(name, descriptor, value)
            for name, descriptor, value in zip(
                names, described.descriptors, values.values, strict=True
            )
        }

    def set_planner_parameters(self, values: Mapping[str, Any], timeout_s: float = 10.0) -> None:
        """All of ``values`` in one atomic set; :class:`CandidateFailedError` with the
        node's reason if its parameter callback refuses them."""
        if not values:
            return
        parameters = [Parameter(name, value=value) for name, value in values.items()]
        future = self._planner_parameters_client.set_parameters_atomically(parameters)
        result = self._await(future, timeout_s, "set_parameters_atomically").result
        if not result.successful:
            shown = ", ".join(f"{k}={v!r}" for k, v in values.items())
            reason = result.reason or "no reason given"
            raise CandidateRefusedError(f"node {self.node_fqn} refused {shown}: {reason}")

    # -- the step protocol -------------------------------------------------------------

    def _publish_lane(self, section: PreparedSection, k: int, motion: Any) -> None:
        geometry: SectionGeometry = section_geometry(section)
        lane = int(geometry.lane_of_row[k])
        vehicle_frame = self.spec.inputs.lane_frame is LaneFrame.VEHICLE
        if not vehicle_frame and self._published_lane == (section.name, lane):
            return
        if vehicle_frame:
            points = lane_in_vehicle_frame(
                geometry.lane(lane), motion.x_m, motion.y_m, motion.yaw_rad
            )
            stamp_ns = int(geometry.lane_stamps[lane]) + self._offset_ns
            data = self._writer.path(stamp_ns, points[:, :2], points[:, 2], BASE_FRAME, "lane")
        else:
            data = self._lanes(geometry, lane, self._offset_ns)
        self._lane_pub.publish(data)
        started = time.monotonic()
        acknowledged = self._lane_pub.wait_for_all_acked(Duration(seconds=LANE_ACK_TIMEOUT_S))
        if time.monotonic() - started > SLOW_ACK_S and not self._warned_slow_ack:
            self._warned_slow_ack = True
            self.get_logger().warning(
                f"the lane estimate took {time.monotonic() - started:.1f} s to be acknowledged: "
                f"Fast DDS runs without the lock-step profile ({FASTDDS_PROFILES_ENV}="
                f"{os.environ.get(FASTDDS_PROFILES_ENV, '')!r} when this process started DDS; "
                "import lat_planner.ros.runtime before the first rclpy.init); every lane "
                "change waits a heartbeat period"
            )
        if not acknowledged:
            self.check_alive(f"section {section.name!r}, step {k}")
            raise CandidateFailedError(
                f"section {section.name!r}, step {k}: the lane estimate on "
                f"{self._lane_pub.topic_name} was not acknowledged within "
                f"{LANE_ACK_TIMEOUT_S:g} s"
            )
        self._published_lane = (section.name, lane)

    def _publish_step(self, section: PreparedSection, k: int, state: NDArray[np.float64]) -> Any:
        motion, accel, arc, speeds = vehicle_inputs(section, k, state)
        stamp_ns = int(motion.stamp_ns) + self._offset_ns  # on the clock origin
        motion = dataclasses.replace(motion, stamp_ns=stamp_ns)
        accel = dataclasses.replace(accel, stamp_ns=stamp_ns)
        self._publish_lane(section, k, motion)
        self._outputs.clear()
        self._refusals.clear()
        self._odom_pub.publish(self._writer.odometry(stamp_ns, motion))
        if self._accel_pub is not None:
            self._accel_pub.publish(self._writer.accel(stamp_ns, accel))
        if self._plan_pub is not None:
            self._plan_pub.publish(
                self._writer.longitudinal_plan(stamp_ns, arc, speeds, section.ts)
            )
        sec, nanosec = split_ns(stamp_ns)
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = sec, nanosec
        self._clock_pub.publish(self._clock_msg)
        return motion

    def _matching(self, stamp_ns: int) -> Any:
        """The output that answers the step, decoded, or None yet."""
        while self._outputs:
            _, data = self._outputs.pop(0)
            try:
                msg = self._decode(data)
            except Exception as err:  # bytes that are not the spec's type
                raise CandidateFailedError(
                    f"{self.output_topic}: {len(data)} bytes that are not a "
                    f"{self.spec.output.type_name} ({type(err).__name__})"
                ) from err
            if self.spec.output.match is OutputMatch.NEXT:
                return msg
            stamp = msg.header.stamp
            if int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) == stamp_ns:
                return msg
        return None

    def _no_output(self, where: str, stamp_ns: int, timeout_s: float) -> CandidateFailedError:
        publications = self.get_publisher_names_and_types_by_node(
            self.spec.node, self.get_namespace()
        )
        shown = ", ".join(
            f"{topic} ({', '.join(types)})"
            for topic, types in publications
            if not topic.endswith(("/rosout", "/parameter_events"))
        )
        return CandidateFailedError(
            f"{where} (stamp {stamp_text(stamp_ns)}): no {self.spec.output.type_name} on "
            f"{self.output_topic} matched by {self.spec.output.match.value} within "
            f"{timeout_s:g} s; the node publishes: {shown or 'nothing'}"
        )

    def step(
        self, section: PreparedSection, k: int, state: NDArray[np.float64], converter: Converter
    ) -> Command:
        """Send step k, wait for the node's answer; its command."""
        where = f"section {section.name!r}, step {k}"
        motion = self._publish_step(section, k, state)
        stamp_ns = int(motion.stamp_ns)
        timeout_s = self.spec.timeout_s
        if self.young:
            timeout_s = max(timeout_s, min(FIRST_STEP_TIMEOUT_S, FIRST_STEP_FACTOR * timeout_s))
        now = time.monotonic()
        deadline, resend = now + timeout_s, now + RESEND_AFTER_S
        while True:
            msg = self._matching(stamp_ns)
            if msg is not None:
                break
            refused = self._refusals.get(stamp_ns)
            if refused is not None:
                raise CandidateFailedError(f"{where}: the planner made no plan: {refused}")
            now = time.monotonic()
            if now > deadline:
                self.check_alive(where)
                raise self._no_output(where, stamp_ns, timeout_s)
            if self.young and now > resend:  # a young connection may lose its first message
                self._published_lane = None
                self._publish_step(section, k, state)
                resend = now + RESEND_AFTER_S
            self.check_alive(where)
            if self.cancel.is_set():
                raise ReplayCancelledError(f"interrupted at {where}")
            wake = min(deadline, resend if self.young else deadline, now + SPIN_SLICE_S)
            self.spin_for(wake - now)
        self.young = False
        vehicle = VehicleAtStep(
            stamp_ns, float(motion.x_m), float(motion.y_m), float(motion.yaw_rad),
            float(motion.speed_mps), float(state[2]), float(state[3]),
        )  # fmt: skip
        try:
            return checked_command(converter(msg, vehicle), f"{where}, {self.output_topic}")
        except ConverterError as err:
            raise CandidateFailedError(f"{where}: {self.output_topic}: {err}") from err
        except Exception as err:  # a user's converter: named, not a traceback
            raise CandidateFailedError(
                f"{where}: the output converter of {self.spec.output.type_name} failed: "
                f"{type(err).__name__}: {err}"
            ) from err

    def run_section(
        self, section: PreparedSection, converter: Converter, rows: int | None = None
    ) -> ClosedLoopResult:
        """The closed loop of one section with the node planning every step, its first
        row at :data:`CLOCK_ORIGIN_NS` (every stamp it sends moved by the same offset)."""
        self._published_lane = None
        self._offset_ns = CLOCK_ORIGIN_NS - int(section_geometry(section).row_stamps[0])
        return run_commanded_loop(
            section, lambda k, state: self.step(section, k, state, converter), rows
        )
