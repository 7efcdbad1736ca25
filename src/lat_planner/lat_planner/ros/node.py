"""``lat_planner planner``: the ROS 2 shell around the planner core (design section 4).

Run::

    planner --ros-args --params-file share/lat_planner/config/planner.yaml [-r __ns:=/car1]
    planner --ros-args -p cycle_mode:=timer ...   # in a vehicle

Topic names, types and QoS are in the one topic table (:mod:`lat_planner.topic_table`),
what each message carries in :mod:`lat_planner.ros.topics`. This module is the wiring and
the lifecycle; the parts are apart:

* parameters: :mod:`lat_planner.ros.parameter_guard` (declared, checked, swapped whole);
* the cycles: :mod:`lat_planner.ros.lockstep_cycle` (over
  :mod:`lat_planner.stamp_synchronizer`) and :mod:`lat_planner.ros.timer_planning` (over
  :mod:`lat_planner.timer_cycle`);
* what a cycle publishes: :mod:`lat_planner.ros.cycle_output` (status keys:
  :mod:`lat_planner.cycle_status`);
* the process (arguments, spin, stop): :mod:`lat_planner.ros.planner_process`.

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
* Bounded memory, documented eviction (:mod:`lat_planner.stamp_synchronizer`): at most
  ``MAX_PENDING_STAMPS`` incomplete stamps are kept; beyond that the one that arrived first is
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

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from lat_planner.cycle_diagnostics import CycleWindow
from lat_planner.errors import PlannerError, QPSolveError
from lat_planner.planner_parameters import PlannerParameters
from lat_planner.qp import PlanningProblem
from lat_planner.ros.cycle_output import CycleOutput
from lat_planner.ros.lockstep_cycle import LockstepCycle
from lat_planner.ros.parameter_guard import ParameterGuard
from lat_planner.ros.runtime import message_class, topic_qos
from lat_planner.ros.timer_planning import SkipError, TimerPlanning
from lat_planner.ros.topics import CdrReader, stamp_to_ns
from lat_planner.solvers import make_step_planner
from lat_planner.stamps_and_frames import stamp_text
from lat_planner.topic_table import INPUTS, CycleMode, Topic
from lat_planner.weights import PlannerWeights

NODE_NAME = "lat_planner"
SUMMARY_PERIOD_S = 1.0  # the /diagnostics summary


class PlannerNode(LifecycleNode):
    """Plans at every complete set of inputs (lockstep) or every Ts (timer); parameters
    swap whole between cycles."""

    def __init__(self, params_files: Sequence[Path] = (), **kwargs: Any) -> None:
        """``params_files``: the ``--params-file`` files of its command line, checked to
        hold a section for this node and named where an unknown parameter is set."""
        super().__init__(NODE_NAME, **kwargs)
        self._guard = ParameterGuard(self, params_files)  # ParameterError on a bad one
        self._startup = startup = self._guard.startup
        self.mode = CycleMode(startup.cycle_mode)
        self._planner = make_step_planner(startup.qp_solver)  # the solver registry
        self.autostart = startup.autostart
        # Inputs decoded and outputs serialized with rosbags (lat_planner.ros.topics):
        # bytes both ways, no rclpy message objects on the planning path.
        self._readers = {t.name: CdrReader(message_class(t), t.type_name) for t in INPUTS}
        self._timer_period = self.parameters.sample_time
        # Made by configure, removed by cleanup (a managed node: module docstring). Not
        # named rclpy's own ``_subscriptions``/``_publishers``: replacing those lists hid
        # the /clock subscription from the executor, so use_sim_time never advanced.
        self._active_now = False
        self._input_subscriptions: list[Any] = []
        self.output: CycleOutput | None = None
        self.lockstep: LockstepCycle | None = None
        self.timer_planning: TimerPlanning | None = None
        self._timer: Any = None
        self._summary_timer: Any = None

    @property
    def parameters(self) -> PlannerParameters:
        """The parameters the next planning cycle uses."""
        return self._guard.active[0]

    @property
    def cycles(self) -> int:
        """The number of cycles that planned since configure."""
        return self.output.cycles if self.output is not None else 0

    def now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    # -- lifecycle (a managed node) ------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publishers and subscriptions made; the chosen solver's kernels compiled (numba,
        from its cache when there), so that the first cycle is on time."""
        self.output = output = CycleOutput(self, self.mode, self._startup.publish_path)
        if self.mode is CycleMode.TIMER:
            self.timer_planning = TimerPlanning(output, self._planner, self._startup)
        else:
            active = self._guard_active
            self.lockstep = LockstepCycle(output, self._planner, self._startup, active)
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

    def _guard_active(self) -> tuple[PlannerParameters, PlannerWeights]:
        return self._guard.active

    def _input_callback(self, topic: Topic) -> Callable[[bytes], None]:
        return lambda data: self._on_raw(topic, data)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publishers enabled, cycles start (timer mode: the planning timer)."""
        result = super().on_activate(state)
        if self.output is not None:
            self.output.window = CycleWindow(self.now_ns())
        self._timer_period = self.parameters.sample_time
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
        self._input_subscriptions = []
        if self.output is not None:
            self.output.destroy()
        self.output = self.lockstep = self.timer_planning = None

    def _warm_up(self) -> None:
        """The solver's own warm-up (the riccati kernels, bounded and unbounded, compiled or
        loaded from numba's cache), then one plan of a straight lane at 10 m/s with the
        node's parameters (osqp and active_set set up their workspaces)."""
        self._planner.warm_up()
        parameters, cfp = self._guard.active
        n = parameters.horizon_steps
        problem = PlanningProblem(
            speeds_mps=np.full(n, 10.0),
            reference=np.zeros((n + 1, 3)),
            initial_state=np.array([0.1, 0.0, 0.0, 0.0]),
            sample_time_s=parameters.sample_time,
            u_min=parameters.u_min,
            u_max=parameters.u_max,
        )
        self._planner.plan(problem, cfp)

    # -- inputs and cycles ---------------------------------------------------------

    def _on_raw(self, topic: Topic, data: bytes) -> None:
        # Every input arrives as bytes and is decoded here, so that bytes that
        # are not a valid message cost a status, not the process (rclpy raises out
        # of the executor for a typed subscription). rosbags' CDR deserialiser is
        # several times faster than rclpy's message objects, with the same field
        # values (CdrReader: rclpy's decoder reads what rosbags refuses).
        output = self.output
        if not self._active_now or output is None:  # inactive: a managed node does nothing
            return
        output.window.add_arrival(topic.name)
        try:
            msg: Any = self._readers[topic.name](data)
        except Exception as err:  # any bytes at all: report, never die on input
            output.failure(
                0,
                "bad_input",
                f"{output.topic_name(topic)}: {len(data)} bytes that are not a "
                f"{topic.type_name} ({type(err).__name__}); ignored",
            )
            return
        try:
            if self.timer_planning is not None:
                self.timer_planning.on_input(topic, msg, self.now_ns())
            elif self.lockstep is not None:
                self.lockstep.on_input(topic, msg)
        except PlannerError as err:
            output.failure(_stamp_or_zero(msg), "bad_input", f"bad input, no plan: {err}")

    def _timer_cycle(self) -> None:
        started = time.perf_counter()
        parameters, cfp = self._guard.active
        if parameters.sample_time != self._timer_period and self._timer is not None:
            # sample_time set live: the next cycles come at the new period
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer_period = parameters.sample_time
            self._timer = self.create_timer(self._timer_period, self._timer_cycle)
        planning, output = self.timer_planning, self.output
        if planning is None or output is None:
            return
        now_ns = self.now_ns()
        try:
            planning.plan_at(now_ns, parameters, cfp, started)
        except SkipError as skip:
            output.failure(now_ns, skip.reason, f"{stamp_text(now_ns)}: {skip}", started)
        except QPSolveError as err:
            output.failure(now_ns, "qp_failed", f"{stamp_text(now_ns)}: {err}; no plan", started)
        except PlannerError as err:
            output.failure(now_ns, "bad_input", f"{stamp_text(now_ns)}: {err}; no plan", started)

    def _publish_summary(self) -> None:
        """The window's summary on ``/diagnostics`` (about once a second)."""
        output = self.output
        if output is None:
            return
        now_ns = self.now_ns()
        planning = self.timer_planning
        required = tuple(t.name for t in INPUTS if t.required) if planning else ()
        ages = planning.input_ages(now_ns) if planning else {}

        def summarise(window: CycleWindow) -> Any:
            level, message, values = window.summary(
                now_ns, self.parameters.sample_time, required, ages, idle_is_ok=planning is None
            )
            return level, message, [("cycle_mode", self.mode.value), *values]

        output.summary(now_ns, summarise)


def _stamp_or_zero(msg: Any) -> int:
    try:
        return stamp_to_ns(msg.header.stamp)
    except (AttributeError, TypeError, ValueError):
        return 0
