"""The timer planning cycle (``cycle_mode: timer``; a vehicle's asynchronous sensors;
design section 4). The rules of what a cycle at clock time t plans from are
:mod:`lat_planner.timer_cycle`'s; this shell keeps the newest decoded input of each kind
and runs those rules:

* odometry: the newest, at most ``max_odom_age`` old; lane: the newest ``lane_model`` at
  most ``max_lane_age`` old, in ``odom`` or in odometry's ``child_frame_id`` at its own
  stamp (moved into ``odom`` with the odometry pose interpolated at that stamp);
* speed profile: the newest ``longitudinal_plan`` at most ``max_plan_age`` old, else a
  constant-acceleration profile from a fresh ``accel``, else constant speed;
* the state at the odometry stamp is advanced to t by eq. 1; the trajectory is stamped t;
* an input stamped more than ``max_future_stamp`` ahead of the clock, or older than the
  odometry history, is refused with the reason.
"""

from __future__ import annotations

from typing import Any, Protocol, TypeVar

from lat_planner import cycle_status as key
from lat_planner.errors import PlannerError
from lat_planner.frenet_state import Acceleration, InputError, curvature_rate, planning_problem
from lat_planner.lane_geometry import LaneGeometryError
from lat_planner.planner_parameters import PlannerParameters, StartupParameters
from lat_planner.ros.cycle_output import CycleOutput, dropped_values
from lat_planner.ros.topics import (
    LaneEstimate,
    decode_accel,
    decode_lane_model,
    decode_odometry,
    decode_plan_points,
    stamp_to_ns,
)
from lat_planner.solvers import StepPlanner
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_planner.timer_cycle import (
    OdometryHistory,
    advance_motion,
    constant_acceleration_plan,
    lane_in_odom_frame,
    resample_longitudinal_plan,
)
from lat_planner.topic_table import ACCEL, LANE_MODEL, LONGITUDINAL_PLAN, ODOM, Topic
from lat_planner.weights import PlannerWeights


class _HasStamp(Protocol):
    @property
    def stamp_ns(self) -> int: ...


_Stamped = TypeVar("_Stamped", bound=_HasStamp)


class SkipError(PlannerError):
    """A cycle planned nothing: ``reason`` is the short key the summary counts."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class TimerPlanning:
    """The newest inputs and the cycle at clock time t (module docstring)."""

    def __init__(self, output: CycleOutput, planner: StepPlanner, startup: StartupParameters):
        self.output = output
        self.planner = planner
        self._max_lane_points = startup.max_lane_points
        self._max_lane_age_ns = round(startup.max_lane_age * NS_PER_S)
        self._max_odom_age_ns = round(startup.max_odom_age * NS_PER_S)
        self._max_plan_age_ns = round(startup.max_plan_age * NS_PER_S)
        self._max_future_ns = round(startup.max_future_stamp * NS_PER_S)
        self.history = OdometryHistory(startup.odom_history)
        self._odom_frames: tuple[str, str] = ("", "")  # header.frame_id, child_frame_id
        self.newest: dict[str, Any] = {}  # topic name -> decoded value
        self._lane_in_odom: tuple[LaneEstimate, Any] | None = None  # a moved lane, kept

    def on_input(self, topic: Topic, msg: Any, now_ns: int) -> None:
        """Keep the newest of each input (decoded: a bad one is refused as it arrives)."""
        stamp_ns = stamp_to_ns(msg.header.stamp)
        name = self.output.topic_name(topic)
        where = f"{name} at stamp {stamp_text(stamp_ns)}"
        if stamp_ns - now_ns > self._max_future_ns:
            raise InputError(
                f"{where} is {(stamp_ns - now_ns) / NS_PER_S:.3f} s ahead of the node clock "
                "(max_future_stamp); ignored"
            )
        newest = self.history.newest
        if newest is not None and newest.stamp_ns - stamp_ns > self.history.span_ns:
            raise InputError(
                f"{where} is older than the odometry history (odom_history, "
                f"{self.history.span_ns / NS_PER_S:g} s before {stamp_text(newest.stamp_ns)}); "
                "ignored"
            )
        if topic is ODOM:
            motion = decode_odometry(msg, name)
            if not self.history.add(motion):
                raise InputError(f"{where} is not newer than the last odometry; ignored")
            self._odom_frames = (str(msg.header.frame_id), str(msg.child_frame_id))
        elif topic is LANE_MODEL:
            self.newest[topic.name] = decode_lane_model(msg, name, self._max_lane_points)
        elif topic is ACCEL:
            self.newest[topic.name] = decode_accel(msg, name)
        else:
            self.newest[topic.name] = decode_plan_points(msg, name)

    def input_ages(self, now_ns: int) -> dict[str, float]:
        """Each input's age at ``now_ns`` (s), for the summary."""
        stamps: dict[str, int] = {}
        newest = self.history.newest
        if newest is not None:
            stamps[ODOM.name] = newest.stamp_ns
        stamps.update({t: v.stamp_ns for t, v in self.newest.items()})
        return {t: (now_ns - s) / NS_PER_S for t, s in stamps.items()}

    def _fresh(self, topic: Topic, now_ns: int, max_age_ns: int) -> Any:
        value = self.newest.get(topic.name)
        if value is None or now_ns - value.stamp_ns > max_age_ns:
            return None
        return value

    def _required_fresh(
        self, newest: _Stamped | None, topic: Topic, reason: str, now_ns: int, max_age_ns: int
    ) -> _Stamped:
        """A required input: its newest message, or the skip reason ``no_<reason>`` (none
        yet) or ``<reason>_stale`` (older than its max age)."""
        name = self.output.topic_name(topic)
        if newest is None:
            raise SkipError(f"no_{reason}", f"no {name} yet; no plan")
        if now_ns - newest.stamp_ns > max_age_ns:
            raise SkipError(
                f"{reason}_stale",
                f"newest {name} is {(now_ns - newest.stamp_ns) / NS_PER_S:.3f} s old "
                f"(max_{reason}_age); no plan",
            )
        return newest

    def _lane_now(self, now_ns: int) -> tuple[LaneEstimate, Any, str]:
        """The cycle's lane estimate, its points in ``odom`` and where they came from."""
        lane: LaneEstimate = self._required_fresh(
            self.newest.get(LANE_MODEL.name), LANE_MODEL, "lane", now_ns, self._max_lane_age_ns
        )
        name = self.output.topic_name(LANE_MODEL)
        odom_frame, child_frame = self._odom_frames
        if lane.frame_id == odom_frame:
            return lane, lane.points_xy, key.LANE_IN_ODOM
        if lane.frame_id != child_frame:
            raise SkipError(
                "lane_frame",
                f"{name} at stamp {stamp_text(lane.stamp_ns)} is in frame {lane.frame_id!r}, "
                f"neither {odom_frame!r} nor {child_frame!r} "
                f"({self.output.topic_name(ODOM)}'s frame and child frame); no plan",
            )
        kept = self._lane_in_odom
        if kept is not None and kept[0] is lane:
            return lane, kept[1], key.LANE_MOVED
        try:
            points = lane_in_odom_frame(lane.points_xy, lane.stamp_ns, self.history)
        except InputError as err:
            # Stamped after the newest odometry (a late odometry message): the lane moved
            # into odom before, while it is fresh enough, rather than no plan.
            if kept is not None and now_ns - kept[0].stamp_ns <= self._max_lane_age_ns:
                return kept[0], kept[1], key.LANE_MOVED
            message = f"{name} at stamp {stamp_text(lane.stamp_ns)}: {err}"
            raise SkipError("lane_no_pose", message) from err
        self._lane_in_odom = (lane, points)
        return lane, points, key.LANE_MOVED

    def plan_at(
        self,
        now_ns: int,
        parameters: PlannerParameters,
        cfp: PlannerWeights,
        started: float,
        dropped: list[str] | None = None,
    ) -> None:
        """The cycle at clock time ``now_ns``: a plan published, or :class:`SkipError`,
        ``QPSolveError`` or ``PlannerError`` saying why not."""
        out = self.output
        odom = self._required_fresh(
            self.history.newest, ODOM, "odom", now_ns, self._max_odom_age_ns
        )
        lane, lane_points, lane_source = self._lane_now(now_ns)
        n, ts = parameters.horizon_steps, parameters.sample_time
        accel: Acceleration | None = self._fresh(ACCEL, now_ns, self._max_odom_age_ns)
        planned = self._fresh(LONGITUDINAL_PLAN, now_ns, self._max_plan_age_ns)
        if planned is not None:
            profile = resample_longitudinal_plan(
                planned.stamp_ns, planned.offsets_s, planned.arc_length_m, planned.speed_mps,
                now_ns, n, ts, f"{out.topic_name(LONGITUDINAL_PLAN)} at stamp "
                f"{stamp_text(planned.stamp_ns)}",
            )  # fmt: skip
            speed_source = LONGITUDINAL_PLAN.name
        else:
            a = accel.longitudinal_mps2 if accel is not None else 0.0
            profile = constant_acceleration_plan(now_ns, odom.speed_mps, a, n, ts)
            speed_source = ACCEL.name if accel is not None else key.CONSTANT_SPEED
        previous = out.previous
        kappa_dot, source = curvature_rate(odom, accel, previous)
        kappa_ddot = previous.curvature_accel_at(odom.stamp_ns) if previous else 0.0
        advanced = advance_motion(odom, kappa_dot, kappa_ddot, now_ns)
        try:
            step = planning_problem(
                advanced.motion, lane_points, profile, advanced.curvature_rate, source, ts,
                parameters.u_min, parameters.u_max,
            )  # fmt: skip
        except LaneGeometryError as err:
            fallback = out.planned_lane
            if out.planned_with(lane) or fallback is None:
                raise
            # never planned with: dropped (prepare's rule), the last plan's lane plans
            self.newest[LANE_MODEL.name] = fallback
            note = out.dropped(lane, err)
            self.plan_at(now_ns, parameters, cfp, started, [*(dropped or []), note])
            return
        plan = self.planner.plan(step.problem, cfp)
        out.plan(
            now_ns, parameters, step, profile, plan, self._odom_frames[0], lane, started,
            (speed_source, lane_source),
            [
                (key.SPEED_SOURCE, speed_source),
                (key.LANE_SOURCE, lane_source),
                (key.ODOM_STAMP, stamp_text(odom.stamp_ns)),
                *dropped_values(dropped),
            ],
        )  # fmt: skip
