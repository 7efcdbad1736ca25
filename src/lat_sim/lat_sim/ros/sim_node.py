"""``lat_sim sim``: the lock-step simulation node (design sections 4 and 7).

It publishes what a vehicle would (the topics of :mod:`lat_planner.ros.topics`),
for each prepared section that carries its geometry
(:class:`~lat_sim.closed_loop.section.SectionGeometry`) and each step k:

1. the lane estimate row k plans with (``lane_model``, as recorded, with its
   own stamp; only when it changes), then ``odom``, ``accel`` and
   ``longitudinal_plan`` stamped ``t_k``: the simulated vehicle placed off the
   true centreline by its simulated d, with heading theta, speed and yaw rate
   ``v kappa`` (v = the planned speed of tau = 0), and ``accel`` such that
   ``(alpha - a kappa) / v`` is its kappa_dot;
2. waits for the planner's ``trajectory`` stamped ``t_k`` and its
   ``~/cycle_status`` status (a timeout raises :class:`ReplayError` naming
   section, step and stamp: nothing hangs), and checks that the planner used
   this step's lane estimate and kappa_dot (else the replay would be silently
   wrong);
3. integrates with the plan's first input along the true centreline: the one
   closed loop :func:`~lat_sim.closed_loop.simulation.run_closed_loop`, so a
   replay's J is the offline evaluator's up to the geometric projection (the
   planner projects the vehicle onto the estimate, offline uses the
   precomputed ``delta_d``; README gives the measured gap per bag).

Never paced by the wall clock unless ``rate`` is given (1 = real time, for
Foxglove or RViz). The true centreline of each section is published once on
``~/centreline`` (``nav_msgs/Path`` in ``odom``, transient local). ``record``
keeps everything published and received for an MCAP bag (rosbags), with
``/tf`` (``odom`` -> ``base_link``) so Foxglove shows the vehicle.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath
from typing import Any, NamedTuple

import numpy as np
import rcl_interfaces.msg
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lat_planner.errors import PlannerError
from lat_planner.frenet_state import Acceleration, CurvatureRateSource, VehicleMotion
from lat_planner.planner_parameters import PlannerParameters, bound_value
from lat_planner.ros.runtime import (
    CDR_TYPESTORE,
    make_executor,
    message_class,
    qos_profile,
    topic_qos,
)
from lat_planner.ros.topics import (
    BASE_FRAME,
    ODOM_FRAME,
    CdrReader,
    CdrWriter,
    decode_trajectory,
    encode_path,
    stamp_to_ns,
)
from lat_planner.stamps_and_frames import quaternion_yaw, split_ns, stamp_text, yaw_quaternion
from lat_planner.topic_table import (
    ACCEL,
    CYCLE_STATUS,
    DIAGNOSTICS,
    LANE_MODEL,
    LONGITUDINAL_PLAN,
    ODOM,
    TRAJECTORY,
    CycleMode,
    planner_topic,
)
from lat_planner.topic_table import INPUTS as TABLE_INPUTS
from lat_planner.topic_table import LATCHED as LATCHED_QOS
from lat_planner.weights import DesiredCostFunctionParameters
from nav_msgs.msg import Path
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory

from lat_planner import cycle_status
from lat_sim.closed_loop.evaluation import Evaluation, section_cost, total
from lat_sim.closed_loop.section import PreparedSection, SectionGeometry
from lat_sim.closed_loop.simulation import ClosedLoopResult, run_closed_loop
from lat_sim.errors import SimError
from lat_sim.output_files import cause
from lat_sim.ros.lane_messages import LaneMessages

# Lock-step QoS (the topic table's): RELIABLE, so a replay loses nothing.
QOS = topic_qos(TRAJECTORY, CycleMode.LOCKSTEP)
LATCHED = qos_profile(LATCHED_QOS)
# What the sim publishes (relative names: a namespace moves them all) and their types:
# the planner's inputs, from the one topic table.
OUTPUTS = {t.name: t.type_name for t in TABLE_INPUTS}
INPUT_TOPICS = tuple(OUTPUTS)  # the planner's inputs
PLANNER_NODE = "lat_planner"
TRAJECTORY_MSGTYPE = TRAJECTORY.type_name
DIAGNOSTICS_MSGTYPE = CYCLE_STATUS.type_name
CENTRELINE_TOPIC = "~/centreline"
DEFAULT_TIMEOUT_S = 5.0
STEP_ATTEMPTS = 3
SERVICE_RETRY_S = 1.0  # a parameter request without an answer is sent again after this
RESEND_AFTER_S = 2.0
DEFAULT_CONNECT_TIMEOUT_S = 20.0


class ReplayError(SimError):
    """A lock-step replay could not go on (no planner, no answer, mismatched parameters)."""


class PlannerRefusedError(ReplayError):
    """The planner answered a step with an error status and no plan (e.g. its QP failed)."""


class ReplayInterruptedError(ReplayError):
    """The replay was cancelled (Ctrl-C, or :attr:`SimNode.cancel` set by another thread)."""


class SectionReplay(NamedTuple):
    """The closed loop of one section and the planner's answers, one per step."""

    result: ClosedLoopResult
    trajectories: NDArray[np.float64]  # (M-1, N+1, 3): kappa, kappa_dot, kappa_ddot per tau


class Recorder:
    """Serialised messages kept in memory, written to an MCAP bag by :meth:`write`."""

    def __init__(self) -> None:
        self.types: dict[str, str] = {}
        self.messages: list[tuple[str, int, bytes]] = []

    def add(self, topic: str, msgtype: str, stamp_ns: int, msg: object) -> None:
        self.add_serialized(topic, msgtype, stamp_ns, serialize_message(msg))

    def add_serialized(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        self.types.setdefault(topic, msgtype)
        self.messages.append((topic, stamp_ns, data))

    def add_tf(self, stamp_ns: int, x_m: float, y_m: float, yaw_rad: float) -> None:
        """``/tf`` odom -> base_link at a pose, so viewers place the vehicle (tf2_msgs is
        in rosbags' typestore; there is no tf2_msgs wheel for a live broadcaster)."""
        types = CDR_TYPESTORE.types
        sec, nanosec = split_ns(stamp_ns)
        qx, qy, qz, qw = yaw_quaternion(yaw_rad)
        transform = types["geometry_msgs/msg/TransformStamped"](
            header=types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                frame_id=ODOM_FRAME,
            ),
            child_frame_id=BASE_FRAME,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](x=float(x_m), y=float(y_m), z=0.0),
                rotation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
        )
        message = types["tf2_msgs/msg/TFMessage"](transforms=[transform])
        data = bytes(CDR_TYPESTORE.serialize_cdr(message, "tf2_msgs/msg/TFMessage"))
        self.add_serialized("/tf", "tf2_msgs/msg/TFMessage", stamp_ns, data)

    def write(self, path: str | FilePath) -> FilePath:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        path = FilePath(path)
        if path.exists():
            raise ReplayError(f"cannot write bag {path}: it exists already, not overwriting")
        store = get_typestore(Stores.ROS2_JAZZY)
        try:
            with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
                connections = {
                    topic: writer.add_connection(topic, msgtype, typestore=store)
                    for topic, msgtype in self.types.items()
                }
                for topic, stamp_ns, data in self.messages:
                    writer.write(connections[topic], stamp_ns, data)
        except Exception as err:  # rosbags raises several types; one outward
            raise ReplayError(f"cannot write bag {path}: {cause(err)}") from err
        return path


def is_ok(status: Any) -> bool:
    """Whether a ``DiagnosticStatus`` (rclpy's, level as bytes, or rosbags', as int) is OK."""
    level = status.level
    value = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return value == DiagnosticStatus.OK[0]


def section_geometry(section: PreparedSection) -> SectionGeometry:
    """The section's geometry, or a ReplayError saying how to get it."""
    if section.geometry is None:
        raise ReplayError(
            f"section {section.name!r} has no geometry (centre line and lane estimates): a ROS "
            "replay publishes them; replay the bag itself, or prepare it again with this version"
        )
    return section.geometry


def centreline_path(section: PreparedSection, stamp_ns: int) -> Path:
    """The true centreline of a section as a ``nav_msgs/Path`` in ``odom``."""
    pose = section_geometry(section).centre_pose
    return encode_path(stamp_ns, pose[:, :2], pose[:, 2])


def vehicle_inputs(
    section: PreparedSection, k: int, state: NDArray[np.float64]
) -> tuple[VehicleMotion, Acceleration, NDArray[np.float64], NDArray[np.float64]]:
    """What the simulated vehicle reports at step k: its motion and acceleration, and the
    longitudinal plan (arc lengths and speeds, N+1 points)."""
    geometry = section_geometry(section)
    d, theta, kappa, kappa_dot = (float(x) for x in state)
    x, y, heading = (float(v) for v in geometry.centre_pose[k])
    speed = float(section.v_plan[k, 0])
    stamp_ns = int(geometry.row_stamps[k])
    motion = VehicleMotion(
        stamp_ns, x - d * math.sin(heading), y + d * math.cos(heading), theta, speed, speed * kappa
    )
    speeds = np.append(section.v_plan[k], geometry.v_plan_last[k])
    accel_mps2 = (speeds[1] - speeds[0]) / section.ts
    accel = Acceleration(stamp_ns, accel_mps2, accel_mps2 * kappa + speed * kappa_dot)
    arc = np.concatenate(([0.0], np.cumsum(section.v_plan[k] * section.ts)))
    return motion, accel, arc, speeds


class SimNode(Node):
    """Publishes a vehicle's inputs to the planner step by step and collects its answers."""

    def __init__(
        self,
        record: bool = False,
        executor: str = "single_threaded",
        planner_node: str = PLANNER_NODE,
        **kwargs: Any,
    ) -> None:
        super().__init__("lat_sim", **kwargs)
        self._pubs = {
            t.name: self.create_publisher(message_class(t), t.name, QOS) for t in TABLE_INPUTS
        }
        self._centreline_pub = self.create_publisher(Path, CENTRELINE_TOPIC, LATCHED)
        self.planner_node = planner_node
        self.trajectory_topic = self.resolve_topic_name(planner_topic(planner_node, TRAJECTORY))
        self.planner_name = self.trajectory_topic.rsplit("/", 1)[0]
        # The planner's per-cycle statuses (its summary goes to /diagnostics).
        self.status_topic = self.resolve_topic_name(planner_topic(planner_node, CYCLE_STATUS))
        self._answers: dict[int, Any] = {}
        self._statuses: dict[int, Any] = {}
        self.create_subscription(
            JointTrajectory, self.trajectory_topic, self._on_raw_trajectory, QOS, raw=True
        )
        self.create_subscription(
            DiagnosticArray, self.status_topic, self._on_raw_diagnostics, QOS, raw=True
        )
        if record:  # the planner's summaries too (about 1 Hz), so the bag holds both
            self.create_subscription(
                DiagnosticArray, DIAGNOSTICS.name, self._on_raw_summary, QOS, raw=True
            )
        self._state_client: Any = None
        self._spinner = make_executor(executor, context=self.context)
        self._spinner.add_node(self)
        # Messages travel as bytes both ways, (de)serialized with rosbags (CdrWriter and
        # CdrReader of lat_planner.ros.topics: the same field values as rclpy's messages).
        self._writer = CdrWriter()
        self._trajectory_reader = CdrReader(JointTrajectory, TRAJECTORY_MSGTYPE)
        self._lane_message = LaneMessages(self._writer, LANE_MODEL.name)
        self._published_lane: tuple[str, int] | None = None
        self.recorder = Recorder() if record else None
        self._bag_time_ns: int | None = None  # the newest step's stamp (a cycle status's)
        self.cancel = threading.Event()

    def _on_raw_trajectory(self, data: bytes) -> None:
        msg: Any = self._trajectory_reader(data)
        stamp_ns = stamp_to_ns(msg.header.stamp)
        self._answers[stamp_ns] = msg
        if self.recorder is not None:
            self.recorder.add_serialized(self.trajectory_topic, TRAJECTORY_MSGTYPE, stamp_ns, data)

    def _on_raw_diagnostics(self, data: bytes) -> None:
        try:
            msg: Any = CDR_TYPESTORE.deserialize_cdr(data, DIAGNOSTICS_MSGTYPE)
        except Exception:
            return
        for status in msg.status:
            if status.name == self.planner_name:
                stamp_ns = stamp_to_ns(msg.header.stamp)
                self._statuses[stamp_ns] = status
                self._bag_time_ns = stamp_ns
                if self.recorder is not None:
                    self.recorder.add_serialized(
                        self.status_topic, DIAGNOSTICS_MSGTYPE, stamp_ns, data
                    )

    def _on_raw_summary(self, data: bytes) -> None:
        try:
            msg: Any = CDR_TYPESTORE.deserialize_cdr(data, DIAGNOSTICS.type_name)
        except Exception:
            return
        if self.recorder is not None and any(s.name == self.planner_name for s in msg.status):
            # Logged at the replay's time (the newest step's stamp), not at its header's
            # (the planner's own clock, wall time in a replay): a bag on one time line.
            if self._bag_time_ns is not None:
                self.recorder.add_serialized(
                    DIAGNOSTICS.name, DIAGNOSTICS.type_name, self._bag_time_ns, data
                )

    def spin_once(self, timeout_s: float) -> None:
        self._spinner.spin_once(timeout_sec=timeout_s)

    def wait_for_planner(self, timeout_s: float) -> None:
        """Until the planner subscribes to every input, publishes its trajectory and is in
        the lifecycle state ``active``; then ReplayError unless it runs in lock-step."""
        began = time.monotonic()
        deadline = began + timeout_s
        while True:
            if self.cancel.is_set():
                raise ReplayInterruptedError("interrupted while waiting for the planner")
            missing = [
                self.resolve_topic_name(t)
                for t, p in self._pubs.items()
                if p.get_subscription_count() < 1
            ]
            if self.count_publishers(self.trajectory_topic) < 1:
                missing.append(f"{self.trajectory_topic} (publisher)")
            if not missing:
                state = self._planner_state(max(min(deadline - time.monotonic(), 2.0), 0.5))
                if state == "active":
                    self._check_lockstep(max(deadline - time.monotonic(), 1.0))
                    return
                missing.append(f"{self.planner_name} active (it is {state})")
            if time.monotonic() > deadline:
                raise ReplayError(
                    f"no planner within {time.monotonic() - began:.1f} s: still missing "
                    f"{', '.join(missing)} "
                    "(is `planner` running, in the same namespace and ROS_DOMAIN_ID?)"
                )
            self.spin_once(0.05)

    def _planner_state(self, timeout_s: float) -> str:
        """The planner's lifecycle state label (``active``, ...), through its
        ``get_state`` service; "no answer" when it gives none within ``timeout_s``."""
        from lifecycle_msgs.srv import GetState

        if self._state_client is None:
            self._state_client = self.create_client(GetState, f"{self.planner_name}/get_state")
        if not self._state_client.wait_for_service(timeout_sec=timeout_s):
            return "without a get_state service"
        future = self._state_client.call_async(GetState.Request())
        self._spinner.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done() or future.result() is None:
            return "not answering get_state"
        return str(future.result().current_state.label)

    def _check_lockstep(self, timeout_s: float) -> None:
        """Fail in one line unless the planner plans in lock-step (a timer-mode planner
        plans by its clock, and a replay would wait for answers it never gives)."""
        mode = self.get_planner_parameters(["cycle_mode"], timeout_s)["cycle_mode"]
        if mode != CycleMode.LOCKSTEP.value:
            raise ReplayError(
                f"planner {self.planner_name!r} runs with cycle_mode {mode!r}: replays, play "
                f"and the ros backend need cycle_mode {CycleMode.LOCKSTEP.value!r} (restart it "
                "without -p cycle_mode:=timer)"
            )

    def _idempotent_call(self, call: Callable[[], Any], timeout_s: float) -> Any:
        """``call()``'s future, asked again every ``SERVICE_RETRY_S`` until answered or
        ``timeout_s``: on a young connection the first request or its response can be lost
        (Fast DDS: "failed to send response (timeout)"), and a get or the same atomic set
        is harmless twice."""
        deadline = time.monotonic() + timeout_s
        while True:
            future = call()
            wait = min(SERVICE_RETRY_S, max(0.0, deadline - time.monotonic()))
            self._spinner.spin_until_future_complete(future, timeout_sec=wait)
            if future.done() or time.monotonic() >= deadline:
                return future

    def get_planner_parameters(
        self, names: Sequence[str], timeout_s: float, node_name: str | None = None
    ) -> dict[str, Any]:
        """The planner's current values of ``names`` (through its parameter services)."""
        node_name = node_name or self.planner_name
        client = AsyncParameterClient(self, node_name)
        if not client.wait_for_services(timeout_sec=timeout_s):
            raise ReplayError(
                f"planner node {node_name!r} has no parameter services within {timeout_s:g} s"
            )
        future = self._idempotent_call(lambda: client.get_parameters(list(names)), timeout_s)
        if not future.done() or future.result() is None:
            raise ReplayError(
                f"planner node {node_name!r} did not answer get_parameters within {timeout_s:g} s"
            )
        values = [Parameter.from_parameter_msg(
            rcl_interfaces.msg.Parameter(name=n, value=v)).value
            for n, v in zip(names, future.result().values, strict=True)
        ]  # fmt: skip
        return dict(zip(names, values, strict=True))

    def check_planner_parameters(
        self, node_name: str | None, section: PreparedSection, timeout_s: float
    ) -> None:
        """Fail unless the planner's horizon, sample time and bounds are the section's."""
        node_name = node_name or self.planner_name
        names = ["horizon_steps", "sample_time", "u_min", "u_max"]
        have = self.get_planner_parameters(names, timeout_s, node_name)
        have["u_min"], have["u_max"] = bound_value(have["u_min"]), bound_value(have["u_max"])
        want = {
            "horizon_steps": section.horizon_steps,
            "sample_time": section.ts,
            "u_min": section.u_min,
            "u_max": section.u_max,
        }
        wrong = [
            f"{n}={have[n]!r} (section {section.name!r} needs {want[n]!r})"
            for n in names
            if have[n] != want[n]
        ]
        if wrong:
            raise ReplayError(
                f"planner {node_name!r} parameters do not fit the data: {', '.join(wrong)}"
            )

    def set_planner_parameters(
        self, values: dict[str, object], node_name: str | None = None, timeout_s: float = 10.0
    ) -> SetParametersResult:
        """Set planner parameters in one atomic request (SetParametersAtomically)."""
        node_name = node_name or self.planner_name
        client = AsyncParameterClient(self, node_name)
        if not client.wait_for_services(timeout_sec=timeout_s):
            raise ReplayError(
                f"planner node {node_name!r} has no parameter services within {timeout_s:g} s"
            )
        parameters = [Parameter(k, value=v) for k, v in values.items()]
        future = self._idempotent_call(
            lambda: client.set_parameters_atomically(parameters), timeout_s
        )
        if not future.done() or future.result() is None:
            raise ReplayError(
                f"planner node {node_name!r} did not answer set_parameters within {timeout_s:g} s"
            )
        return future.result().result

    def publish_centreline(self, section: PreparedSection) -> None:
        geometry = section_geometry(section)
        stamp_ns = int(geometry.row_stamps[0])
        pose = geometry.centre_pose  # centreline_path(section, stamp_ns), serialized
        data = self._writer.path(stamp_ns, pose[:, :2], pose[:, 2], key="centreline")
        self._centreline_pub.publish(data)
        if self.recorder is not None:
            self.recorder.add_serialized(
                self.resolve_topic_name(CENTRELINE_TOPIC), "nav_msgs/msg/Path", stamp_ns, data
            )

    def _publish(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Publish serialized bytes (this node's) or a message object (a subclass's)."""
        self._pubs[topic].publish(msg)
        if self.recorder is not None:
            name = self.resolve_topic_name(topic)
            if isinstance(msg, bytes):
                self.recorder.add_serialized(name, OUTPUTS[topic], stamp_ns, msg)
            else:
                self.recorder.add(name, OUTPUTS[topic], stamp_ns, msg)

    def _publish_step(self, section: PreparedSection, k: int, state: NDArray[np.float64]) -> int:
        """Publish what the vehicle reports at step k (module docstring); its stamp."""
        geometry = section_geometry(section)
        motion, accel, arc, speeds = vehicle_inputs(section, k, state)
        stamp_ns = motion.stamp_ns
        lane = int(geometry.lane_of_row[k])
        key = (section.name, lane)
        if self._published_lane != key:  # a new estimate: published before the step's inputs
            lane_ns = int(geometry.lane_stamps[lane])
            self._publish(LANE_MODEL.name, lane_ns, self._lane_message(geometry, lane))
            self._published_lane = key
        # encode_odometry, encode_accel and encode_longitudinal_plan, serialized. odom first:
        # the planner reads the vehicle's foot on the lane estimate while the rest is
        # serialized and sent (accel still before the plan that completes the step).
        self._publish(ODOM.name, stamp_ns, self._writer.odometry(stamp_ns, motion))
        if self.recorder is not None:  # the pose as odom carries it (through its quaternion)
            yaw = quaternion_yaw(*yaw_quaternion(motion.yaw_rad))
            self.recorder.add_tf(stamp_ns, float(motion.x_m), float(motion.y_m), yaw)
        self._publish(ACCEL.name, stamp_ns, self._writer.accel(stamp_ns, accel))
        self._publish(
            LONGITUDINAL_PLAN.name,
            stamp_ns,
            self._writer.longitudinal_plan(stamp_ns, arc, speeds, section.ts),
        )
        return stamp_ns

    def plan(
        self,
        section: PreparedSection,
        k: int,
        state: NDArray[np.float64],
        timeout_s: float,
        retry_s: float | None = None,
    ) -> NDArray[np.float64]:
        """Publish step k, wait for the planner's answer to it; the (N+1, 3) curvature plan.

        The step's messages travel on four topics, so the planner may see the new lane
        estimate or the accel only after it planned with the odometry and the plan
        (DDS orders each topic, not all of them). Its diagnostics status says what it
        used; an answer made with anything else is discarded and the step sent again
        (the lane and accel have arrived by then), at most ``STEP_ATTEMPTS`` times. With
        ``retry_s`` (a young connection, whose first messages may be lost or come late), a
        step is sent again after ``retry_s`` without an answer, and also after a refusal
        (e.g. no lane estimate yet), at most ``STEP_ATTEMPTS`` refusals in all."""
        where = f"section {section.name!r}, step {k}"
        stamp_ns = self._publish_step(section, k, state)
        geometry = section_geometry(section)
        if k + 1 < geometry.lane_of_row.shape[0]:  # while the planner plans: the next lane
            self._lane_message(geometry, int(geometry.lane_of_row[k + 1]))
        deadline = time.monotonic() + timeout_s
        # A step with no answer is sent again: soon while the connection is young (a
        # lost first message), else after RESEND_AFTER_S of silence (the planner answers
        # a step sent again; a replay does not stall on one lost message).
        every = retry_s or RESEND_AFTER_S
        resend = time.monotonic() + every
        attempts = 1
        refusals = 0
        while True:
            if stamp_ns in self._answers and stamp_ns in self._statuses:
                answer = self._answers.pop(stamp_ns)
                status = self._statuses.pop(stamp_ns)
                self._answers.clear()
                self._statuses.clear()
                problems = self._status_problems(section, k, status)
                if not problems:
                    break
                if attempts >= STEP_ATTEMPTS:
                    raise ReplayError(
                        f"{where}: the planner's plan is not this step's after {attempts} "
                        f"tries: {'; '.join(problems)}"
                    )
                attempts += 1
                self._published_lane = None
                self._publish_step(section, k, state)
                continue
            if self.cancel.is_set():
                raise ReplayInterruptedError(f"interrupted at {where}")
            status = self._statuses.get(stamp_ns)
            if status is not None and not is_ok(status):
                refusals += 1
                if not retry_s or refusals >= STEP_ATTEMPTS:
                    raise PlannerRefusedError(
                        f"{where}: the planner made no plan: {status.message}"
                    )
                del self._statuses[stamp_ns]  # sent again at `resend`
            now = time.monotonic()
            if now > deadline:
                raise ReplayError(
                    f"{where} (stamp {stamp_text(stamp_ns)}): no answer on "
                    f"{self.trajectory_topic} within {timeout_s:g} s (planner stopped, or it "
                    f"rejected the inputs: see its log and {self.status_topic})"
                )
            if now > resend:
                self._published_lane = None
                self._publish_step(section, k, state)
                resend = now + every
            self.spin_once(min(deadline, resend, now + 0.1) - now)
        try:
            curvature = decode_trajectory(answer, self.trajectory_topic).curvature
        except PlannerError as err:
            raise ReplayError(f"{where}: {err}") from err
        if curvature.shape != (section.horizon_steps + 1, 3) or not math.isfinite(curvature[0, 2]):
            raise ReplayError(
                f"{where} (stamp {stamp_text(stamp_ns)}): the planner's trajectory has shape "
                f"{curvature.shape}, expected ({section.horizon_steps + 1}, 3)"
            )
        return curvature

    def _status_problems(self, section: PreparedSection, k: int, status: Any) -> list[str]:
        """Why the planner's answer to step k is not the closed loop's plan of step k:
        another lane estimate, or kappa_dot not from this step's accel."""
        values = {kv.key: kv.value for kv in status.values}
        geometry = section_geometry(section)
        lane_ns = int(geometry.lane_stamps[geometry.lane_of_row[k]])
        problems = []
        used_lane = values.get(cycle_status.LANE_STAMP)
        rate_source = values.get(cycle_status.CURVATURE_RATE_SOURCE)
        if used_lane != stamp_text(lane_ns):
            problems.append(f"it used the lane estimate of {used_lane}, not {stamp_text(lane_ns)}")
        if rate_source != CurvatureRateSource.ACCEL.value:
            problems.append(f"kappa_dot came from {rate_source}, not accel")
        return problems

    def run_section(
        self,
        section: PreparedSection,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        rate: float | None = None,
        max_steps: int | None = None,
        on_step: Callable[[int, int], None] | None = None,
        first_retry_s: float | None = None,
    ) -> SectionReplay:
        """The lock-step closed loop of one section (at most ``max_steps`` rows if given):
        :func:`~lat_sim.closed_loop.simulation.run_closed_loop` with the planner node as
        the plan function."""
        plans: list[NDArray[np.float64]] = []
        self.publish_centreline(section)
        start = time.monotonic()

        def first_input(k: int, state: NDArray[np.float64]) -> float:
            if on_step is not None:
                on_step(k, rows)
            if rate and k > 0:
                time.sleep(max(0.0, start + k * section.ts / rate - time.monotonic()))
            plans.append(self.plan(section, k, state, timeout_s, first_retry_s if k == 0 else None))
            return float(plans[-1][0, 2])

        rows = section.steps if max_steps is None else max(2, min(section.steps, max_steps))
        result = run_closed_loop(section, first_input, rows)
        return SectionReplay(result, np.array(plans))


def replay(
    node: SimNode,
    sections: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    rate: float | None = None,
    max_steps: int | None = None,
    replays: list[SectionReplay] | None = None,
) -> Evaluation:
    """J over ``sections`` through the running planner (the JSON of ``evaluate``)."""
    started = time.perf_counter()
    costs = []
    for section in sections:
        run = node.run_section(section, timeout_s, rate, max_steps, first_retry_s=0.5)
        if replays is not None:
            replays.append(run)
        costs.append(section_cost(section.name, run.result, dcfp))
    return total(costs, time.perf_counter() - started)


def planner_parameters_for(sections: Sequence[PreparedSection]) -> dict[str, float | int]:
    """Horizon, sample time and bounds the planner needs for ``sections`` (they must agree)."""
    first = sections[0]
    for s in sections[1:]:
        if (s.horizon_steps, s.ts, s.u_min, s.u_max) != (
            first.horizon_steps,
            first.ts,
            first.u_min,
            first.u_max,
        ):
            raise ReplayError(
                f"sections {first.name!r} and {s.name!r} need different planner settings"
            )
    values = {
        "horizon_steps": first.horizon_steps,
        "sample_time": first.ts,
        "u_min": first.u_min,
        "u_max": first.u_max,
    }
    PlannerParameters(  # validated like the planner's own
        horizon_steps=first.horizon_steps,
        sample_time=first.ts,
        u_min=first.u_min,
        u_max=first.u_max,
    )
    return values


def init_context(
    args: Sequence[str] | None = None, domain_id: int | None = None
) -> rclpy.context.Context:
    """A fresh rclpy context for one replay (so several can run in one process)."""
    context = rclpy.context.Context()
    rclpy.init(args=list(args) if args is not None else None, context=context, domain_id=domain_id)
    return context
