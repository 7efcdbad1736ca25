"""Tests of lat_sim.data.bag_reader: round trips and every contract violation of a raw bag."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import BagTopics, LaneModel, OdometryTrack
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.errors import BagError
from rosbags.rosbag2 import StoragePlugin, Writer

from ..bag_samples import (
    LANE,
    ODOM,
    ODOM_TYPE,
    PATH_TYPE,
    TYPESTORE,
    T,
    at,
    good_messages,
    make_drive,
    odom_msg,
    path_msg,
    replace,
    stamp,
    write_messages,
)

# --- round trips ---


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_is_bit_exact(tmp_path: Path, storage: str) -> None:
    drive = make_drive()
    bag = write_raw_bag(tmp_path / "bag", drive, storage=storage)
    got = read_raw_bag(bag)
    assert got.warnings == []
    assert got.source == bag
    assert got.odometry.frame_id == "odom"
    for name in ("stamp_ns", "x_m", "y_m", "speed_mps", "yaw_rate_radps"):
        np.testing.assert_array_equal(getattr(got.odometry, name), getattr(drive.odometry, name))
    assert got.odometry.stamp_ns.dtype == np.int64
    # Yaw passes through a quaternion: equal to rounding (measured <= 4.5e-16 rad).
    np.testing.assert_allclose(got.odometry.yaw_rad, drive.odometry.yaw_rad, rtol=0, atol=1e-15)
    assert [lane.stamp_ns for lane in got.lanes] == [lane.stamp_ns for lane in drive.lanes]
    for lane, want in zip(got.lanes, drive.lanes, strict=True):
        np.testing.assert_array_equal(lane.points_xy, want.points_xy)
        np.testing.assert_allclose(lane.headings_rad, want.headings_rad, rtol=0, atol=1e-15)


def test_zstd_bag_reads_like_the_plain_one(tmp_path: Path) -> None:
    drive = make_drive()
    plain = read_raw_bag(write_raw_bag(tmp_path / "plain", drive))
    packed = read_raw_bag(write_raw_bag(tmp_path / "packed", drive, compress=True))
    assert packed.warnings == []
    np.testing.assert_array_equal(packed.odometry.yaw_rad, plain.odometry.yaw_rad)
    np.testing.assert_array_equal(packed.lanes[-1].points_xy, plain.lanes[-1].points_xy)


def test_yaw_beyond_pi_reads_back_wrapped(tmp_path: Path) -> None:
    drive = make_drive(rows=10)
    track = drive.odometry
    turned = OdometryTrack(
        track.stamp_ns, track.x_m, track.y_m, track.yaw_rad + 2 * math.pi, track.speed_mps,
        track.yaw_rate_radps,
    )  # fmt: skip
    got = read_raw_bag(write_raw_bag(tmp_path / "bag", (turned, drive.lanes)))
    np.testing.assert_allclose(got.odometry.yaw_rad, track.yaw_rad, rtol=0, atol=1e-14)


def test_custom_topic_and_frame_names_round_trip(tmp_path: Path) -> None:
    topics = BagTopics(odometry="/odom", lane_model="/perception/lane", frame="map")
    drive = make_drive(rows=10)
    track = drive.odometry
    moved = OdometryTrack(
        track.stamp_ns, track.x_m, track.y_m, track.yaw_rad, track.speed_mps,
        track.yaw_rate_radps, frame_id="map",
    )  # fmt: skip
    lanes = [LaneModel(x.stamp_ns, x.points_xy, x.headings_rad, "map") for x in drive.lanes]
    got = read_raw_bag(write_raw_bag(tmp_path / "bag", (moved, lanes), topics), topics)
    assert got.odometry.frame_id == "map"
    assert len(got.lanes) == len(lanes)
    with pytest.raises(BagError, match="topic /vehicle/odom not found"):
        read_raw_bag(tmp_path / "bag")


# --- topics and types ---


def test_missing_lane_topic_is_bag_error(tmp_path: Path) -> None:
    messages = [m for m in good_messages() if m[0] == ODOM]
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(
        BagError,
        match=f"bag {re.escape(str(bag))}: topic /lane_model not found; topics in the bag: "
        "/vehicle/odom$",
    ):
        read_raw_bag(bag)


def test_string_on_lane_topic_is_bag_error(tmp_path: Path) -> None:
    messages = [m for m in good_messages() if m[0] == ODOM]
    text = T["std_msgs/msg/String"](data="lane")
    bag = write_messages(
        tmp_path / "bag", [*messages, (LANE, "std_msgs/msg/String", stamp(1), text)]
    )
    with pytest.raises(
        BagError, match="topic /lane_model has type std_msgs/msg/String, expected nav_msgs/msg/Path"
    ):
        read_raw_bag(bag)


def test_topic_without_messages_is_bag_error(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        odom = writer.add_connection(ODOM, ODOM_TYPE, typestore=TYPESTORE)
        writer.add_connection(LANE, PATH_TYPE, typestore=TYPESTORE)
        writer.write(odom, stamp(0), TYPESTORE.serialize_cdr(odom_msg(stamp(0)), ODOM_TYPE))
    with pytest.raises(BagError, match=r"topic /lane_model has no messages$"):
        read_raw_bag(bag)


def test_undecodable_message_is_bag_error(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        odom = writer.add_connection(ODOM, ODOM_TYPE, typestore=TYPESTORE)
        lane = writer.add_connection(LANE, PATH_TYPE, typestore=TYPESTORE)
        writer.write(odom, stamp(0), b"\x00\x01\x00\x00garbage")
        writer.write(lane, stamp(0), TYPESTORE.serialize_cdr(path_msg(stamp(0)), PATH_TYPE))
    with pytest.raises(BagError, match=f"/vehicle/odom {at(1.0)}: cannot decode {ODOM_TYPE}"):
        read_raw_bag(bag)


# --- field values ---


def test_nan_odometry_position_is_bag_error(tmp_path: Path) -> None:
    bag_ns = stamp(3)
    messages = replace(good_messages(), ODOM, bag_ns, odom_msg(bag_ns, x=math.nan))
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(BagError, match=f"/vehicle/odom {at(1.3)}: pose.pose.position.x is nan"):
        read_raw_bag(bag)


def test_infinite_speed_is_bag_error(tmp_path: Path) -> None:
    bag_ns = stamp(2)
    messages = replace(good_messages(), ODOM, bag_ns, odom_msg(bag_ns, speed=math.inf))
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(BagError, match=f"/vehicle/odom {at(1.2)}: twist.twist.linear.x is inf"):
        read_raw_bag(bag)


def test_nan_quaternion_is_bag_error(tmp_path: Path) -> None:
    bag_ns = stamp(1)
    msg = odom_msg(bag_ns, q=(0.0, 0.0, math.nan, 1.0))
    bag = write_messages(tmp_path / "bag", replace(good_messages(), ODOM, bag_ns, msg))
    with pytest.raises(BagError, match=f"/vehicle/odom {at(1.1)}: pose.pose.orientation.z is nan"):
        read_raw_bag(bag)


def test_zero_quaternion_is_bag_error(tmp_path: Path) -> None:
    bag_ns = stamp(4)
    msg = odom_msg(bag_ns, q=(0.0, 0.0, 0.0, 0.0))
    bag = write_messages(tmp_path / "bag", replace(good_messages(), ODOM, bag_ns, msg))
    with pytest.raises(BagError, match=f"{at(1.4)}: pose.pose.orientation has norm 0, not a unit"):
        read_raw_bag(bag)


@pytest.mark.parametrize("speed", [0.0, -3.0])
def test_standstill_and_reversing_speeds_are_read_not_rejected(
    tmp_path: Path, speed: float
) -> None:
    """A recorder logs 0 while the car stands (and < 0 reversing): the drive is read as it
    is, and prepare splits sections there (test_prepare_standstill)."""
    bag_ns = stamp(5)
    messages = replace(good_messages(), ODOM, bag_ns, odom_msg(bag_ns, speed=speed))
    bag = write_messages(tmp_path / "bag", messages)
    assert read_raw_bag(bag).odometry.speed_mps[5] == speed


def test_a_lane_model_with_a_nan_point_is_kept_as_recorded(tmp_path: Path) -> None:
    """Its content is the camera's: prepare drops it and counts it (test_prepare_lanes)."""
    bag_ns = stamp(2) + 1
    msg = path_msg(bag_ns, [0.0, math.nan, 20.0])
    bag = write_messages(tmp_path / "bag", replace(good_messages(), LANE, bag_ns, msg))
    lanes = read_raw_bag(bag).lanes
    kept = [lane for lane in lanes if lane.stamp_ns == bag_ns]
    assert len(kept) == 1 and len(lanes) == 3
    assert np.isnan(kept[0].points_xy[1, 0]) and np.isfinite(kept[0].points_xy[[0, 2]]).all()


def test_a_nan_lane_orientation_reads_as_a_nan_heading(tmp_path: Path) -> None:
    bag_ns = stamp(2) + 1
    msg = path_msg(bag_ns)
    msg.poses[1].pose.orientation.w = math.nan
    bag = write_messages(tmp_path / "bag", replace(good_messages(), LANE, bag_ns, msg))
    (kept,) = [lane for lane in read_raw_bag(bag).lanes if lane.stamp_ns == bag_ns]
    assert np.isnan(kept.headings_rad[1]) and np.isfinite(kept.headings_rad[[0, 2]]).all()


@pytest.mark.parametrize("points", [[], [5.0]])
def test_a_lane_model_with_fewer_than_two_points_is_kept(tmp_path: Path, points: list) -> None:
    bag_ns = stamp(4) + 1
    msg = path_msg(bag_ns, points)
    bag = write_messages(tmp_path / "bag", replace(good_messages(), LANE, bag_ns, msg))
    (kept,) = [lane for lane in read_raw_bag(bag).lanes if lane.stamp_ns == bag_ns]
    assert kept.points_xy.shape == (len(points), 2)


def test_wrong_lane_frame_is_bag_error(tmp_path: Path) -> None:
    bag_ns = stamp(0) + 1
    messages = replace(good_messages(), LANE, bag_ns, path_msg(bag_ns, frame="base_link"))
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(
        BagError, match=f"/lane_model {at(1.0)}: frame_id 'base_link', expected 'odom'"
    ):
        read_raw_bag(bag)


def test_lane_pose_in_another_frame_is_bag_error(tmp_path: Path) -> None:
    bag_ns = stamp(2) + 1
    msg = path_msg(bag_ns)
    msg.poses[2].header.frame_id = "map"
    bag = write_messages(tmp_path / "bag", replace(good_messages(), LANE, bag_ns, msg))
    with pytest.raises(
        BagError, match=f"/lane_model {at(1.2)}: poses\\[2\\] frame_id 'map', expected 'odom'"
    ):
        read_raw_bag(bag)


def test_lane_poses_may_leave_their_frame_empty(tmp_path: Path) -> None:
    bag_ns = stamp(2) + 1
    msg = path_msg(bag_ns)
    for stamped in msg.poses:
        stamped.header.frame_id = ""
    bag = write_messages(tmp_path / "bag", replace(good_messages(), LANE, bag_ns, msg))
    assert len(read_raw_bag(bag).lanes) == 3


# --- stamps ---


def test_duplicated_odometry_stamp_is_bag_error(tmp_path: Path) -> None:
    # Bag times keep increasing; the header stamp of message 3 repeats that of message 2.
    messages = replace(good_messages(), ODOM, stamp(3), odom_msg(stamp(2)))
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(
        BagError, match=f"/vehicle/odom {at(1.3)}: header stamp 1.200000000 s duplicates"
    ):
        read_raw_bag(bag)


def test_decreasing_odometry_stamp_is_bag_error(tmp_path: Path) -> None:
    messages = replace(good_messages(), ODOM, stamp(4), odom_msg(stamp(1)))
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(
        BagError, match=f"/vehicle/odom {at(1.4)}: header stamp 1.100000000 s is earlier than"
    ):
        read_raw_bag(bag)


def test_duplicated_lane_stamp_is_bag_error(tmp_path: Path) -> None:
    messages = replace(good_messages(), LANE, stamp(4) + 1, path_msg(stamp(2) + 1))
    bag = write_messages(tmp_path / "bag", messages)
    with pytest.raises(
        BagError, match=f"/lane_model {at(1.4)}: header stamp 1.200000001 s duplicates"
    ):
        read_raw_bag(bag)


def test_header_stamp_is_read_not_bag_time(tmp_path: Path) -> None:
    # A recorder stamps bag time on receipt; the drive's times are the header stamps.
    messages = [(t, ty, b + 5_000_000, m) for t, ty, b, m in good_messages()]
    got = read_raw_bag(write_messages(tmp_path / "bag", messages))
    assert got.odometry.stamp_ns.tolist() == [stamp(k) for k in range(6)]
    assert [lane.stamp_ns for lane in got.lanes] == [stamp(k) + 1 for k in (0, 2, 4)]
