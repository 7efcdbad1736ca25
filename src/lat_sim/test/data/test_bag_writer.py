"""Tests of lat_sim.data.bag_writer: what a written bag holds, zstd chunks, refusals."""

from __future__ import annotations

import filecmp
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import LaneModel, OdometryTrack
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.errors import BagError
from mcap.reader import make_reader

from ..bag_samples import LANE, NS, ODOM, ODOM_TYPE, PATH_TYPE, at, make_drive, with_speed


def chunk_compressions(file: Path) -> list[str]:
    with file.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [chunk.compression for chunk in summary.chunk_indexes]


# read_ros2_messages still works but warns that its module is deprecated.
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_independent_mcap_reader_sees_the_same_messages(tmp_path: Path) -> None:
    from mcap_ros2.reader import read_ros2_messages

    drive = make_drive(rows=20)
    bag = write_raw_bag(tmp_path / "bag", drive)
    odom = list(read_ros2_messages(bag / "bag.mcap", topics=[ODOM]))
    lanes = list(read_ros2_messages(bag / "bag.mcap", topics=[LANE]))
    track = drive.odometry
    assert [m.log_time_ns for m in odom] == track.stamp_ns.tolist()
    assert [m.schema.name for m in odom[:1] + lanes[:1]] == [ODOM_TYPE, PATH_TYPE]
    for k, message in enumerate(odom):
        msg = message.ros_msg
        assert msg.header.frame_id == "odom"
        assert msg.child_frame_id == "base_link"
        assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == track.stamp_ns[k]
        assert msg.pose.pose.position.x == track.x_m[k]
        assert msg.pose.pose.position.y == track.y_m[k]
        assert msg.twist.twist.linear.x == track.speed_mps[k]
        assert msg.twist.twist.angular.z == track.yaw_rate_radps[k]
        q = msg.pose.pose.orientation
        assert (q.x, q.y) == (0.0, 0.0)
        assert math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z) == pytest.approx(
            track.yaw_rad[k], abs=1e-15
        )
    assert len(lanes) == len(drive.lanes)
    for message, lane in zip(lanes, drive.lanes, strict=True):
        msg = message.ros_msg
        assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == lane.stamp_ns
        xy = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        np.testing.assert_array_equal(np.array(xy), lane.points_xy)


def test_odometry_goes_before_a_lane_model_of_the_same_stamp(tmp_path: Path) -> None:
    drive = make_drive(rows=10)
    first = drive.lanes[0]
    lane = LaneModel(int(drive.odometry.stamp_ns[0]), first.points_xy, first.headings_rad)
    bag = write_raw_bag(tmp_path / "bag", (drive.odometry, [lane]))
    with (bag / "bag.mcap").open("rb") as stream:
        topics = [channel.topic for _, channel, _ in make_reader(stream).iter_messages()]
    assert topics[:2] == [ODOM, LANE]


def test_plain_bag_has_uncompressed_chunks(tmp_path: Path) -> None:
    bag = write_raw_bag(tmp_path / "bag", make_drive())
    assert chunk_compressions(bag / "bag.mcap") == [""]


def test_compressed_bag_has_zstd_chunks_and_is_smaller(tmp_path: Path) -> None:
    drive = make_drive(rows=2000)
    plain = write_raw_bag(tmp_path / "plain", drive)
    packed = write_raw_bag(tmp_path / "packed", drive, compress=True)
    assert set(chunk_compressions(packed / "packed.mcap")) == {"zstd"}
    assert (packed / "packed.mcap").stat().st_size < 0.5 * (plain / "plain.mcap").stat().st_size
    # Chunk compression lives in the MCAP file: rosbag2 metadata says no file compression.
    info = yaml.safe_load((packed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["compression_format"], info["compression_mode"]) == ("", "")


def test_compressed_bag_is_the_same_bytes_every_time(tmp_path: Path) -> None:
    drive = make_drive(rows=2000)
    first = write_raw_bag(tmp_path / "first" / "bag", drive, compress=True)
    second = write_raw_bag(tmp_path / "second" / "bag", drive, compress=True)
    for name in ("metadata.yaml", "bag.mcap"):
        assert filecmp.cmp(first / name, second / name, shallow=False), name


# --- refusals ---


def test_writer_refuses_existing_path(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=f"cannot write bag {tmp_path}: it exists already"):
        write_raw_bag(tmp_path, make_drive())


def test_writer_refuses_unknown_storage(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="storage 'hdf5' is not one of mcap, sqlite3"):
        write_raw_bag(tmp_path / "bag", make_drive(), storage="hdf5")


def test_writer_refuses_compression_of_sqlite3(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="compression is for MCAP bags, not sqlite3"):
        write_raw_bag(tmp_path / "bag", make_drive(), storage="sqlite3", compress=True)
    assert not (tmp_path / "bag").exists()


def test_writer_refuses_what_is_not_a_drive(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=r"expected a RawDrive or \(OdometryTrack, \[LaneModel"):
        write_raw_bag(tmp_path / "bag", ("odometry", []))  # type: ignore[arg-type]  # a wrong type on purpose


def test_writer_refuses_a_drive_the_reader_would_reject(tmp_path: Path) -> None:
    drive = make_drive(rows=10)
    bad = with_speed(drive.odometry, 3, math.nan)
    t_s = drive.odometry.stamp_ns[3] / NS
    with pytest.raises(BagError, match=f"/vehicle/odom {at(t_s)}: speed_mps is nan"):
        write_raw_bag(tmp_path / "bag", (bad, drive.lanes))
    assert not (tmp_path / "bag").exists()


def test_writer_writes_a_standstill_that_reads_back(tmp_path: Path) -> None:
    """A full stop is recorded data (prepare splits there), not a fault of the drive."""
    drive = make_drive(rows=10)
    stopped = with_speed(with_speed(drive.odometry, 4, 0.0), 5, 0.0)
    path = write_raw_bag(tmp_path / "bag", (stopped, drive.lanes))
    back = read_raw_bag(path)
    np.testing.assert_array_equal(back.odometry.speed_mps, stopped.speed_mps)


def test_writer_leaves_no_partial_bag_when_interrupted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C while the messages are written: the bag folder is removed, the interrupt goes on."""
    import lat_sim.data.bag_writer as bag_writer

    calls = []

    def interrupt_on_third(*args: object, **kwargs: object) -> bytes:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    store = bag_writer.jazzy_typestore()
    real = store.serialize_cdr
    monkeypatch.setattr(
        type(store), "serialize_cdr", lambda self, *a, **k: interrupt_on_third(*a, **k)
    )
    with pytest.raises(KeyboardInterrupt):
        write_raw_bag(tmp_path / "bag", make_drive(rows=10))
    assert len(calls) == 3
    assert not (tmp_path / "bag").exists()


def test_writer_refuses_a_stamp_a_header_cannot_hold(tmp_path: Path) -> None:
    drive = make_drive(rows=3)
    track = drive.odometry
    early = OdometryTrack(track.stamp_ns - track.stamp_ns[1], track.x_m, track.y_m,
                          track.yaw_rad, track.speed_mps, track.yaw_rate_radps)  # fmt: skip
    with pytest.raises(BagError, match=r"topic /vehicle/odom: stamp -0\.\d{9} s \(row 0\)"):
        write_raw_bag(tmp_path / "bag", (early, drive.lanes))


def test_writer_needs_lane_models(tmp_path: Path) -> None:
    with pytest.raises(
        BagError, match="at least one odometry row and one lane model, got 60 and 0"
    ):
        write_raw_bag(tmp_path / "bag", (make_drive().odometry, []))


def _chunk_data_span(file: Path) -> tuple[int, int]:
    """Where the (only) chunk's compressed records lie in an MCAP file: (start, end)."""
    import struct

    data = file.read_bytes()
    at = 8
    while True:
        opcode, length = struct.unpack_from("<BQ", data, at)
        if opcode == 0x06:
            body = at + 9
            name_length = struct.unpack_from("<I", data, body + 28)[0]
            start = body + 32 + name_length + 8
            return start, body + length
        at += 9 + length


@pytest.mark.parametrize("compress", [False, True])
def test_chunks_carry_crcs_and_a_flipped_bit_is_one_line(tmp_path: Path, compress: bool) -> None:
    """Before, chunk CRCs were 0: 3 of 5 single-bit flips in a chunk read silently."""
    from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    drive, _ = synthetic_drive(1, SyntheticDriveOptions(duration_s=8.0))
    bag = write_raw_bag(tmp_path / "bag", drive, compress=compress)
    (file,) = bag.glob("*.mcap")
    with file.open("rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)
    good = file.read_bytes()
    start, end = _chunk_data_span(file)
    for position in np.linspace(start, end - 1, 5).astype(int):
        damaged = bytearray(good)
        damaged[position] ^= 0x10
        file.write_bytes(bytes(damaged))
        with pytest.raises(BagError) as info:
            read_raw_bag(bag)
        message = str(info.value)
        assert "\n" not in message and str(bag) in message
        if not compress:
            said = f"bag {bag}: {file.name} is damaged: a chunk's CRC does not match its data"
            assert said in message
    file.write_bytes(good)
    assert len(read_raw_bag(bag).lanes) == len(drive.lanes)


def test_a_bag_without_chunk_crcs_still_reads(tmp_path: Path) -> None:
    import struct

    from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive

    drive, _ = synthetic_drive(1, SyntheticDriveOptions(duration_s=8.0))
    bag = write_raw_bag(tmp_path / "bag", drive, compress=True)
    (file,) = bag.glob("*.mcap")
    data = bytearray(file.read_bytes())
    start, _ = _chunk_data_span(file)
    name_length = len("zstd")
    crc_at = start - 8 - name_length - 4 - 4
    struct.pack_into("<I", data, crc_at, 0)  # as rosbags (and the old sample bags) write it
    file.write_bytes(bytes(data))
    assert len(read_raw_bag(bag).lanes) == len(drive.lanes)
