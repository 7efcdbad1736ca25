"""``lat_sim play``: a raw bag's own topics, open loop, through the running planner.

What a vehicle stack would feed the planner, from a recording: the bag's
odometry and lane model messages are published as recorded (their bytes,
unchanged), plus the ``longitudinal_plan`` a longitudinal planner would give
(the recorded future speeds, integrated). One step every Ts of the drive: at
grid time ``t_k`` the newest odometry message at or before ``t_k`` (stamp S)
and every lane model up to S are published, then the plan stamped S, and the
player waits for the planner's ``trajectory`` (or its ``~/cycle_status`` status
saying why there is none) before the next step: lock-step, as fast as the
planner answers, or paced by ``rate`` (1 = real time). The bag carries no
``accel``, so the planner takes kappa_dot from its previous plan.

``record`` writes the inputs, the planner's outputs and ``/tf`` (``odom`` ->
``base_link`` of every odometry message) to an MCAP bag that Foxglove opens
with the right frames.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from lat_planner.ros.topics import encode_longitudinal_plan
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_planner.topic_table import ACCEL, LANE_MODEL, LONGITUDINAL_PLAN, ODOM
from numpy.typing import NDArray

from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_records import read_topic_records
from lat_sim.data.bag_types import DEFAULT_TOPICS, BagTopics, RawDrive
from lat_sim.data.salvaged_bag import salvaged_bag
from lat_sim.ros.sim_node import (
    OUTPUTS,
    ReplayError,
    ReplayInterruptedError,
    SimNode,
    is_ok,
)


class PlayResult(NamedTuple):
    """What the planner made of a played bag."""

    steps: int
    planned: int
    skipped: dict[str, int]  # reason (the diagnostics message without its stamp) -> steps
    trajectories: dict[int, NDArray[np.float64]]  # stamp -> (N+1, 3) kappa, kappa_dot, u

    def as_json(self) -> dict[str, object]:
        return {
            "steps": self.steps,
            "planned": self.planned,
            "planned_fraction": self.planned / self.steps if self.steps else 0.0,
            "skipped": self.skipped,
        }


def planned_speeds(
    drive: RawDrive, stamp_ns: int, horizon_steps: int, sample_time_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The longitudinal plan at ``stamp_ns``: arc lengths and speeds of tau = 0..N from the
    recorded future speeds (linear between odometry messages, held after the last)."""
    odom = drive.odometry
    # Times relative to the first message, in s: float64 ns since the epoch would
    # round to 256 ns.
    origin = int(odom.stamp_ns[0])
    t = (stamp_ns - origin) / NS_PER_S + np.arange(horizon_steps + 1) * sample_time_s
    speeds = np.interp(t, (odom.stamp_ns - origin) / NS_PER_S, odom.speed_mps)
    arc = np.concatenate(([0.0], np.cumsum(speeds[:-1] * sample_time_s)))
    return arc, speeds


def _reason(message: str) -> str:
    """A diagnostics message without the stamps in it, to count skipped steps by reason."""
    words = [w for w in message.split() if not w.rstrip(":;,").replace(".", "").isdigit()]
    return " ".join(words)


class PlayNode(SimNode):
    """Publishes a raw bag's topics step by step; collects the planner's answers."""

    def play(
        self,
        bag: str | Path,
        horizon_steps: int,
        sample_time_s: float,
        topics: BagTopics = DEFAULT_TOPICS,
        timeout_s: float = 5.0,
        rate: float | None = None,
        max_steps: int | None = None,
        warn: Callable[[str], object] | None = None,
    ) -> PlayResult:
        waits = self.get_planner_parameters(["wait_for_accel"], timeout_s)["wait_for_accel"]
        if waits:  # it would wait for every step's accel, which no raw bag carries
            raise ReplayError(
                f"planner {self.planner_name!r} runs with wait_for_accel true, but a raw bag "
                f"carries no {ACCEL.name}: restart it with -p wait_for_accel:=false"
            )
        drive = read_raw_bag(bag, topics)
        salvaged = salvaged_bag(drive)
        if salvaged is not None and warn is not None:  # what is played is not the whole bag
            warn(salvaged.message())
        records = read_topic_records(Path(bag), [topics.odometry, topics.lane_model])
        odom_bytes = [data for _, data in records.messages[topics.odometry]]
        lane_bytes = [data for _, data in records.messages[topics.lane_model]]
        if len(odom_bytes) != drive.odometry.stamp_ns.size or len(lane_bytes) != len(drive.lanes):
            raise ReplayError(f"{bag}: the bag's records and its decoded messages disagree")
        odom_ns = drive.odometry.stamp_ns
        lane_ns = np.array([lane.stamp_ns for lane in drive.lanes], dtype=np.int64)
        step_ns = round(sample_time_s * NS_PER_S)
        grid = np.arange(int(odom_ns[0]), int(odom_ns[-1]) + 1, step_ns)
        chosen = np.unique(np.searchsorted(odom_ns, grid, side="right") - 1)
        if max_steps is not None:
            chosen = chosen[:max_steps]
        planned = 0
        skipped: dict[str, int] = {}
        trajectories: dict[int, NDArray[np.float64]] = {}
        next_lane = 0
        plan_msg = None
        start_wall = time.monotonic()
        for j in chosen.tolist():
            if self.cancel.is_set():
                raise ReplayInterruptedError(f"interrupted while playing {bag}")
            stamp_ns = int(odom_ns[j])
            if rate:
                delay = start_wall + (stamp_ns - odom_ns[chosen[0]]) / NS_PER_S / rate
                time.sleep(max(0.0, delay - time.monotonic()))
            while next_lane < lane_ns.size and lane_ns[next_lane] <= stamp_ns:
                self._publish_raw(LANE_MODEL.name, int(lane_ns[next_lane]), lane_bytes[next_lane])
                next_lane += 1
            self._publish_raw(ODOM.name, stamp_ns, odom_bytes[j])
            if self.recorder is not None:
                odom = drive.odometry
                self.recorder.add_tf(stamp_ns, odom.x_m[j], odom.y_m[j], odom.yaw_rad[j])
            arc, speeds = planned_speeds(drive, stamp_ns, horizon_steps, sample_time_s)
            plan_msg = encode_longitudinal_plan(stamp_ns, arc, speeds, sample_time_s, plan_msg)
            self._publish(LONGITUDINAL_PLAN.name, stamp_ns, plan_msg)
            where = f"{bag} at {stamp_text(stamp_ns)}"
            # The first step is sent again after 0.5 s while the connection is young.
            resend = None
            if j == chosen[0]:
                lanes = [lane_bytes[i] for i in range(next_lane)][-1:]

                def resend(
                    lanes: list[bytes] = lanes, odom: bytes = odom_bytes[j], plan: object = plan_msg
                ) -> None:
                    for data in lanes:
                        self._pubs[LANE_MODEL.name].publish(data)
                    self._pubs[ODOM.name].publish(odom)
                    self._pubs[LONGITUDINAL_PLAN.name].publish(plan)

            answer, status = self._wait_for(stamp_ns, timeout_s, where, resend)
            if answer is not None:
                planned += 1
                trajectories[stamp_ns] = answer
            else:
                reason = _reason(status.message)
                skipped[reason] = skipped.get(reason, 0) + 1
        return PlayResult(len(chosen), planned, skipped, trajectories)

    def _publish_raw(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._pubs[topic].publish(data)
        if self.recorder is not None:
            self.recorder.add_serialized(
                self.resolve_topic_name(topic), OUTPUTS[topic], stamp_ns, data
            )

    def _wait_for(
        self,
        stamp_ns: int,
        timeout_s: float,
        where: str,
        resend: Callable[[], None] | None = None,
    ) -> tuple[NDArray[np.float64] | None, Any]:
        """The planner's answer to ``stamp_ns``: (trajectory, status), or (None, error status)."""
        from lat_planner.ros.topics import decode_trajectory

        deadline = time.monotonic() + timeout_s
        resend_at = time.monotonic() + 0.5 if resend is not None else math.inf
        while True:
            status = self._statuses.get(stamp_ns)
            if status is not None and not is_ok(status):
                self._statuses.clear()
                self._answers.clear()
                return None, status
            if status is not None and stamp_ns in self._answers:
                answer = self._answers.pop(stamp_ns)
                self._statuses.clear()
                self._answers.clear()
                return decode_trajectory(answer, self.trajectory_topic).curvature, status
            if self.cancel.is_set():
                raise ReplayInterruptedError(f"interrupted at {where}")
            now = time.monotonic()
            if now > deadline:
                raise ReplayError(
                    f"{where}: no answer from {self.planner_name} within {timeout_s:g} s "
                    "(planner stopped? see its log)"
                )
            if now > resend_at and resend is not None:
                resend()
                resend_at = math.inf
            self.spin_once(min(0.1, deadline - now))
