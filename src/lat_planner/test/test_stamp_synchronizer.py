"""The lock-step synchronizer's rules without DDS: completion, re-planning a stamp,
eviction of incomplete stamps, the lane ring and the read-ahead moment."""

from __future__ import annotations

from typing import NamedTuple

import pytest
from lat_planner.stamp_synchronizer import StampSynchronizer
from lat_planner.topic_table import ACCEL, LANE_MODEL, LONGITUDINAL_PLAN, ODOM


class Lane(NamedTuple):
    stamp_ns: int
    label: str = ""


def test_a_stamp_completes_once_odom_and_plan_have_arrived_in_either_order() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    first = sync.add(LONGITUDINAL_PLAN, 100, "plan")
    assert first.complete is None and not first.odom_waiting and len(sync) == 1
    done = sync.add(ODOM, 100, "odom")
    assert done.complete is not None
    assert (done.complete.odom, done.complete.plan, done.complete.accel) == ("odom", "plan", None)
    assert len(sync) == 0
    # the odom first: the moment to read the lane ahead
    waiting = sync.add(ODOM, 200, "odom2")
    assert waiting.odom_waiting and waiting.complete is None
    slot = sync.pending(200)
    assert slot is not None and slot.odom == "odom2"


def test_wait_for_accel_holds_the_stamp_until_accel_comes() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=True)
    sync.add(ODOM, 5, "o")
    assert sync.add(LONGITUDINAL_PLAN, 5, "p").complete is None
    done = sync.add(ACCEL, 5, "a")
    assert done.complete is not None and done.complete.accel == "a"
    # without waiting, an accel that came first is used
    free: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    free.add(ACCEL, 5, "a")
    free.add(ODOM, 5, "o")
    slot = free.add(LONGITUDINAL_PLAN, 5, "p").complete
    assert slot is not None and slot.accel == "a"


def test_a_stamp_planned_before_plans_again_when_a_new_set_arrives() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    for _ in range(2):
        sync.add(ODOM, 7, "o")
        assert sync.add(LONGITUDINAL_PLAN, 7, "p").complete is not None


def test_a_new_odom_forgets_what_was_read_ahead_of_the_old() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    sync.add(ODOM, 1, "o")
    slot = sync.pending(1)
    assert slot is not None
    slot.read_ahead = "foot"
    sync.add(ODOM, 1, "o again")
    assert slot.read_ahead is None and slot.odom == "o again"


def test_beyond_max_pending_the_first_to_arrive_is_dropped_with_what_it_lacked() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=True, max_pending=3)
    for stamp in (30, 10, 20):  # arrival order is not stamp order
        assert sync.add(ODOM, stamp, "o").dropped == []
    arrival = sync.add(LONGITUDINAL_PLAN, 40, "p")
    assert [(d.stamp_ns, d.missing) for d in arrival.dropped] == [
        (30, (LONGITUDINAL_PLAN, ACCEL))
    ]
    assert "more than 3 incomplete stamps" in arrival.dropped[0].why
    assert len(sync) == 3


def test_a_completed_stamp_drops_every_incomplete_older_one_but_keeps_newer() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    sync.add(ODOM, 10, "o")
    sync.add(LONGITUDINAL_PLAN, 20, "p")
    sync.add(ODOM, 40, "o")
    sync.add(ODOM, 30, "o")
    arrival = sync.add(LONGITUDINAL_PLAN, 30, "p")
    assert arrival.complete is not None
    assert sorted((d.stamp_ns, d.missing) for d in arrival.dropped) == [
        (10, (LONGITUDINAL_PLAN,)),
        (20, (ODOM,)),
    ]
    assert all("stale" in d.why for d in arrival.dropped)
    assert sync.pending(40) is not None and len(sync) == 1


def test_the_lane_is_the_newest_at_or_before_the_stamp_from_the_last_arrivals() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False, max_lanes=3)
    for stamp in (100, 200, 300):
        sync.add_lane(Lane(stamp))
    assert sync.lane_for(250) == Lane(200)
    assert sync.lane_for(99) is None
    # a replay starting earlier in time: its lanes are not shadowed by the old ones
    sync.add_lane(Lane(50))
    assert [x.stamp_ns for x in sync.lanes] == [200, 300, 50]
    assert sync.lane_for(60) == Lane(50)
    # the same stamp again replaces the old estimate (the newest arrival)
    sync.add_lane(Lane(200, "again"))
    assert sync.lane_for(250) == Lane(200, "again")
    assert len(sync.lanes) == 3


def test_a_dropped_lane_leaves_the_one_before_it() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    sync.add_lane(Lane(1))
    bad = Lane(2)
    sync.add_lane(bad)
    sync.drop_lane(bad)
    assert sync.lane_for(5) == Lane(1)
    sync.clear()
    assert sync.lane_for(5) is None and len(sync) == 0


def test_a_lane_is_not_a_stamped_input() -> None:
    sync: StampSynchronizer[Lane] = StampSynchronizer(wait_for_accel=False)
    with pytest.raises(ValueError, match="lane_model"):
        sync.add(LANE_MODEL, 1, "lane")
