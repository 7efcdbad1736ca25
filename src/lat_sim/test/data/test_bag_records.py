"""Tests of lat_sim.data.bag_records: finding a bag's storage, and what a cut file still gives."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_records import TopicRecords, read_into, read_topic_records
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.errors import BagError

from ..bag_samples import (
    LANE,
    NS,
    ODOM,
    ODOM_TYPE,
    PATH_TYPE,
    T,
    good_messages,
    make_drive,
    path_msg,
    stamp,
    truncate,
    write_messages,
)

# --- not a bag ---


def test_missing_path_is_bag_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=re.escape(f"bag {tmp_path / 'nope'} does not exist")):
        read_topic_records(tmp_path / "nope", [ODOM])


def test_directory_without_bag_is_bag_error(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(
        BagError, match=r"is not a rosbag2 bag: no metadata\.yaml and no \.mcap file"
    ):
        read_topic_records(tmp_path, [ODOM])


def test_file_of_another_kind_is_bag_error(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match=r"notes.txt is not a rosbag2 bag \(a bag directory"):
        read_topic_records(tmp_path / "notes.txt", [ODOM])


def test_garbage_mcap_file_is_bag_error(tmp_path: Path) -> None:
    (tmp_path / "junk.mcap").write_bytes(b"this is not an mcap file at all")
    with pytest.raises(BagError, match=r"junk.mcap is not an MCAP file \(bad magic\)"):
        read_topic_records(tmp_path / "junk.mcap", [ODOM])


def test_broken_metadata_without_storage_file_is_bag_error(tmp_path: Path) -> None:
    (tmp_path / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    with pytest.raises(BagError, match=f"bag {re.escape(str(tmp_path))} could not be read: "):
        read_topic_records(tmp_path, [ODOM])


# --- what is kept ---


def test_records_keep_wanted_topics_and_every_type(tmp_path: Path) -> None:
    text = T["std_msgs/msg/String"](data="hello")
    bag = write_messages(tmp_path / "bag", [*good_messages(), ("/chatter", "std_msgs/msg/String",
                                                               stamp(1), text)])  # fmt: skip
    records = read_topic_records(bag, [ODOM])
    assert records.msgtypes == {
        ODOM: {ODOM_TYPE},
        LANE: {PATH_TYPE},
        "/chatter": {"std_msgs/msg/String"},
    }
    assert list(records.messages) == [ODOM]
    assert [bag_ns for bag_ns, _ in records.messages[ODOM]] == [stamp(k) for k in range(6)]
    assert not records.truncated and records.warnings == []


def test_a_topic_with_a_sink_goes_to_it_and_is_not_kept(tmp_path: Path) -> None:
    """The reader decodes in sinks so that a long bag's bytes are never all held."""
    bag = write_messages(tmp_path / "bag", good_messages())
    seen: list[int] = []
    records = read_into(bag, TopicRecords([ODOM, LANE], {LANE: lambda t, _: seen.append(t)}))
    assert records.messages[LANE] == [] and records.counts[LANE] == len(seen) > 0
    assert len(records.messages[ODOM]) == records.counts[ODOM] == 6
    plain = read_topic_records(bag, [LANE])
    assert seen == [bag_ns for bag_ns, _ in plain.messages[LANE]]


def test_an_error_of_a_sink_ends_the_read_and_is_not_a_truncation(tmp_path: Path) -> None:
    bag = write_messages(tmp_path / "bag", good_messages())

    def refuse(bag_ns: int, _: bytes) -> None:
        raise BagError(f"cannot take the message at {bag_ns}")

    with pytest.raises(BagError, match="cannot take the message at"):
        read_into(bag, TopicRecords([ODOM], {ODOM: refuse}))


def test_single_mcap_file_reads_like_its_directory(tmp_path: Path) -> None:
    bag = write_raw_bag(tmp_path / "bag", make_drive())
    whole, single = read_raw_bag(bag), read_raw_bag(bag / "bag.mcap")
    np.testing.assert_array_equal(single.odometry.x_m, whole.odometry.x_m)
    assert len(single.lanes) == len(whole.lanes)
    assert single.warnings == []


# --- truncated and corrupt files ---


def test_truncated_mcap_returns_readable_part_with_warning(tmp_path: Path) -> None:
    drive = make_drive()
    bag = write_raw_bag(tmp_path / "bag", drive)
    truncate(bag / "bag.mcap", 0.6)
    got = read_raw_bag(bag)
    rows = len(got.odometry)
    assert 0 < rows < len(drive.odometry)
    np.testing.assert_array_equal(got.odometry.stamp_ns, drive.odometry.stamp_ns[:rows])
    np.testing.assert_array_equal(got.odometry.x_m, drive.odometry.x_m[:rows])
    assert 0 < len(got.lanes) < len(drive.lanes)
    last_ns = max(got.odometry.stamp_ns[-1], got.lanes[-1].stamp_ns)
    assert len(got.warnings) == 1
    assert re.search(
        r"bag\.mcap is truncated or corrupt \(chunk at byte \d+ is cut\)", got.warnings[0]
    )
    assert got.warnings[0].endswith(f"up to t={last_ns / NS:.3f} s")


def test_truncated_zstd_mcap_keeps_its_whole_chunks(tmp_path: Path) -> None:
    # rosbags starts a new chunk every 1 MiB: 4000 odometry messages fill several.
    bag = write_messages(tmp_path / "bag", good_messages(odom_rows=4000), zstd=True)
    truncate(bag / "bag.mcap", 0.8)
    got = read_raw_bag(bag)
    assert 0 < len(got.odometry) < 4000
    np.testing.assert_array_equal(got.odometry.stamp_ns, stamp(np.arange(len(got.odometry))))
    assert len(got.warnings) == 1
    assert "zstd chunk at byte" in got.warnings[0]
    assert got.warnings[0].endswith(f"up to t={got.odometry.stamp_ns[-1] / NS:.3f} s")


def test_truncated_mcap_without_metadata_is_read(tmp_path: Path) -> None:
    # A recorder that died leaves the storage file cut and no metadata.yaml.
    bag = write_raw_bag(tmp_path / "bag", make_drive())
    truncate(bag / "bag.mcap", 0.6)
    (bag / "metadata.yaml").unlink()
    got = read_raw_bag(bag)
    assert len(got.odometry) > 0
    assert got.warnings[0] == f"bag {bag} has no metadata.yaml; read its MCAP files directly"
    assert "bag.mcap is truncated or corrupt" in got.warnings[1]


def test_truncated_mcap_with_nothing_readable_is_bag_error(tmp_path: Path) -> None:
    bag = write_raw_bag(tmp_path / "bag", make_drive())
    data = (bag / "bag.mcap").read_bytes()
    (bag / "bag.mcap").write_bytes(data[:40])
    with pytest.raises(BagError, match=r"bag.mcap is truncated or corrupt .* no complete message"):
        read_raw_bag(bag)


def test_truncated_mcap_before_first_lane_names_missing_topic(tmp_path: Path) -> None:
    messages = [m for m in good_messages(odom_rows=40) if m[0] == ODOM]
    messages.append((LANE, PATH_TYPE, stamp(39) + 1, path_msg(stamp(39) + 1)))
    bag = write_messages(tmp_path / "bag", messages)
    truncate(bag / "bag.mcap", 0.5)
    with pytest.raises(BagError, match=r"topic /lane_model .*\(the bag is truncated\)"):
        read_raw_bag(bag)


def test_truncated_sqlite3_is_bag_error(tmp_path: Path) -> None:
    bag = write_raw_bag(tmp_path / "bag", make_drive(), storage="sqlite3")
    truncate(bag / "bag.db3", 0.3)
    with pytest.raises(BagError, match=re.escape(str(bag))):
        read_raw_bag(bag)
