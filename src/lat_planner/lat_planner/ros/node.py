"""``lat_planner planner``: the ROS 2 shell around the planner core (design section 4).

Run::

    planner --ros-args --params-file share/lat_planner/config/planner.yaml [-r __ns:=/car1]
    planner --ros-args -p cycle_mode:=timer ...   # in a vehicle

Topic names, types and QoS are in the one topic table (:mod:`lat_planner.topic_table`),
what each message carries in :mod:`lat_planner.ros.topics`. This node only translates
messages and parameters into calls of the core (:func:`lat_planner.frenet_state.
planning_problem`, :mod:`lat_planner.timer_cycle`, :mod:`lat_planner.mpc`).

Cycle rules, ``cycle_mode: lockstep`` (the default; replays, ``play``, the ros backend):

* A planning cycle runs for stamp S when ``odom`` and ``longitudinal_plan``
  stamped S have both arrived (and ``accel`` stamped S if the parameter
  ``wait_for_accel`` is true; otherwise an ``accel`` stamped S that has
  arrived is used). A stamp planned before is planned again when a new set
  arrives (a replay run twice gets its answers twice).
* The lane estimate is the newest ``lane_model`` stamped at or before S, at
  most ``max_lane_age`` seconds old, in odometry's frame; without one the cycle
  is skipped.
* kappa_dot comes from ``accel``, else from this node's previous plan at S,
  else 0 (the cycle status says which).
* Bounded memory, documented eviction: at most ``MAX_PENDING_STAMPS``
  incomplete stamps are kept; beyond that the one that arrived first is
  dropped (so a flood of new stamps cannot lock out a later complete set),
  and a completed stamp drops every incomplete older one. The last
  ``MAX_LANES`` lane estimates to arrive are kept (by arrival, so a replay that
  starts earlier in time than the last one is not shadowed by its lanes).

Cycle rules, ``cycle_mode: timer`` (a vehicle: asynchronous sensors): every
``sample_time`` on the node's clock (ROS time: ``use_sim_time`` works), at clock
time t,

* odometry: the newest message, at most ``max_odom_age`` old (refused beyond);
* lane: the newest ``lane_model``, at most ``max_lane_age`` old, in ``odom`` or in
  odometry's ``child_frame_id`` (e.g. ``base_link``) at its own stamp, moved into
  ``odom`` with the odometry pose interpolated at that stamp from the last
  ``odom_history`` seconds (:func:`lat_planner.timer_cycle.lane_in_odom_frame`);
  a lane stamped after the newest odometry cannot be moved yet: the one moved before
  is used while it is at most ``max_lane_age`` old;
* speed profile: the newest ``longitudinal_plan`` at most ``max_plan_age`` old,
  resampled to N+1 points at Ts from t (any number of points, any spacing:
  :func:`lat_planner.timer_cycle.resample_longitudinal_plan`), else a
  constant-acceleration profile from the odometry speed and a fresh ``accel``
  (``accel``), else constant speed (``constant_speed``); the status says which;
* the state at the odometry stamp is advanced to t by eq. 1 with the previous
  plan's kappa_ddot (0 without one); the trajectory is stamped t;
* an input stamped more than ``max_future_stamp`` ahead of the clock, or older than
  the odometry history, is refused with the reason.

Statuses: every cycle (planned or not) gets one ``DiagnosticArray`` status on
``~/cycle_status`` (the stamp, the reason a cycle was skipped, or solve time, QP
iterations, the sources and ``cycle_time_s``, the whole cycle); ``/diagnostics``
gets a summary about once a second, named after the node's fully qualified name
(levels: :mod:`lat_planner.cycle_diagnostics`).

A lane estimate that the lane reader cannot read at the vehicle's pose (it turns back,
its points are out of order, no foot: ``LaneGeometryError``) the first time a cycle
uses it is dropped, as ``prepare`` drops it, and the cycle plans with the one before it
(lockstep: the newest other estimate stamped at or before the cycle; timer: the last
plan's), if that is still within ``max_lane_age`` (the status says ``dropped_lane``);
one that planned before and fails later skips that cycle.

Bad input of any kind (bytes that do not decode, NaN, a wrong horizon, a lane that
cannot be read or has more than ``max_lane_points`` poses) or a QP that is not
solved: no plan for that cycle, a status naming topic, stamp and reason, a throttled
warning; the node keeps running. An unknown parameter given at start (``-p`` or a
params file) is refused in one line naming it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, NoReturn, Protocol, TypeVar

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter

from lat_planner.cycle_diagnostics import CycleWindow
from lat_planner.errors import ParameterError, PlannerError, QPSolveError
from lat_planner.frenet_state import (
    Acceleration,
    InputError,
    LongitudinalPlan,
    PreviousPlan,
    VehicleMotion,
    curvature_rate,
    planning_problem,
    vehicle_on_lane,
)
from lat_planner.lane_geometry import LaneGeometryError
from lat_planner.mpc import Plan
from lat_planner.params_files import check_params_files, files_defining, params_files
from lat_planner.planner_parameters import (
    PARAMETER_SPECS,
    STARTUP_SPECS,
    PlannerParameters,
    StartupParameters,
    ros_bound_value,
)
from lat_planner.process_signals import StopSignals, TerminatedError
from lat_planner.qp import PlanningProblem
from lat_planner.ros.runtime import EXECUTORS, make_executor, message_class, topic_qos
from lat_planner.ros.topics import (
    CdrReader,
    CdrWriter,
    LaneEstimate,
    decode_accel,
    decode_lane_model,
    decode_longitudinal_plan,
    decode_odometry,
    decode_plan_points,
    planned_path_geometry,
    stamp_to_ns,
)
from lat_planner.solvers import SOLVER_NAMES, SOLVERS, make_step_planner
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_planner.timer_cycle import (
    OdometryHistory,
    advance_motion,
    constant_acceleration_plan,
    lane_in_odom_frame,
    resample_longitudinal_plan,
)
from lat_planner.topic_table import (
    ACCEL,
    CYCLE_STATUS,
    DIAGNOSTICS,
    INPUTS,
    LANE_MODEL,
    LONGITUDINAL_PLAN,
    ODOM,
    PATH,
    TRAJECTORY,
    CycleMode,
    Topic,
)
from lat_planner.weights import STATE_WEIGHT_NAMES, PlannerWeights

NODE_NAME = "lat_planner"
WARN_THROTTLE_S = 2.0
MAX_PENDING_STAMPS = 32
MAX_LANES = 16
SUMMARY_PERIOD_S = 1.0  # the /diagnostics summary
STARTUP_PARAMETERS = tuple(f.name for f in fields(StartupParameters))
BOUNDS = ("u_min", "u_max")
# Declared by rclpy itself for every node: not unknown when given.
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
# The EventsExecutor spins in slices this long, checking for shutdown in between.
SPIN_SLICE_S = 0.2
# Where a cycle's lane came from (the status's lane_source).
LANE_IN_ODOM = "odom_frame"
LANE_MOVED = "vehicle_frame"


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


_STARTUP_DESCRIPTIONS = {
    "qp_solver": "QP solver (the same plans to 1e-9): "
    + "; ".join(f"{e.name}: {e.description}" for e in SOLVERS.values()),
    "publish_path": "publish ~/path for viewers",
    "wait_for_accel": "lockstep: plan a stamp only once accel stamped the same has arrived too "
    "(deterministic kappa_dot in lock-step replays)",
    "autostart": "go through configure and activate at start (default true); false: wait "
    "for the lifecycle services (`ros2 lifecycle set ... configure`)",
    "cycle_mode": "lockstep (default: plan a stamp once its inputs with that stamp arrived; "
    "replays) or timer (plan every sample_time on the node clock from the newest fresh "
    "inputs; a vehicle)",
}


def _startup_descriptor(name: str) -> ParameterDescriptor:
    """The descriptor of a start-up setting (:class:`StartupParameters`)."""
    if name == "qp_solver":
        return ParameterDescriptor(
            description=_STARTUP_DESCRIPTIONS[name],
            additional_constraints=f"one of {', '.join(SOLVER_NAMES)}",
        )
    if name == "cycle_mode":
        return ParameterDescriptor(
            description=_STARTUP_DESCRIPTIONS[name],
            additional_constraints=f"one of {', '.join(m.value for m in CycleMode)}",
        )
    if name not in STARTUP_SPECS:
        return ParameterDescriptor(description=_STARTUP_DESCRIPTIONS[name])
    spec = STARTUP_SPECS[name]
    default = next(f.default for f in fields(StartupParameters) if f.name == name)
    description = f"{spec.description} (default {default})"
    if isinstance(spec.low, int) and isinstance(spec.high, int):
        return ParameterDescriptor(
            description=description,
            integer_range=[IntegerRange(from_value=spec.low, to_value=spec.high, step=1)],
        )
    return ParameterDescriptor(
        description=description,
        floating_point_range=[
            FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
        ],
    )


class _Pending:
    """The inputs of one stamp that have arrived so far (lock-step mode)."""

    __slots__ = ("accel", "odom", "on_lane", "plan")

    def __init__(self) -> None:
        self.odom: Any = None
        self.plan: Any = None
        self.accel: Any = None
        # (lane estimate, motion, vehicle_on_lane) read when odom came before the rest
        self.on_lane: Any = None


class _HasStamp(Protocol):
    @property
    def stamp_ns(self) -> int: ...


_Stamped = TypeVar("_Stamped", bound=_HasStamp)


class _SkipError(PlannerError):
    """A cycle planned nothing: ``reason`` is the short key the summary counts."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class PlannerNode(LifecycleNode):
    """Plans at every complete set of inputs (lockstep) or every Ts (timer); parameters
    swap whole between cycles."""

    def __init__(self, params_files: Sequence[Path] = (), **kwargs: Any) -> None:
        """``params_files``: the ``--params-file`` files of its command line, checked to
        hold a section for this node and named where an unknown parameter is set."""
        super().__init__(NODE_NAME, **kwargs)
        defaults = PlannerParameters().as_dict()
        for name in ("u_min", "u_max"):
            bound = defaults[name]
            if isinstance(bound, (int, float)):  # the bounds are numbers, never arrays
                defaults[name] = ros_bound_value(float(bound))
        for f in fields(PlannerParameters):
            self.declare_parameter(f.name, defaults[f.name], _descriptor(f.name))
        for f in fields(StartupParameters):
            self.declare_parameter(f.name, f.default, _startup_descriptor(f.name))
        check_params_files(params_files, self.get_fully_qualified_name())
        unknown = sorted(set(self._parameter_overrides) - set(self._parameters) - RCLPY_PARAMETERS)
        if unknown:
            defined = files_defining(params_files, unknown)
            where = ", ".join(
                f"{name} (in {defined[name]})" if name in defined else f"{name} (from -p)"
                for name in unknown
            )
            raise ParameterError(
                f"unknown parameter(s) {where}; `planner --ros-args --help` and "
                "config/planner.yaml list the known ones"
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
        # Start-up settings: fixed for the node's life, but not declared read-only, so that
        # loading a dump of the node's parameters (which holds them) succeeds; a set to
        # another value is rejected with the reason.
        self._startup = {name: self.get_parameter(name).value for name in STARTUP_PARAMETERS}
        startup = StartupParameters(**self._startup)  # ParameterError naming a bad one
        self.mode = CycleMode(startup.cycle_mode)
        self._planner = make_step_planner(startup.qp_solver)  # the solver registry
        self._publish_path = startup.publish_path
        self._wait_for_accel = startup.wait_for_accel
        self._max_lane_points = startup.max_lane_points
        self._max_lane_age_ns = round(startup.max_lane_age * NS_PER_S)
        self._max_odom_age_ns = round(startup.max_odom_age * NS_PER_S)
        self._max_plan_age_ns = round(startup.max_plan_age * NS_PER_S)
        self._max_future_ns = round(startup.max_future_stamp * NS_PER_S)
        self.autostart = startup.autostart
        # No bound is reported as +-NO_BOUND, never inf (which `ros2 param load` cannot read
        # back): normalise what the params file declared, and every later set.
        self.set_parameters(self._finite_bounds([self.get_parameter(n) for n in BOUNDS]))
        self.add_pre_set_parameters_callback(self._finite_bounds)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._pending: OrderedDict[int, _Pending] = OrderedDict()
        self._lanes: list[LaneEstimate] = []  # in order of arrival
        self._previous: PreviousPlan | None = None
        self.cycles = 0
        # Timer mode: the newest of each input, and a short odometry history.
        self._history = OdometryHistory(startup.odom_history)
        self._odom_frames: tuple[str, str] = ("", "")  # header.frame_id, child_frame_id
        self._newest: dict[str, Any] = {}  # topic name -> decoded value (timer mode)
        self._lane_in_odom: tuple[LaneEstimate, Any] | None = None  # a moved lane, kept
        self._planned_lane: LaneEstimate | None = None  # the lane estimate of the last plan
        self._window = CycleWindow(self._now_ns())
        # Inputs decoded and outputs serialized with rosbags (lat_planner.ros.topics):
        # bytes both ways, no rclpy message objects on the planning path.
        self._readers = {t.name: CdrReader(message_class(t), t.type_name) for t in INPUTS}
        self._writer = CdrWriter()
        self._status_name = self.get_fully_qualified_name()
        self._timer_period = parameters.sample_time
        # Made by configure, removed by cleanup (a managed node: module docstring). Not
        # named rclpy's own ``_subscriptions``/``_publishers``: replacing those lists hid
        # the /clock subscription from the executor, so use_sim_time never advanced.
        self._active_now = False
        self._input_subscriptions: list[Any] = []
        self._output_publishers: list[Any] = []
        self._timer: Any = None
        self._summary_timer: Any = None

    # -- lifecycle (a managed node) ------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publishers and subscriptions made; the chosen solver's kernels compiled (numba,
        from its cache when there), so that the first cycle is on time."""
        self._trajectory_pub = self._publisher(TRAJECTORY)
        self._path_pub = self._publisher(PATH)
        self._status_pub = self._publisher(CYCLE_STATUS)
        self._diagnostics_pub = self._publisher(DIAGNOSTICS)
        self._output_publishers = [
            self._trajectory_pub, self._path_pub, self._status_pub, self._diagnostics_pub,
        ]  # fmt: skip
        self._input_subscriptions = [
            self.create_subscription(
                message_class(topic),
                topic.name,
                self._input_callback(topic),
                topic_qos(topic, self.mode),
                raw=True,
            )
            for topic in INPUTS
        ]
        try:
            self._warm_up()
        except PlannerError as err:
            self.get_logger().error(f"configure: the solver does not plan a straight lane: {err}")
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _input_callback(self, topic: Topic) -> Callable[[bytes], None]:
        return lambda data: self._on_raw(topic, data)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publishers enabled, cycles start (timer mode: the planning timer)."""
        result = super().on_activate(state)
        self._window = CycleWindow(self._now_ns())
        self._timer_period = self._active[0].sample_time
        if self.mode is CycleMode.TIMER:
            self._timer = self.create_timer(self._timer_period, self._timer_cycle)
        self._summary_timer = self.create_timer(SUMMARY_PERIOD_S, self._publish_summary)
        self._active_now = True
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """No cycle and nothing published until activated again; inputs are dropped."""
        self._active_now = False
        self._destroy_timers()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Back to unconfigured: interfaces removed, everything kept from inputs dropped."""
        self._remove_interfaces()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active_now = False
        self._remove_interfaces()
        return TransitionCallbackReturn.SUCCESS

    def _destroy_timers(self) -> None:
        for timer in (self._timer, self._summary_timer):
            if timer is not None:
                timer.cancel()
                self.destroy_timer(timer)
        self._timer = self._summary_timer = None

    def _remove_interfaces(self) -> None:
        self._destroy_timers()
        for subscription in self._input_subscriptions:
            self.destroy_subscription(subscription)
        for publisher in self._output_publishers:
            self.destroy_lifecycle_publisher(publisher)
        self._input_subscriptions, self._output_publishers = [], []
        self._pending.clear()
        self._lanes.clear()
        self._newest.clear()
        self._previous = None
        self._lane_in_odom = None
        self._planned_lane = None
        self._history = OdometryHistory(self._startup["odom_history"])

    def _warm_up(self) -> None:
        """The solver's own warm-up (the riccati kernels, bounded and unbounded, compiled or
        loaded from numba's cache), then one plan of a straight lane at 10 m/s with the
        node's parameters (osqp and active_set set up their workspaces)."""
        self._planner.warm_up()
        parameters, cfp = self._active
        n = parameters.horizon_steps
        problem = PlanningProblem(
            speeds_mps=np.full(n, 10.0),
            reference=np.zeros((n + 1, 3)),
            initial_state=np.array([0.1, 0.0, 0.0, 0.0]),
            sample_time_s=parameters.sample_time,
            u_min=parameters.u_min,
            u_max=parameters.u_max,
        )
        self._solve(problem, cfp)

    def _publisher(self, topic: Topic) -> Any:
        return self.create_lifecycle_publisher(
            message_class(topic), topic.name, topic_qos(topic, self.mode)
        )

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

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

    def _topic_name(self, topic: Topic) -> str:
        return self.resolve_topic_name(topic.name)

    def _on_raw(self, topic: Topic, data: bytes) -> None:
        # Every input arrives as bytes and is decoded here, so that bytes that
        # are not a valid message cost a status, not the process (rclpy raises out
        # of the executor for a typed subscription). rosbags' CDR deserialiser is
        # several times faster than rclpy's message objects, with the same field
        # values (CdrReader: rclpy's decoder reads what rosbags refuses).
        if not self._active_now:  # inactive: a managed node does nothing with its inputs
            return
        self._window.add_arrival(topic.name)
        try:
            msg: Any = self._readers[topic.name](data)
        except Exception as err:  # any bytes at all: report, never die on input
            self._report_failure(
                0,
                "bad_input",
                f"{self._topic_name(topic)}: {len(data)} bytes that are not a "
                f"{topic.type_name} ({type(err).__name__}); ignored",
            )
            return
        try:
            if self.mode is CycleMode.TIMER:
                self._on_input_timer(topic, msg)
            else:
                self._on_input(topic, msg)
        except PlannerError as err:
            self._report_failure(_stamp_or_zero(msg), "bad_input", f"bad input, no plan: {err}")

    def _on_input(self, topic: Topic, msg: Any) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if topic is LANE_MODEL:
            lane = decode_lane_model(msg, self._topic_name(topic), self._max_lane_points)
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
        if topic is ODOM:
            slot.odom = msg
            slot.on_lane = None
        elif topic is LONGITUDINAL_PLAN:
            slot.plan = msg
        else:
            slot.accel = msg
        if slot.odom is None or slot.plan is None or (self._wait_for_accel and slot.accel is None):
            if topic is ODOM:
                self._read_lane_ahead(stamp_ns, slot)
            return
        del self._pending[stamp_ns]
        for older in [s for s in self._pending if s < stamp_ns]:
            self._drop_incomplete(older, f"stale: stamp {stamp_text(stamp_ns)} completed first")
        self._cycle(stamp_ns, slot, time.perf_counter())

    def _drop_incomplete(self, stamp_ns: int, why: str) -> None:
        slot = self._pending.pop(stamp_ns)
        missing = [t for t, m in ((ODOM, slot.odom), (LONGITUDINAL_PLAN, slot.plan)) if m is None]
        if self._wait_for_accel and slot.accel is None:
            missing.append(ACCEL)
        self._report_failure(
            stamp_ns,
            "incomplete",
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
            motion = decode_odometry(slot.odom, self._topic_name(ODOM))
            slot.on_lane = (lane, motion, vehicle_on_lane(motion, lane.points_xy))
        except PlannerError:
            pass

    def _lane_for(self, stamp_ns: int) -> LaneEstimate | None:
        usable = [x for x in self._lanes if x.stamp_ns <= stamp_ns]
        return max(usable, key=lambda x: x.stamp_ns) if usable else None

    # -- lock-step planning cycle ------------------------------------------------

    def _cycle(
        self, stamp_ns: int, slot: _Pending, started: float, dropped: list[str] | None = None
    ) -> None:
        """``dropped``: the lane estimates this cycle dropped so far (module docstring)."""
        parameters, cfp = self._active  # this cycle's parameters, whatever is set meanwhile
        lane = self._lane_for(stamp_ns)
        if lane is None or stamp_ns - lane.stamp_ns > self._max_lane_age_ns:
            why = (
                "no lane estimate stamped at or before it"
                if lane is None
                else f"newest lane estimate is {(stamp_ns - lane.stamp_ns) / NS_PER_S:.3f} s old"
            )
            self._report_failure(
                stamp_ns,
                "no_lane" if lane is None else "lane_stale",
                f"stamp {stamp_text(stamp_ns)}: {why} (max_lane_age); no plan",
                started,
            )
            return
        odom_frame = str(slot.odom.header.frame_id)
        if lane.frame_id != odom_frame:
            self._report_failure(
                stamp_ns,
                "lane_frame",
                f"{self._topic_name(LANE_MODEL)} at stamp {stamp_text(lane.stamp_ns)} is in "
                f"frame {lane.frame_id!r}, {self._topic_name(ODOM)} in {odom_frame!r}; no plan",
                started,
            )
            return
        try:
            ahead = slot.on_lane
            if ahead is not None and ahead[0] is lane:  # read when odom came (the same values)
                motion, on_lane = ahead[1], ahead[2]
            else:
                motion, on_lane = decode_odometry(slot.odom, self._topic_name(ODOM)), None
            plan_msg = decode_longitudinal_plan(
                slot.plan,
                parameters.horizon_steps,
                parameters.sample_time,
                self._topic_name(LONGITUDINAL_PLAN),
            )
            accel: Acceleration | None = (
                decode_accel(slot.accel, self._topic_name(ACCEL)) if slot.accel else None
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
        except LaneGeometryError as err:
            if self._planned_with(lane):
                self._report_failure(
                    stamp_ns, "bad_input", f"stamp {stamp_text(stamp_ns)}: {err}; no plan", started
                )
                return
            # never planned with: dropped (prepare's rule), the one before it plans
            self._lanes = [x for x in self._lanes if x is not lane]
            self._cycle(stamp_ns, slot, started, [*(dropped or []), self._dropped(lane, err)])
            return
        except QPSolveError as err:
            self._report_failure(
                stamp_ns, "qp_failed", f"stamp {stamp_text(stamp_ns)}: {err}; no plan", started
            )
            return
        except PlannerError as err:
            self._report_failure(
                stamp_ns, "bad_input", f"stamp {stamp_text(stamp_ns)}: {err}; no plan", started
            )
            return
        self._publish_plan(
            stamp_ns, parameters, step, plan_msg, plan, odom_frame, lane, started,
            LONGITUDINAL_PLAN.name, LANE_IN_ODOM, _dropped_values(dropped),
        )  # fmt: skip

    def _planned_with(self, lane: LaneEstimate) -> bool:
        """Whether the last plan used this lane estimate (its stamp: the lock-step replay
        may send the same estimate again)."""
        planned = self._planned_lane
        return planned is not None and planned.stamp_ns == lane.stamp_ns

    def _dropped(self, lane: LaneEstimate, err: LaneGeometryError) -> str:
        """Warn that ``lane`` is dropped; the status value naming it."""
        where = f"{self._topic_name(LANE_MODEL)} at stamp {stamp_text(lane.stamp_ns)}"
        self._warn(f"{where} cannot be read ({err.reason}: {err}); dropped")
        return f"{stamp_text(lane.stamp_ns)} ({err.reason})"

    def _publish_plan(
        self,
        stamp_ns: int,
        parameters: PlannerParameters,
        step: Any,
        plan_msg: LongitudinalPlan,
        plan: Plan,
        odom_frame: str,
        lane: LaneEstimate,
        started: float,
        speed_source: str,
        lane_source: str,
        extra: list[tuple[str, str]],
    ) -> None:
        self._previous = PreviousPlan(
            stamp_ns, parameters.sample_time, plan.states[:, 3].copy(), plan.inputs.copy()
        )
        self._planned_lane = lane
        self._trajectory_pub.publish(
            self._writer.trajectory(stamp_ns, plan.states, plan.inputs, parameters.sample_time)
        )
        # A path nobody subscribes to is not computed (DDS would send it nowhere).
        if self._publish_path and self._path_pub.get_subscription_count() > 0:
            points, headings = planned_path_geometry(step, plan_msg, plan.states)
            self._path_pub.publish(self._writer.path(stamp_ns, points, headings, odom_frame))
        self.cycles += 1
        cycle_s = time.perf_counter() - started
        self._window.add_plan(plan.solve_time_s, cycle_s, speed_source, lane_source)
        self._publish_status(
            stamp_ns,
            DiagnosticStatus.OK,
            plan.status,
            [
                ("solve_time_s", repr(plan.solve_time_s)),
                ("iterations", str(plan.iterations)),
                ("curvature_rate_source", step.curvature_rate_source.value),
                ("lane_stamp", stamp_text(lane.stamp_ns)),
                ("lateral_offset_m", repr(step.foot.offset_m)),
                ("cycle_time_s", repr(cycle_s)),
                *extra,
            ],
        )

    def _solve(self, problem: Any, cfp: PlannerWeights) -> Plan:
        return self._planner.plan(problem, cfp)

    # -- timer mode --------------------------------------------------------------

    def _on_input_timer(self, topic: Topic, msg: Any) -> None:
        """Keep the newest of each input (decoded: a bad one is refused as it arrives)."""
        stamp_ns = stamp_to_ns(msg.header.stamp)
        where = f"{self._topic_name(topic)} at stamp {stamp_text(stamp_ns)}"
        now_ns = self._now_ns()
        if stamp_ns - now_ns > self._max_future_ns:
            raise InputError(
                f"{where} is {(stamp_ns - now_ns) / NS_PER_S:.3f} s ahead of the node clock "
                "(max_future_stamp); ignored"
            )
        newest = self._history.newest
        if newest is not None and newest.stamp_ns - stamp_ns > self._history.span_ns:
            raise InputError(
                f"{where} is older than the odometry history (odom_history, "
                f"{self._history.span_ns / NS_PER_S:g} s before {stamp_text(newest.stamp_ns)}); "
                "ignored"
            )
        if topic is ODOM:
            motion = decode_odometry(msg, self._topic_name(topic))
            if not self._history.add(motion):
                raise InputError(f"{where} is not newer than the last odometry; ignored")
            self._odom_frames = (str(msg.header.frame_id), str(msg.child_frame_id))
        elif topic is LANE_MODEL:
            self._newest[topic.name] = decode_lane_model(
                msg, self._topic_name(topic), self._max_lane_points
            )
        elif topic is ACCEL:
            self._newest[topic.name] = decode_accel(msg, self._topic_name(topic))
        else:
            self._newest[topic.name] = decode_plan_points(msg, self._topic_name(topic))

    def _fresh(self, topic: Topic, now_ns: int, max_age_ns: int) -> Any:
        value = self._newest.get(topic.name)
        if value is None or now_ns - value.stamp_ns > max_age_ns:
            return None
        return value

    def _timer_cycle(self) -> None:
        started = time.perf_counter()
        parameters, cfp = self._active
        if parameters.sample_time != self._timer_period and self._timer is not None:
            # sample_time set live: the next cycles come at the new period
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer_period = parameters.sample_time
            self._timer = self.create_timer(self._timer_period, self._timer_cycle)
        now_ns = self._now_ns()
        try:
            self._plan_at(now_ns, parameters, cfp, started)
        except _SkipError as skip:
            self._report_failure(now_ns, skip.reason, f"{stamp_text(now_ns)}: {skip}", started)
        except QPSolveError as err:
            self._report_failure(
                now_ns, "qp_failed", f"{stamp_text(now_ns)}: {err}; no plan", started
            )
        except PlannerError as err:
            self._report_failure(
                now_ns, "bad_input", f"{stamp_text(now_ns)}: {err}; no plan", started
            )

    def _required_fresh(
        self, newest: _Stamped | None, topic: Topic, reason: str, now_ns: int, max_age_ns: int
    ) -> _Stamped:
        """A required input of the timer cycle: its newest message, or the skip reason
        ``no_<reason>`` (none yet) or ``<reason>_stale`` (older than its max age)."""
        name = self._topic_name(topic)
        if newest is None:
            raise _SkipError(f"no_{reason}", f"no {name} yet; no plan")
        if now_ns - newest.stamp_ns > max_age_ns:
            parameter = f"max_{reason}_age"
            raise _SkipError(
                f"{reason}_stale",
                f"newest {name} is {(now_ns - newest.stamp_ns) / NS_PER_S:.3f} s old "
                f"({parameter}); no plan",
            )
        return newest

    def _lane_now(self, now_ns: int) -> tuple[LaneEstimate, Any, str]:
        """The cycle's lane estimate, its points in ``odom`` and where they came from."""
        lane: LaneEstimate = self._required_fresh(
            self._newest.get(LANE_MODEL.name), LANE_MODEL, "lane", now_ns, self._max_lane_age_ns
        )
        name = self._topic_name(LANE_MODEL)
        odom_frame, child_frame = self._odom_frames
        if lane.frame_id == odom_frame:
            return lane, lane.points_xy, LANE_IN_ODOM
        if lane.frame_id != child_frame:
            raise _SkipError(
                "lane_frame",
                f"{name} at stamp {stamp_text(lane.stamp_ns)} is in frame {lane.frame_id!r}, "
                f"neither {odom_frame!r} nor {child_frame!r} ({self._topic_name(ODOM)}'s frame "
                "and child frame); no plan",
            )
        kept = self._lane_in_odom
        if kept is not None and kept[0] is lane:
            return lane, kept[1], LANE_MOVED
        try:
            points = lane_in_odom_frame(lane.points_xy, lane.stamp_ns, self._history)
        except InputError as err:
            # Stamped after the newest odometry (a late odometry message): the lane moved
            # into odom before, while it is fresh enough, rather than no plan.
            if kept is not None and now_ns - kept[0].stamp_ns <= self._max_lane_age_ns:
                return kept[0], kept[1], LANE_MOVED
            message = f"{name} at stamp {stamp_text(lane.stamp_ns)}: {err}"
            raise _SkipError("lane_no_pose", message) from err
        self._lane_in_odom = (lane, points)
        return lane, points, LANE_MOVED

    def _plan_at(
        self,
        now_ns: int,
        parameters: PlannerParameters,
        cfp: PlannerWeights,
        started: float,
        dropped: list[str] | None = None,
    ) -> None:
        odom = self._required_fresh(
            self._history.newest, ODOM, "odom", now_ns, self._max_odom_age_ns
        )
        lane, lane_points, lane_source = self._lane_now(now_ns)
        n, ts = parameters.horizon_steps, parameters.sample_time
        accel: Acceleration | None = self._fresh(ACCEL, now_ns, self._max_odom_age_ns)
        planned = self._fresh(LONGITUDINAL_PLAN, now_ns, self._max_plan_age_ns)
        if planned is not None:
            profile = resample_longitudinal_plan(
                planned.stamp_ns, planned.offsets_s, planned.arc_length_m, planned.speed_mps,
                now_ns, n, ts, f"{self._topic_name(LONGITUDINAL_PLAN)} at stamp "
                f"{stamp_text(planned.stamp_ns)}",
            )  # fmt: skip
            speed_source = LONGITUDINAL_PLAN.name
        else:
            a = accel.longitudinal_mps2 if accel is not None else 0.0
            profile = constant_acceleration_plan(now_ns, odom.speed_mps, a, n, ts)
            speed_source = ACCEL.name if accel is not None else "constant_speed"
        kappa_dot, source = curvature_rate(odom, accel, self._previous)
        kappa_ddot = self._previous.curvature_accel_at(odom.stamp_ns) if self._previous else 0.0
        advanced = advance_motion(odom, kappa_dot, kappa_ddot, now_ns)
        motion: VehicleMotion = advanced.motion
        try:
            step = planning_problem(
                motion, lane_points, profile, advanced.curvature_rate, source, ts,
                parameters.u_min, parameters.u_max,
            )  # fmt: skip
        except LaneGeometryError as err:
            fallback = self._planned_lane
            if self._planned_with(lane) or fallback is None:
                raise
            # never planned with: dropped (prepare's rule), the last plan's lane plans
            self._newest[LANE_MODEL.name] = fallback
            note = self._dropped(lane, err)
            self._plan_at(now_ns, parameters, cfp, started, [*(dropped or []), note])
            return
        plan = self._solve(step.problem, cfp)
        self._publish_plan(
            now_ns, parameters, step, profile, plan, self._odom_frames[0], lane, started,
            speed_source, lane_source,
            [
                ("speed_source", speed_source),
                ("lane_source", lane_source),
                ("odom_stamp", stamp_text(odom.stamp_ns)),
                *_dropped_values(dropped),
            ],
        )  # fmt: skip

    # -- statuses ----------------------------------------------------------------

    def _report_failure(
        self, stamp_ns: int, reason: str, message: str, started: float | None = None
    ) -> None:
        self._warn(message)
        if started is not None:  # a cycle, not an input refused as it arrived
            self._window.add_skip(reason, time.perf_counter() - started)
        self._publish_status(stamp_ns, DiagnosticStatus.ERROR, message, [("reason", reason)])

    def _publish_status(
        self, stamp_ns: int, level: bytes, message: str, values: list[tuple[str, str]]
    ) -> None:
        """One cycle's status on ``~/cycle_status``."""
        self._status_pub.publish(
            self._writer.diagnostics(
                stamp_ns,
                level,
                self._status_name,
                message,
                [("stamp", stamp_text(stamp_ns)), *values],
            )
        )

    def _input_ages(self, now_ns: int) -> dict[str, float]:
        stamps: dict[str, int] = {}
        if self.mode is CycleMode.TIMER:
            newest = self._history.newest
            if newest is not None:
                stamps[ODOM.name] = newest.stamp_ns
            stamps.update({t: v.stamp_ns for t, v in self._newest.items()})
        return {t: (now_ns - s) / NS_PER_S for t, s in stamps.items()}

    def _publish_summary(self) -> None:
        """The window's summary on ``/diagnostics`` (about once a second)."""
        now_ns = self._now_ns()
        window, self._window = self._window, CycleWindow(now_ns)
        timer = self.mode is CycleMode.TIMER
        required = tuple(t.name for t in INPUTS if t.required) if timer else ()
        level, message, values = window.summary(
            now_ns, self._active[0].sample_time, required, self._input_ages(now_ns),
            idle_is_ok=not timer,
        )  # fmt: skip
        values = [("cycle_mode", self.mode.value), *values]
        self._diagnostics_pub.publish(
            self._writer.diagnostics(now_ns, int(level), self._status_name, message, values)
        )


def _dropped_values(dropped: list[str] | None) -> list[tuple[str, str]]:
    """The cycle status's ``dropped_lane`` value: the lane estimates a cycle dropped."""
    return [("dropped_lane", ", ".join(dropped))] if dropped else []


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
    """The ``planner`` executable (``args`` None: ``sys.argv``, and the process leaves as
    soon as the node is down: :func:`_leave`)."""
    code = _main(args)
    if args is None:
        _leave(code)
    return code


def _leave(code: int) -> NoReturn:
    """Exit now with ``code``. Once the node and the context are shut down, the
    interpreter's own teardown of rclpy's and DDS's objects took 1 to 3 s more (measured:
    SIGTERM to exit 1.2 s idle, 3.7 s on a loaded machine), past the 2 s a stop may take;
    nothing is left to write but the standard streams, flushed here."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _main(args: Sequence[str] | None) -> int:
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
    stops = StopSignals().install()
    try:
        return _run_node(argv, executor_name, stops)
    except (KeyboardInterrupt, TerminatedError):  # while it was made or configured
        rclpy.try_shutdown()
        return 0


def _run_node(argv: list[str], executor_name: str, stops: StopSignals) -> int:
    """Start rclpy, make, configure and activate the node, spin until the context shuts
    down; a signal before the spin raises (``stops``), during it it is rclpy's shutdown."""
    try:
        rclpy.init(args=argv)
    except Exception as err:
        return _fail(f"cannot start: {err}")
    try:
        node = PlannerNode(params_files=params_files(argv))
    except (ParameterError, rclpy.exceptions.ParameterException, ValueError) as err:
        rclpy.try_shutdown()
        return _fail(str(err))
    except Exception:
        # a signal while the node is being made: rclpy's signal handler shut the context
        # down, so creating the rest fails. That is a stop, not a fault.
        if not rclpy.ok():
            rclpy.try_shutdown()
            return 0
        raise
    try:
        if node.autostart and not _start(node):
            node.destroy_node()
            rclpy.try_shutdown()
            return _fail("configure or activate failed (autostart): see the log above")
        executor = make_executor(executor_name)
        executor.add_node(node)
        stops.quiet = True
        if stops.received is None and rclpy.ok():
            _spin(executor, node, executor_name)
    except ExternalShutdownException:
        pass
    except Exception:
        # SIGINT/SIGTERM mid-cycle: rclpy shut the context down under a callback (e.g.
        # "publisher's context is invalid"); a stop, not a fault.
        if rclpy.ok():
            raise
    finally:
        with contextlib.suppress(Exception):  # the context may already be gone
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _start(node: PlannerNode) -> bool:
    """configure, then activate (the parameter autostart); whether both succeeded."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return False
    return bool(node.trigger_activate() == TransitionCallbackReturn.SUCCESS)


if __name__ == "__main__":
    raise SystemExit(main())
