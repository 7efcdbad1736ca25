"""Tests of lat_sim.data.bag_types: what the value types accept, copy and refuse."""

from __future__ import annotations

import numpy as np
import pytest
from lat_sim.data.bag_types import (
    DEFAULT_TOPICS,
    BagTopics,
    LaneModel,
    OdometryTrack,
    PackedLaneModels,
    lane_stamps_ns,
)
from lat_sim.errors import BagError, SimError


def test_bag_error_is_a_sim_error_and_a_value_error() -> None:
    assert issubclass(BagError, SimError)
    assert issubclass(BagError, ValueError)


def test_track_copies_its_arrays_read_only() -> None:
    x = np.array([0.0, 1.0, 2.0])
    track = OdometryTrack([1, 2, 3], x, np.zeros(3), np.zeros(3), np.ones(3), np.zeros(3))
    x[0] = 99.0
    assert track.x_m[0] == 0.0
    assert track.stamp_ns.dtype == np.int64
    assert len(track) == 3
    with pytest.raises(ValueError, match="read-only"):
        track.speed_mps[0] = 5.0


def test_track_rejects_ragged_arrays() -> None:
    with pytest.raises(BagError, match=r"x_m must have shape \(3,\), got \(2,\)"):
        OdometryTrack(np.arange(3), np.zeros(2), np.zeros(3), np.zeros(3), np.ones(3), np.zeros(3))


def test_track_rejects_float_stamps() -> None:
    with pytest.raises(BagError, match="stamp_ns must be a 1-D array of integer nanoseconds"):
        OdometryTrack(np.zeros(2), *np.zeros((5, 2)))


def test_track_rejects_2d_stamps() -> None:
    with pytest.raises(BagError, match=r"integer nanoseconds, got int64 with shape \(2, 1\)"):
        OdometryTrack(np.zeros((2, 1), dtype=np.int64), *np.zeros((5, 2)))


@pytest.mark.parametrize("stamp", [1.5, True, "7"])
def test_lane_rejects_a_stamp_that_is_not_integer_ns(stamp: object) -> None:
    with pytest.raises(BagError, match="stamp_ns must be integer nanoseconds"):
        LaneModel(stamp, np.zeros((2, 2)), np.zeros(2))  # type: ignore[arg-type]  # a wrong type on purpose


def test_lane_takes_numpy_integer_stamp_as_int() -> None:
    lane = LaneModel(np.int64(5), [[0.0, 0.0], [1.0, 0.0]], [0.0, 0.0])
    assert type(lane.stamp_ns) is int and lane.stamp_ns == 5
    assert lane.points_xy.shape == (2, 2) and not lane.points_xy.flags.writeable


def test_lane_rejects_points_that_are_not_xy_pairs() -> None:
    with pytest.raises(BagError, match=r"points_xy must have shape \(P, 2\), got \(4, 3\)"):
        LaneModel(1, np.zeros((4, 3)), np.zeros(4))


def test_lane_needs_one_heading_per_point() -> None:
    with pytest.raises(BagError, match=r"headings_rad must have shape \(4,\), got \(3,\)"):
        LaneModel(1, np.zeros((4, 2)), np.zeros(3))


def test_default_topics_are_those_of_the_design() -> None:
    assert (DEFAULT_TOPICS.odometry, DEFAULT_TOPICS.lane_model) == ("/vehicle/odom", "/lane_model")
    assert DEFAULT_TOPICS.frame == "odom"


@pytest.mark.parametrize("name", ["vehicle/odom", "/", ""])
def test_topics_must_be_absolute_names(name: str) -> None:
    with pytest.raises(BagError, match=f"topic odometry={name!r} must be an absolute name"):
        BagTopics(odometry=name)


def test_topics_must_differ() -> None:
    with pytest.raises(BagError, match="odometry and lane_model must differ, both are '/x'"):
        BagTopics(odometry="/x", lane_model="/x")


def test_frame_must_be_set() -> None:
    with pytest.raises(BagError, match="frame must not be empty"):
        BagTopics(frame="")


def _packed() -> tuple[list[LaneModel], PackedLaneModels]:
    rng = np.random.default_rng(4)
    lanes = [
        LaneModel(10 * (i + 1), rng.normal(size=(count, 2)), rng.normal(size=count), "map")
        for i, count in enumerate((2, 5, 3))
    ]
    points = np.concatenate([np.column_stack([x.points_xy, x.headings_rad]) for x in lanes])
    offsets = np.array([0, 2, 7, 10])
    return lanes, PackedLaneModels(np.array([10, 20, 30]), offsets, points, "map")


def test_packed_lane_models_index_as_a_list_of_lane_models_does() -> None:
    lanes, packed = _packed()
    assert len(packed) == 3
    np.testing.assert_array_equal(lane_stamps_ns(packed), [10, 20, 30])
    np.testing.assert_array_equal(lane_stamps_ns(lanes), [10, 20, 30])
    for i in (0, 1, 2, -1, -3):
        got, want = packed[i], lanes[i]
        assert (got.stamp_ns, got.frame_id) == (want.stamp_ns, want.frame_id)
        np.testing.assert_array_equal(got.points_xy, want.points_xy)
        np.testing.assert_array_equal(got.headings_rad, want.headings_rad)
    assert [x.stamp_ns for x in packed[1:]] == [20, 30]
    assert [x.stamp_ns for x in packed] == [10, 20, 30]
    with pytest.raises(IndexError):
        packed[3]


def test_packed_lane_models_refuse_offsets_that_do_not_fit() -> None:
    with pytest.raises(BagError, match=r"3 stamps need 4 offsets"):
        PackedLaneModels(np.array([10, 20, 30]), np.array([0, 2, 7]), np.zeros((7, 3)))
    with pytest.raises(BagError, match=r"\(offsets\[-1\], 3\) points"):
        PackedLaneModels(np.array([10, 20, 30]), np.array([0, 2, 7, 10]), np.zeros((9, 3)))
