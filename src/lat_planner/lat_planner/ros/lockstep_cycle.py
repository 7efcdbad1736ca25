"""The lock-step planning cycle (``cycle_mode: lockstep``; replays, ``play``, the ros
backend; design section 4).

Which inputs plan is :class:`lat_planner.stamp_synchronizer.StampSynchronizer`'s rule
(a stamp plans once ``odom`` and ``longitudinal_plan`` stamped the same have arrived,
with the newest lane estimate at or before it); this shell decodes the messages and
turns a complete slot into a plan:

* the lane estimate must be at most ``max_lane_age`` old and in odometry's frame;
* kappa_dot comes from ``accel``, else from the previous plan at S, else 0;
* a lane estimate the lane reader cannot read, never planned with before, is dropped
  (prepare's rule) and the cycle plans with the one before it (``dropped_lane``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from lat_planner.cycle_status import LANE_IN_ODOM
from lat_planner.errors import PlannerError, QPSolveError
from lat_planner.frenet_state import (
    Acceleration,
    curvature_rate,
    planning_problem,
    vehicle_on_lane,
)
from lat_planner.lane_geometry import LaneGeometryError
from lat_planner.mpc import Plan
from lat_planner.planner_parameters import PlannerParameters, StartupParameters
from lat_planner.ros.cycle_output import CycleOutput, dropped_values
from lat_planner.ros.topics import (
    LaneEstimate,
    decode_accel,
    decode_lane_model,
    decode_longitudinal_plan,
    decode_odometry,
    stamp_to_ns,
)
from lat_planner.solvers import StepPlanner
from lat_planner.stamp_synchronizer import DroppedStamp, PendingInputs, StampSynchronizer
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_planner.topic_table import ACCEL, LANE_MODEL, LONGITUDINAL_PLAN, ODOM, Topic
from lat_planner.weights import PlannerWeights

ActiveParameters = Callable[[], tuple[PlannerParameters, PlannerWeights]]


class LockstepCycle:
    """Collects each stamp's inputs and plans complete stamps (module docstring)."""

    def __init__(
        self,
        output: CycleOutput,
        planner: StepPlanner,
        startup: StartupParameters,
        active: ActiveParameters,
    ) -> None:
        self.output = output
        self.planner = planner
        self.active = active
        self.sync: StampSynchronizer[LaneEstimate] = StampSynchronizer(startup.wait_for_accel)
        self._max_lane_points = startup.max_lane_points
        self._max_lane_age_ns = round(startup.max_lane_age * NS_PER_S)

    def on_input(self, topic: Topic, msg: Any) -> None:
        """A decoded input message (``PlannerError`` for a bad one)."""
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if topic is LANE_MODEL:
            name = self.output.topic_name(topic)
            self.sync.add_lane(decode_lane_model(msg, name, self._max_lane_points))
            return
        arrival = self.sync.add(topic, stamp_ns, msg)
        for dropped in arrival.dropped:
            self._report_dropped(dropped)
        if arrival.odom_waiting:
            self._read_lane_ahead(stamp_ns, msg)
        if arrival.complete is not None:
            self.cycle(stamp_ns, arrival.complete, time.perf_counter())

    def _report_dropped(self, dropped: DroppedStamp) -> None:
        names = ", ".join(self.output.topic_name(t) for t in dropped.missing)
        self.output.failure(
            dropped.stamp_ns,
            "incomplete",
            f"inputs at stamp {stamp_text(dropped.stamp_ns)} incomplete "
            f"(missing {names}; {dropped.why}); no plan",
        )

    def _read_lane_ahead(self, stamp_ns: int, odom: Any) -> None:
        """The vehicle's foot on its lane estimate, read while the stamp's other inputs
        are on their way (the cycle uses it if its lane estimate is still this one, and
        reports every problem itself: here a problem only means nothing is read ahead)."""
        slot = self.sync.pending(stamp_ns)
        lane = self.sync.lane_for(stamp_ns)
        if (
            slot is None
            or lane is None
            or stamp_ns - lane.stamp_ns > self._max_lane_age_ns
            or lane.frame_id != str(odom.header.frame_id)
        ):
            return
        try:
            motion = decode_odometry(odom, self.output.topic_name(ODOM))
            slot.read_ahead = (lane, motion, vehicle_on_lane(motion, lane.points_xy))
        except PlannerError:
            pass

    def cycle(
        self, stamp_ns: int, slot: PendingInputs, started: float, dropped: list[str] | None = None
    ) -> None:
        """Plan the complete ``slot``; ``dropped``: the lane estimates dropped so far."""
        parameters, cfp = self.active()  # this cycle's parameters, whatever is set meanwhile
        out = self.output
        lane = self.sync.lane_for(stamp_ns)
        if lane is None or stamp_ns - lane.stamp_ns > self._max_lane_age_ns:
            why = (
                "no lane estimate stamped at or before it"
                if lane is None
                else f"newest lane estimate is {(stamp_ns - lane.stamp_ns) / NS_PER_S:.3f} s old"
            )
            out.failure(
                stamp_ns,
                "no_lane" if lane is None else "lane_stale",
                f"stamp {stamp_text(stamp_ns)}: {why} (max_lane_age); no plan",
                started,
            )
            return
        odom_frame = str(slot.odom.header.frame_id)
        if lane.frame_id != odom_frame:
            out.failure(
                stamp_ns,
                "lane_frame",
                f"{out.topic_name(LANE_MODEL)} at stamp {stamp_text(lane.stamp_ns)} is in "
                f"frame {lane.frame_id!r}, {out.topic_name(ODOM)} in {odom_frame!r}; no plan",
                started,
            )
            return
        try:
            ahead = slot.read_ahead
            if ahead is not None and ahead[0] is lane:  # read when odom came (the same values)
                motion, on_lane = ahead[1], ahead[2]
            else:
                motion, on_lane = decode_odometry(slot.odom, out.topic_name(ODOM)), None
            profile = decode_longitudinal_plan(
                slot.plan,
                parameters.horizon_steps,
                parameters.sample_time,
                out.topic_name(LONGITUDINAL_PLAN),
            )
            accel: Acceleration | None = (
                decode_accel(slot.accel, out.topic_name(ACCEL)) if slot.accel else None
            )
            kappa_dot, source = curvature_rate(motion, accel, out.previous)
            step = planning_problem(
                motion, lane.points_xy, profile, kappa_dot, source, parameters.sample_time,
                parameters.u_min, parameters.u_max, on_lane=on_lane,
            )  # fmt: skip
            plan = self.solve(step.problem, cfp)
        except LaneGeometryError as err:
            if out.planned_with(lane):
                out.failure(
                    stamp_ns, "bad_input", f"stamp {stamp_text(stamp_ns)}: {err}; no plan", started
                )
                return
            # never planned with: dropped (prepare's rule), the one before it plans
            self.sync.drop_lane(lane)
            self.cycle(stamp_ns, slot, started, [*(dropped or []), out.dropped(lane, err)])
            return
        except QPSolveError as err:
            out.failure(
                stamp_ns, "qp_failed", f"stamp {stamp_text(stamp_ns)}: {err}; no plan", started
            )
            return
        except PlannerError as err:
            out.failure(
                stamp_ns, "bad_input", f"stamp {stamp_text(stamp_ns)}: {err}; no plan", started
            )
            return
        out.plan(
            stamp_ns, parameters, step, profile, plan, odom_frame, lane, started,
            (LONGITUDINAL_PLAN.name, LANE_IN_ODOM), dropped_values(dropped),
        )  # fmt: skip

    def solve(self, problem: Any, cfp: PlannerWeights) -> Plan:
        return self.planner.plan(problem, cfp)
