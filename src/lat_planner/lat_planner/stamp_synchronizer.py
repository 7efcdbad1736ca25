"""Which inputs a lock-step planning cycle plans from (design section 4, ``cycle_mode:
lockstep``); no ROS.

A replay sends, for every step, the lane estimate, then ``odom``, ``longitudinal_plan``
and ``accel`` stamped with the step's time. DDS orders each topic, not all of them, so
the node collects each stamp's inputs in a slot and plans once the slot is complete:

* complete: ``odom`` and ``longitudinal_plan`` (and ``accel`` where ``wait_for_accel``)
  stamped S have arrived; a stamp planned before is planned again when a new set
  arrives (a replay run twice gets its answers twice);
* bounded memory: at most ``max_pending`` incomplete stamps are kept; beyond that the
  one that arrived first is dropped (so a flood of new stamps cannot lock out a later
  complete set), and a completed stamp drops every incomplete older one;
* the lane estimates: the last ``max_lanes`` to arrive are kept (by arrival, so a
  replay that starts earlier in time than the last one is not shadowed by its lanes);
  a cycle plans with the newest stamped at or before its stamp.

Messages are opaque here (the shell decodes them); :class:`StampedLane` is all this
module needs of a lane estimate.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

from lat_planner.stamps_and_frames import stamp_text
from lat_planner.topic_table import ACCEL, LONGITUDINAL_PLAN, ODOM, Topic

MAX_PENDING_STAMPS = 32
MAX_LANES = 16


class StampedLane(Protocol):
    """What the synchronizer reads of a lane estimate."""

    @property
    def stamp_ns(self) -> int: ...


LaneT = TypeVar("LaneT", bound=StampedLane)


@dataclass
class PendingInputs:
    """The inputs of one stamp that have arrived so far."""

    odom: Any = None
    plan: Any = None
    accel: Any = None
    # What the shell read ahead when odom came before the rest (its own value: the
    # synchronizer only forgets it when a new odom replaces the old)
    read_ahead: Any = None


@dataclass(frozen=True)
class DroppedStamp:
    """An incomplete stamp given up: the inputs it lacked and why it was dropped."""

    stamp_ns: int
    missing: tuple[Topic, ...]
    why: str


@dataclass
class Arrival:
    """What one input's arrival did: ``complete`` is the slot to plan now (None: not yet),
    ``dropped`` the incomplete stamps given up, ``odom_waiting``: odometry came and the
    stamp still waits for the rest (the moment to read the lane ahead)."""

    complete: PendingInputs | None = None
    dropped: list[DroppedStamp] = field(default_factory=list)
    odom_waiting: bool = False


class StampSynchronizer(Generic[LaneT]):
    """Pending slots by stamp and the ring of lane estimates (module docstring)."""

    def __init__(
        self,
        wait_for_accel: bool,
        max_pending: int = MAX_PENDING_STAMPS,
        max_lanes: int = MAX_LANES,
    ) -> None:
        self.wait_for_accel = wait_for_accel
        self.max_pending = max_pending
        self.max_lanes = max_lanes
        self._pending: OrderedDict[int, PendingInputs] = OrderedDict()
        self._lanes: list[LaneT] = []  # in order of arrival

    def __len__(self) -> int:
        """The number of incomplete stamps kept."""
        return len(self._pending)

    @property
    def lanes(self) -> tuple[LaneT, ...]:
        """The lane estimates kept, oldest arrival first."""
        return tuple(self._lanes)

    def clear(self) -> None:
        self._pending.clear()
        self._lanes.clear()

    # -- lanes ------------------------------------------------------------------

    def add_lane(self, lane: LaneT) -> None:
        """Keep ``lane`` (replacing one of the same stamp); the oldest arrival beyond
        ``max_lanes`` is forgotten."""
        self._lanes = [x for x in self._lanes if x.stamp_ns != lane.stamp_ns] + [lane]
        del self._lanes[: -self.max_lanes]

    def lane_for(self, stamp_ns: int) -> LaneT | None:
        """The newest lane estimate stamped at or before ``stamp_ns``."""
        usable = [x for x in self._lanes if x.stamp_ns <= stamp_ns]
        return max(usable, key=lambda x: x.stamp_ns) if usable else None

    def drop_lane(self, lane: LaneT) -> None:
        """Forget ``lane`` (one the lane reader cannot read: prepare's rule)."""
        self._lanes = [x for x in self._lanes if x is not lane]

    # -- stamped inputs -----------------------------------------------------------

    def pending(self, stamp_ns: int) -> PendingInputs | None:
        """The incomplete slot of ``stamp_ns``, if one is kept."""
        return self._pending.get(stamp_ns)

    def add(self, topic: Topic, stamp_ns: int, msg: Any) -> Arrival:
        """``msg`` of ``topic`` (``odom``, ``longitudinal_plan`` or ``accel``) stamped
        ``stamp_ns`` has arrived."""
        arrival = Arrival()
        slot = self._pending.get(stamp_ns)
        if slot is None:
            slot = self._pending[stamp_ns] = PendingInputs()
            while len(self._pending) > self.max_pending:
                oldest = next(iter(self._pending))
                why = f"more than {self.max_pending} incomplete stamps"
                arrival.dropped.append(self._drop(oldest, why))
        if topic is ODOM:
            slot.odom = msg
            slot.read_ahead = None
        elif topic is LONGITUDINAL_PLAN:
            slot.plan = msg
        elif topic is ACCEL:
            slot.accel = msg
        else:
            raise ValueError(f"{topic.name} is not a stamped input of a lock-step cycle")
        if not self._is_complete(slot):
            arrival.odom_waiting = topic is ODOM
            return arrival
        del self._pending[stamp_ns]
        for older in [s for s in self._pending if s < stamp_ns]:
            why = f"stale: stamp {stamp_text(stamp_ns)} completed first"
            arrival.dropped.append(self._drop(older, why))
        arrival.complete = slot
        return arrival

    def _is_complete(self, slot: PendingInputs) -> bool:
        if slot.odom is None or slot.plan is None:
            return False
        return not (self.wait_for_accel and slot.accel is None)

    def _drop(self, stamp_ns: int, why: str) -> DroppedStamp:
        slot = self._pending.pop(stamp_ns)
        missing = [t for t, m in ((ODOM, slot.odom), (LONGITUDINAL_PLAN, slot.plan)) if m is None]
        if self.wait_for_accel and slot.accel is None:
            missing.append(ACCEL)
        return DroppedStamp(stamp_ns, tuple(missing), why)
