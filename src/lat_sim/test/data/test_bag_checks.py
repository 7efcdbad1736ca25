"""Tests of lat_sim.data.bag_checks: each contract check names the bag, topic and bag time."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from lat_sim.data.bag_checks import (
    MAX_STAMP_NS,
    at,
    check_finite,
    check_frame,
    check_increasing,
    check_lane,
    check_stamp_range,
    check_track,
)
from lat_sim.data.bag_types import LaneModel, OdometryTrack
from lat_sim.errors import BagError

LABEL = "bag /tmp/x"
TOPIC = "/vehicle/odom"


def test_at_gives_bag_time_in_ms() -> None:
    assert at(12_300_400_000) == "t=12.300 s"


def test_frame_check_names_both_frames() -> None:
    check_frame(LABEL, TOPIC, 0, "odom", "odom")
    with pytest.raises(
        BagError, match=r"^bag /tmp/x: topic /vehicle/odom at t=2\.000 s: frame_id 'map', "
    ):
        check_frame(LABEL, TOPIC, 2_000_000_000, "map", "odom")


def test_finite_check_names_the_first_bad_field() -> None:
    with pytest.raises(BagError, match=r"at t=0\.500 s: b is inf$"):
        check_finite(LABEL, TOPIC, 500_000_000, {"a": 1.0, "b": math.inf, "c": math.nan})


def test_increasing_check_says_duplicate_with_both_stamps() -> None:
    stamps = np.array([1_000_000_000, 1_100_000_000, 1_100_000_000], dtype=np.int64)
    bag_ns = np.array([1, 2, 3], dtype=np.int64) * 1_000_000_000
    with pytest.raises(
        BagError,
        match=re.escape(
            "at t=3.000 s: header stamp 1.100000000 s duplicates the previous one (1.100000000 s)"
        ),
    ):
        check_increasing(LABEL, TOPIC, stamps, bag_ns)


def test_increasing_check_says_earlier() -> None:
    stamps = np.array([2_000_000_000, 1_999_999_999], dtype=np.int64)
    with pytest.raises(BagError, match=r"header stamp 1\.999999999 s is earlier than"):
        check_increasing(LABEL, TOPIC, stamps, stamps)


def test_stamp_range_check_shows_a_negative_stamp_exactly() -> None:
    stamps = np.array([0, -500_000_000], dtype=np.int64)
    with pytest.raises(
        BagError, match=re.escape("topic /vehicle/odom: stamp -0.500000000 s (row 1) is outside")
    ):
        check_stamp_range(LABEL, TOPIC, stamps)


def test_stamp_range_check_takes_the_largest_header_stamp() -> None:
    check_stamp_range(LABEL, TOPIC, np.array([0, MAX_STAMP_NS], dtype=np.int64))
    with pytest.raises(BagError, match=r"stamp 2147483647\.000000001 s \(row 0\)"):
        check_stamp_range(LABEL, TOPIC, np.array([MAX_STAMP_NS + 1], dtype=np.int64))


def test_track_check_names_a_nan_field_at_its_bag_time() -> None:
    yaw_rate = np.array([0.0, math.nan, 0.0])
    track = OdometryTrack([1, 2, 3], np.zeros(3), np.zeros(3), np.zeros(3), np.ones(3), yaw_rate)
    bag_ns = np.array([0, 7_000_000_000, 8_000_000_000], dtype=np.int64)
    with pytest.raises(BagError, match=r"at t=7\.000 s: yaw_rate_radps is nan"):
        check_track(LABEL, TOPIC, track, bag_ns)


def test_track_check_lets_a_standstill_through() -> None:
    speed = np.array([1.0, 0.0, -0.5])  # stopped, then rolling back: recorded data
    track = OdometryTrack([1, 2, 3], *np.zeros((3, 3)), speed, np.zeros(3))
    check_track(LABEL, TOPIC, track, track.stamp_ns)


def test_lane_check_names_the_bad_point() -> None:
    points = np.array([[0.0, 0.0], [1.0, math.inf], [2.0, 0.0]])
    lane = LaneModel(5, points, np.zeros(3))
    with pytest.raises(
        BagError, match=r"topic /lane_model at t=4\.000 s: point 1 is \(1\.0, inf\)"
    ):
        check_lane(LABEL, "/lane_model", lane, 4_000_000_000)


def test_lane_check_names_the_bad_heading() -> None:
    lane = LaneModel(5, np.zeros((2, 2)), np.array([0.0, math.nan]))
    with pytest.raises(BagError, match=r"heading of point 1 is nan"):
        check_lane(LABEL, "/lane_model", lane, 0)
