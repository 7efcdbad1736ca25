"""``lat_planner planner``: the ROS 2 shell around the planner core (DESIGN section 4).

Run::

    planner --ros-args --params-file share/lat_planner/config/planner.yaml [-r __ns:=/car1]

What each topic carries is defined once, in :mod:`lat_planner.ros.topics`.
This node only translates messages and parameters into calls of the core
(:func:`lat_planner.frenet_state.planning_problem`, :mod:`lat_planner.mpc`).

Cycle rules:

* A planning cycle runs for stamp S when ``odom`` and ``longitudinal_plan``
  stamped S have both arrived (and ``accel`` stamped S if the parameter
  ``wait_for_accel`` is true; otherwise an ``accel`` stamped S that has
  arrived is used). A stamp planned before is planned again when a new set
  arrives (a replay run twice gets its answers twice).
* The lane estimate is the newest ``lane_model`` stamped at or before S, at
  most ``max_lane_age`` seconds old; without one the cycle is skipped.
* kappa_dot comes from ``accel``, else from this node's previous plan at S,
  else 0 (the diagnostics status says which).
* Bounded memory, documented eviction: at most ``MAX_PENDING_STAMPS``
  incomplete stamps are kept; beyond that the one that arrived first is
  dropped (so a flood of new stamps cannot lock out a later complete set),
  and a completed stamp drops every incomplete older one. The last
  ``MAX_LANES`` lane estimates to arrive are kept (by arrival, so a replay that
  starts earlier in time than the last one is not shadowed by its lanes).
* Bad input of any kind (bytes that do not decode, NaN, a wrong horizon, a lane
  that cannot be read) or a QP that is not solved: no plan for that cycle, one
  ``/diagnostics`` status naming topic, stamp and reason, a throttled warning;
  the node keeps running.
"""

from __future__ import annotations

import argparse
import sys
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import fields
from functools import partial
from typing import Any, NoReturn

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from lat_planner.errors import ParameterError, PlannerError, QPSolveError
from lat_planner.frenet_state import (
    Acceleration,
    PreviousPlan,
    curvature_rate,
    planning_problem,
    vehicle_on_lane,
)
from lat_planner.mpc import Plan
from lat_planner.planner_parameters import (
    PARAMETER_SPECS,
    PlannerParameters,
    ros_bound_value,
)
from lat_planner.ros.runtime import EXECUTORS, make_executor
from lat_planner.ros.topics import (
    CdrReader,
    CdrWriter,
    LaneEstimate,
    decode_accel,
    decode_lane_model,
    decode_longitudinal_plan,
    decode_odometry,
    planned_path_geometry,
    stamp_to_ns,
)
from lat_planner.solvers import DEFAULT_SOLVER, SOLVER_NAMES, SOLVERS, make_step_planner
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_planner.weights import STATE_WEIGHT_NAMES, PlannerWeights

NODE_NAME = "lat_planner"
WARN_THROTTLE_S = 2.0
MAX_PENDING_STAMPS = 32
MAX_LANES = 16
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Input topics (relative, remappable) and the message type each carries.
INPUTS: dict[str, tuple[type, str]] = {
    "odom": (Odometry, "nav_msgs/msg/Odometry"),
    "lane_model": (Path, "nav_msgs/msg/Path"),
    "longitudinal_plan": (JointTrajectory, "trajectory_msgs/msg/JointTrajectory"),
    "accel": (AccelWithCovarianceStamped, "geometry_msgs/msg/AccelWithCovarianceStamped"),
}
TRAJECTORY_TOPIC = "~/trajectory"
PATH_TOPIC = "~/path"
DIAGNOSTICS_TOPIC = "/diagnostics"
STARTUP_PARAMETERS = ("qp_solver", "publish_path", "wait_for_accel", "max_lane_age")
BOUNDS = ("u_min", "u_max")
# The EventsExecutor spins in slices this long, checking for shutdown in between.
SPIN_SLICE_S = 0.2


def _descriptor(name: str) -> ParameterDescriptor:
    spec = PARAMETER_SPECS[name]
    if name == "speed_breakpoints":
        return ParameterDescriptor(
            name=name,
            type=ParameterType.PARAMETER_DOUBLE_ARRAY,
            description=spec.description,
            additional_constraints=f"increasing, each in [{spec.low:g}, {spec.high:g}] m/s",
        )
    if name in STATE_WEIGHT_NAMES:
        # A double (a constant weight, as every params file before schedules) or a double
        # array of one value per speed breakpoint: typed dynamically, checked by
        # PlannerParameters (the range below applies to a double; an array's elements
        # are checked against the same range there).
        return ParameterDescriptor(
            name=name,
            dynamic_typing=True,
            description=f"{spec.description}; or one per speed_breakpoints value",
            additional_constraints=f"double or double array, each in [{spec.low:g}, {spec.high:g}]",
            floating_point_range=[
                FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
            ],
        )
    if isinstance(spec.low, int) and isinstance(spec.high, int):
        return ParameterDescriptor(
            name=name,
            type=ParameterType.PARAMETER_INTEGER,
            description=spec.description,
            integer_range=[IntegerRange(from_value=spec.low, to_value=spec.high, step=1)],
        )
    return ParameterDescriptor(
        name=name,
        type=ParameterType.PARAMETER_DOUBLE,
        description=spec.description,
        floating_point_range=[
            FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
        ],
    )


def _weight_type_error(parameter: Parameter) -> str:
    """Why a state weight's new value has the wrong type ("" if it has a right one): a
    double, or a double array (typed dynamically, so the node checks it itself)."""
    if parameter.name not in STATE_WEIGHT_NAMES or parameter.type_ in (
        Parameter.Type.DOUBLE,
        Parameter.Type.DOUBLE_ARRAY,
    ):
        return ""
    return (
        f"Wrong parameter type for {parameter.name}: a double or a double array (one per "
        f"speed_breakpoints value), got {parameter.type_.name.lower()}"
    )


class _Pending:
    """The inputs of one stamp that have arrived so far."""

    __slots__ = ("accel", "odom", "on_lane", "plan")

    def __init__(self) -> None:
        self.odom: Any = None
        self.plan: Any = None
        self.accel: Any = None
        # (lane estimate, motion, vehicle_on_lane) read when odom came before the rest
        self.on_lane: Any = None


class PlannerNode(Node):
    """Plans at every complete set of inputs; parameters swap whole between cycles."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        default_parameters = PlannerParameters()
        defaults = default_parameters.as_dict()
        defaults["u_min"] = ros_bound_value(default_parameters.u_min)
        defaults["u_max"] = ros_bound_value(default_parameters.u_max)
        for f in fields(PlannerParameters):
            self.declare_parameter(f.name, defaults[f.name], _descriptor(f.name))
        self.declare_parameter(
            "qp_solver",
            DEFAULT_SOLVER,
            ParameterDescriptor(
                description="QP solver (the same plans to 1e-9): "
                + "; ".join(f"{e.name}: {e.description}" for e in SOLVERS.values()),
                additional_constraints=f"one of {', '.join(SOLVER_NAMES)}",
            ),
        )
        self.declare_parameter(
            "publish_path",
            True,
            ParameterDescriptor(description="publish ~/path for viewers"),
        )
        self.declare_parameter(
            "wait_for_accel",
            False,
            ParameterDescriptor(
                description="plan a stamp only once accel stamped the same has arrived too "
                "(deterministic kappa_dot in lock-step replays)",
            ),
        )
        self.declare_parameter(
            "max_lane_age",
            0.5,
            ParameterDescriptor(
                description="oldest lane estimate used, s before the cycle's stamp",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0)],
            ),
        )
        for name in STATE_WEIGHT_NAMES:
            reason = _weight_type_error(self.get_parameter(name))
            if reason:
                raise ParameterError(reason)
        values = {f.name: self.get_parameter(f.name).value for f in fields(PlannerParameters)}
        parameters = PlannerParameters(**values)  # ParameterError on a bad params file
        self._active: tuple[PlannerParameters, PlannerWeights] = (
            parameters,
            parameters.cost_function_parameters(),
        )
        solver_name = str(self.get_parameter("qp_solver").value)
        self._planner = make_step_planner(solver_name)  # ParameterError naming the choices
        self._publish_path = bool(self.get_parameter("publish_path").value)
        self._wait_for_accel = bool(self.get_parameter("wait_for_accel").value)
        self._max_lane_age_ns = round(float(self.get_parameter("max_lane_age").value) * NS_PER_S)
        # Start-up settings: fixed for the node's life, but not declared read-only, so that
        # loading a dump of the node's parameters (which holds them) succeeds; a set to
        # another value is rejected with the reason.
        self._startup = {name: self.get_parameter(name).value for name in STARTUP_PARAMETERS}
        # No bound is reported as +-NO_BOUND, never inf (which `ros2 param load` cannot read
        # back): normalise what the params file declared, and every later set.
        self.set_parameters(self._finite_bounds([self.get_parameter(n) for n in BOUNDS]))
        self.add_pre_set_parameters_callback(self._finite_bounds)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._pending: OrderedDict[int, _Pending] = OrderedDict()
        self._lanes: list[LaneEstimate] = []  # in order of arrival
        self._previous: PreviousPlan | None = None
        self.cycles = 0
        # Inputs decoded and outputs serialized with rosbags (lat_planner.ros.topics):
        # bytes both ways, no rclpy message objects on the planning path.
        self._readers = {t: CdrReader(m, n) for t, (m, n) in INPUTS.items()}
        self._writer = CdrWriter()
        self._trajectory_pub = self.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, QOS)
        self._path_pub = self.create_publisher(Path, PATH_TOPIC, QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, QOS)
        self._status_name = self.get_fully_qualified_name()
        for topic, (msg_type, type_name) in INPUTS.items():
            self.create_subscription(
                msg_type,
                topic,
                partial(self._on_raw, topic, type_name),
                QOS,
                raw=True,
            )

    @property
    def parameters(self) -> PlannerParameters:
        """The parameters the next planning cycle uses."""
        return self._active[0]

    # -- parameters ------------------------------------------------------------

    @staticmethod
    def _finite_bounds(parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for p in parameters:
            if p.name in BOUNDS and p.type_ == Parameter.Type.DOUBLE:
                p = Parameter(p.name, value=ros_bound_value(p.value))
            out.append(p)
        return out

    def _on_set_parameters(self, changed: list[Parameter]) -> SetParametersResult:
        for p in changed:
            if p.name in self._startup and p.value != self._startup[p.name]:
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is fixed at start-up ({self._startup[p.name]!r}): restart "
                    f"the node with -p {p.name}:=...",
                )
        for p in changed:
            reason = _weight_type_error(p)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        names = {f.name for f in fields(PlannerParameters)}
        changes = {p.name: p.value for p in changed if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            candidate = self._active[0].with_changes(changes)
            cfp = candidate.cost_function_parameters()
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._active = (candidate, cfp)  # one assignment: the next cycle sees all or nothing
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------

    def _warn(self, message: str) -> None:
        self.get_logger().warning(message, throttle_duration_sec=WARN_THROTTLE_S)

    def _topic_name(self, topic: str) -> str:
        return self.resolve_topic_name(topic)

    def _on_raw(self, topic: str, type_name: str, data: bytes) -> None:
        # Every input arrives as bytes and is decoded here, so that bytes that
        # are not a valid message cost a diagnostics status, not the process
        # (rclpy raises out of the executor for a typed subscription).
        # rosbags' CDR deserialiser is several times faster than rclpy's
        # message objects, with the same field values (CdrReader: rclpy's decoder
        # reads what rosbags refuses).
        try:
            msg: Any = self._readers[topic](data)
        except Exception as err:  # any bytes at all: report, never die on input
            self._report_failure(
                0,
                f"{self._topic_name(topic)}: {len(data)} bytes that are not a "
                f"{type_name} ({type(err).__name__}); ignored",
            )
            return
        try:
            self._on_input(topic, msg)
        except PlannerError as err:
            self._report_failure(_stamp_or_zero(msg), f"bad input, no plan: {err}")

    def _on_input(self, topic: str, msg: Any) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if topic == "lane_model":
            lane = decode_lane_model(msg, self._topic_name(topic))
            # The last MAX_LANES to arrive (not the newest by stamp: a new replay may
            # start earlier in time, and must not be shadowed by the old one's lanes).
            self._lanes = [x for x in self._lanes if x.stamp_ns != lane.stamp_ns] + [lane]
            del self._lanes[:-MAX_LANES]
            return
        slot = self._pending.get(stamp_ns)
        if slot is None:
            slot = self._pending[stamp_ns] = _Pending()
            while len(self._pending) > MAX_PENDING_STAMPS:
                oldest = next(iter(self._pending))
                self._drop_incomplete(oldest, f"more than {MAX_PENDING_STAMPS} incomplete stamps")
        if topic == "odom":
            slot.odom = msg
            slot.on_lane = None
        elif topic == "longitudinal_plan":
            slot.plan = msg
        else:
            slot.accel = msg
        if slot.odom is None or slot.plan is None or (self._wait_for_accel and slot.accel is None):
            if topic == "odom":
                self._read_lane_ahead(stamp_ns, slot)
            return
        del self._pending[stamp_ns]
        for older in [s for s in self._pending if s < stamp_ns]:
            self._drop_incomplete(older, f"stale: stamp {stamp_text(stamp_ns)} completed first")
        self._cycle(stamp_ns, slot)

    def _drop_incomplete(self, stamp_ns: int, why: str) -> None:
        slot = self._pending.pop(stamp_ns)
        missing = [
            t for t, m in (("odom", slot.odom), ("longitudinal_plan", slot.plan)) if m is None
        ]
        if self._wait_for_accel and slot.accel is None:
            missing.append("accel")
        self._report_failure(
            stamp_ns,
            f"inputs at stamp {stamp_text(stamp_ns)} incomplete "
            f"(missing {', '.join(self._topic_name(t) for t in missing)}; {why}); no plan",
        )

    def _read_lane_ahead(self, stamp_ns: int, slot: _Pending) -> None:
        """The vehicle's foot on its lane estimate, read while the stamp's other inputs
        are on their way (the cycle uses it if its lane estimate is still this one, and
        reports every problem itself: here a problem only means nothing is read ahead)."""
        lane = self._lane_for(stamp_ns)
        if (
            lane is None
            or stamp_ns - lane.stamp_ns > self._max_lane_age_ns
            or lane.frame_id != str(slot.odom.header.frame_id)
        ):
            return
        try:
            motion = decode_odometry(slot.odom, self._topic_name("odom"))
            slot.on_lane = (lane, motion, vehicle_on_lane(motion, lane.points_xy))
        except PlannerError:
            pass

    def _lane_for(self, stamp_ns: int) -> LaneEstimate | None:
        usable = [x for x in self._lanes if x.stamp_ns <= stamp_ns]
        return max(usable, key=lambda x: x.stamp_ns) if usable else None

    # -- planning cycle --------------------------------------------------------

    def _cycle(self, stamp_ns: int, slot: _Pending) -> None:
        parameters, cfp = self._active  # this cycle's parameters, whatever is set meanwhile
        lane = self._lane_for(stamp_ns)
        if lane is None or stamp_ns - lane.stamp_ns > self._max_lane_age_ns:
            why = (
                "no lane estimate stamped at or before it"
                if lane is None
                else f"newest lane estimate is {(stamp_ns - lane.stamp_ns) / NS_PER_S:.3f} s old"
            )
            self._report_failure(
                stamp_ns, f"stamp {stamp_text(stamp_ns)}: {why} (max_lane_age); no plan"
            )
            return
        odom_frame = str(slot.odom.header.frame_id)
        if lane.frame_id != odom_frame:
            self._report_failure(
                stamp_ns,
                f"{self._topic_name('lane_model')} at stamp {stamp_text(lane.stamp_ns)} is in "
                f"frame {lane.frame_id!r}, {self._topic_name('odom')} in {odom_frame!r}; no plan",
            )
            return
        try:
            ahead = slot.on_lane
            if ahead is not None and ahead[0] is lane:  # read when odom came (the same values)
                motion, on_lane = ahead[1], ahead[2]
            else:
                motion, on_lane = decode_odometry(slot.odom, self._topic_name("odom")), None
            plan_msg = decode_longitudinal_plan(
                slot.plan,
                parameters.horizon_steps,
                parameters.sample_time,
                self._topic_name("longitudinal_plan"),
            )
            accel: Acceleration | None = (
                decode_accel(slot.accel, self._topic_name("accel")) if slot.accel else None
            )
            kappa_dot, source = curvature_rate(motion, accel, self._previous)
            step = planning_problem(
                motion,
                lane.points_xy,
                plan_msg,
                kappa_dot,
                source,
                parameters.sample_time,
                parameters.u_min,
                parameters.u_max,
                on_lane=on_lane,
            )
            plan = self._solve(step.problem, cfp)
        except QPSolveError as err:
            self._report_failure(stamp_ns, f"stamp {stamp_text(stamp_ns)}: {err}; no plan")
            return
        except PlannerError as err:
            self._report_failure(stamp_ns, f"stamp {stamp_text(stamp_ns)}: {err}; no plan")
            return
        self._previous = PreviousPlan(stamp_ns, parameters.sample_time, plan.states[:, 3].copy())
        self._trajectory_pub.publish(
            self._writer.trajectory(stamp_ns, plan.states, plan.inputs, parameters.sample_time)
        )
        # A path nobody subscribes to is not computed (DDS would send it nowhere).
        if self._publish_path and self._path_pub.get_subscription_count() > 0:
            points, headings = planned_path_geometry(step, plan_msg, plan.states)
            self._path_pub.publish(self._writer.path(stamp_ns, points, headings, odom_frame))
        self.cycles += 1
        self._publish_diagnostics(
            stamp_ns,
            DiagnosticStatus.OK,
            plan.status,
            [
                ("solve_time_s", repr(plan.solve_time_s)),
                ("iterations", str(plan.iterations)),
                ("curvature_rate_source", step.curvature_rate_source.value),
                ("lane_stamp", stamp_text(lane.stamp_ns)),
                ("lateral_offset_m", repr(step.foot.offset_m)),
            ],
        )

    def _solve(self, problem: Any, cfp: PlannerWeights) -> Plan:
        return self._planner.plan(problem, cfp)

    # -- diagnostics -------------------------------------------------------------

    def _report_failure(self, stamp_ns: int, message: str) -> None:
        self._warn(message)
        self._publish_diagnostics(stamp_ns, DiagnosticStatus.ERROR, message, [])

    def _publish_diagnostics(
        self, stamp_ns: int, level: bytes, message: str, values: list[tuple[str, str]]
    ) -> None:
        self._diagnostics_pub.publish(
            self._writer.diagnostics(
                stamp_ns,
                level,
                self._status_name,
                message,
                [("stamp", stamp_text(stamp_ns)), *values],
            )
        )


def _stamp_or_zero(msg: Any) -> int:
    try:
        return stamp_to_ns(msg.header.stamp)
    except (AttributeError, TypeError, ValueError):
        return 0


class _OneLineParser(argparse.ArgumentParser):
    """Argument errors as one line on stderr (exit 2), like every executable here."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _parse_non_ros_args(argv: Sequence[str]) -> str:
    parser = _OneLineParser(
        prog="planner",
        description="Lateral MPC planner node (lat_planner). ROS arguments follow --ros-args, "
        "e.g. --ros-args --params-file planner.yaml -p decay:=0.9 -r __ns:=/car1",
    )
    parser.add_argument("--executor", choices=EXECUTORS, default="single_threaded")
    executor: str = parser.parse_args(argv).executor
    return executor


def _spin(executor: Any, node: Node, executor_name: str) -> None:
    """Until the context shuts down (SIGINT, SIGTERM). The EventsExecutor's ``spin()``
    does not return when a signal shuts the context down (the process ignored SIGTERM
    and SIGINT), so it spins in slices of ``SPIN_SLICE_S`` and checks in between."""
    if executor_name != "events":
        executor.spin()
        return
    from rclpy.task import Future

    never: Future = Future()
    while node.context.ok():
        executor.spin_until_future_complete(never, timeout_sec=SPIN_SLICE_S)


def _fail(message: str) -> int:
    sys.stderr.write(f"planner: error: {' '.join(str(message).split())}\n")
    return 2


def main(args: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if args is None else ["planner", *args])
    if "--ros-args" in argv and any(
        a in ("-h", "--help") for a in argv[argv.index("--ros-args") :]
    ):
        _parse_non_ros_args(["--help"])  # prints usage and exits 0
    try:
        non_ros = rclpy.utilities.remove_ros_args(argv)[1:]
    except Exception as err:
        return _fail(f"bad ROS arguments: {err}")
    executor_name = _parse_non_ros_args(non_ros)
    try:
        rclpy.init(args=argv)
    except Exception as err:
        return _fail(f"cannot start: {err}")
    try:
        node = PlannerNode()
    except (ParameterError, rclpy.exceptions.ParameterException, ValueError) as err:
        rclpy.try_shutdown()
        return _fail(str(err))
    except Exception:
        # Ctrl-C or SIGTERM while the node is being made: rclpy's signal handler shut
        # the context down, so creating the rest fails. That is a stop, not a fault.
        if not rclpy.ok():
            rclpy.try_shutdown()
            return 0
        raise
    executor = make_executor(executor_name)
    executor.add_node(node)
    try:
        _spin(executor, node, executor_name)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
