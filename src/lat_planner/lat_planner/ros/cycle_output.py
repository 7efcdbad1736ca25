"""What a planning cycle leaves behind (design section 4): the trajectory (and the path
for viewers), one status on ``~/cycle_status`` per cycle, planned or not, the window the
``/diagnostics`` summary is made of, and the last plan (kappa_dot's fallback, the lane
estimate it used).

The status keys are :mod:`lat_planner.cycle_status`'s; the summary's levels
:mod:`lat_planner.cycle_diagnostics`'.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus

from lat_planner import cycle_status as key
from lat_planner.cycle_diagnostics import CycleWindow, Level
from lat_planner.frenet_state import LongitudinalPlan, PreviousPlan
from lat_planner.lane_geometry import LaneGeometryError
from lat_planner.mpc import Plan
from lat_planner.planner_parameters import PlannerParameters
from lat_planner.ros.runtime import message_class, topic_qos
from lat_planner.ros.topics import CdrWriter, LaneEstimate, planned_path_geometry
from lat_planner.stamps_and_frames import stamp_text
from lat_planner.topic_table import (
    CYCLE_STATUS,
    DIAGNOSTICS,
    LANE_MODEL,
    PATH,
    TRAJECTORY,
    CycleMode,
    Topic,
)

WARN_THROTTLE_S = 2.0


class CycleOutput:
    """The node's four outputs and the record of its last plan (made by configure)."""

    def __init__(self, node: Any, mode: CycleMode, publish_path: bool) -> None:
        """``node``: the lifecycle node whose publishers these are."""
        self._node = node
        self._publish_path = publish_path
        self._writer = CdrWriter()
        self._name = node.get_fully_qualified_name()

        def publisher(topic: Topic) -> Any:
            return node.create_lifecycle_publisher(
                message_class(topic), topic.name, topic_qos(topic, mode)
            )

        self._trajectory_pub = publisher(TRAJECTORY)
        self._path_pub = publisher(PATH)
        self._status_pub = publisher(CYCLE_STATUS)
        self._diagnostics_pub = publisher(DIAGNOSTICS)
        self.window = CycleWindow(node.now_ns())
        self.previous: PreviousPlan | None = None
        self.planned_lane: LaneEstimate | None = None  # the lane estimate of the last plan
        self.cycles = 0

    def destroy(self) -> None:
        for publisher in (
            self._trajectory_pub, self._path_pub, self._status_pub, self._diagnostics_pub,
        ):  # fmt: skip
            self._node.destroy_lifecycle_publisher(publisher)

    def topic_name(self, topic: Topic) -> str:
        return str(self._node.resolve_topic_name(topic.name))

    def warn(self, message: str) -> None:
        self._node.get_logger().warning(message, throttle_duration_sec=WARN_THROTTLE_S)

    # -- the last plan -----------------------------------------------------------

    def planned_with(self, lane: LaneEstimate) -> bool:
        """Whether the last plan used this lane estimate (its stamp: the lock-step replay
        may send the same estimate again)."""
        planned = self.planned_lane
        return planned is not None and planned.stamp_ns == lane.stamp_ns

    def dropped(self, lane: LaneEstimate, err: LaneGeometryError) -> str:
        """Warn that ``lane`` is dropped; the status value naming it."""
        where = f"{self.topic_name(LANE_MODEL)} at stamp {stamp_text(lane.stamp_ns)}"
        self.warn(f"{where} cannot be read ({err.reason}: {err}); dropped")
        return f"{stamp_text(lane.stamp_ns)} ({err.reason})"

    # -- publishing --------------------------------------------------------------

    def failure(
        self, stamp_ns: int, reason: str, message: str, started: float | None = None
    ) -> None:
        """A cycle (``started``: its perf_counter) or an input that planned nothing."""
        self.warn(message)
        if started is not None:  # a cycle, not an input refused as it arrived
            self.window.add_skip(reason, time.perf_counter() - started)
        self._publish_status(stamp_ns, DiagnosticStatus.ERROR, message, [(key.REASON, reason)])

    def plan(
        self,
        stamp_ns: int,
        parameters: PlannerParameters,
        step: Any,
        profile: LongitudinalPlan,
        plan: Plan,
        odom_frame: str,
        lane: LaneEstimate,
        started: float,
        sources: tuple[str, str],
        extra: list[tuple[str, str]],
    ) -> None:
        """Publish a cycle's plan (``sources``: its speed and lane sources) and its status."""
        self.previous = PreviousPlan(
            stamp_ns, parameters.sample_time, plan.states[:, 3].copy(), plan.inputs.copy()
        )
        self.planned_lane = lane
        self._trajectory_pub.publish(
            self._writer.trajectory(stamp_ns, plan.states, plan.inputs, parameters.sample_time)
        )
        # A path nobody subscribes to is not computed (DDS would send it nowhere).
        if self._publish_path and self._path_pub.get_subscription_count() > 0:
            points, headings = planned_path_geometry(step, profile, plan.states)
            self._path_pub.publish(self._writer.path(stamp_ns, points, headings, odom_frame))
        self.cycles += 1
        cycle_s = time.perf_counter() - started
        self.window.add_plan(plan.solve_time_s, cycle_s, *sources)
        self._publish_status(
            stamp_ns,
            DiagnosticStatus.OK,
            plan.status,
            [
                (key.SOLVE_TIME_S, repr(plan.solve_time_s)),
                (key.ITERATIONS, str(plan.iterations)),
                (key.CURVATURE_RATE_SOURCE, step.curvature_rate_source.value),
                (key.LANE_STAMP, stamp_text(lane.stamp_ns)),
                (key.LATERAL_OFFSET_M, repr(step.foot.offset_m)),
                (key.CYCLE_TIME_S, repr(cycle_s)),
                *extra,
            ],
        )

    def _publish_status(
        self, stamp_ns: int, level: bytes, message: str, values: list[tuple[str, str]]
    ) -> None:
        self._status_pub.publish(
            self._writer.diagnostics(
                stamp_ns, level, self._name, message, [(key.STAMP, stamp_text(stamp_ns)), *values]
            )
        )

    def summary(
        self,
        now_ns: int,
        summarise: Callable[[CycleWindow], tuple[Level, str, list[tuple[str, str]]]],
    ) -> None:
        """Close the window and publish ``summarise(window)`` on ``/diagnostics``."""
        window, self.window = self.window, CycleWindow(now_ns)
        level, message, values = summarise(window)
        self._diagnostics_pub.publish(
            self._writer.diagnostics(now_ns, int(level), self._name, message, values)
        )


def dropped_values(dropped: list[str] | None) -> list[tuple[str, str]]:
    """The cycle status's ``dropped_lane`` value: the lane estimates a cycle dropped."""
    return [(key.DROPPED_LANE, ", ".join(dropped))] if dropped else []
