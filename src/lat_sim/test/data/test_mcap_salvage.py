"""Tests of lat_sim.data.mcap_salvage: complete records of whole, cut and corrupt MCAP files."""

from __future__ import annotations

from pathlib import Path

import pytest
from lat_sim.data.mcap_salvage import salvage_mcap
from lat_sim.errors import BagError
from mcap.reader import make_reader

from ..bag_samples import LANE, ODOM, ODOM_TYPE, PATH_TYPE, good_messages, stamp, write_messages

ROWS = 4000  # enough odometry for several 1 MiB chunks uncompressed, 3 chunks with zstd


class Sink:
    """Collects what the scan hands on."""

    def __init__(self) -> None:
        self.msgtypes: dict[str, str] = {}
        self.messages: list[tuple[str, int]] = []

    def add_topic(self, topic: str, msgtype: str) -> None:
        self.msgtypes[topic] = msgtype

    def add(self, topic: str, bag_ns: int, data: bytes) -> None:
        assert data
        self.messages.append((topic, bag_ns))


def chunks(file: Path) -> list[tuple[int, int]]:
    """``(start byte, length)`` of each chunk record of an intact file."""
    with file.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [(chunk.chunk_start_offset, chunk.chunk_length) for chunk in summary.chunk_indexes]


def chunk_starts(file: Path) -> list[int]:
    return [start for start, _ in chunks(file)]


def odometry_times(sink: Sink) -> list[int]:
    return [bag_ns for topic, bag_ns in sink.messages if topic == ODOM]


@pytest.mark.parametrize("zstd", [False, True])
def test_whole_file_is_read_to_its_end(tmp_path: Path, zstd: bool) -> None:
    bag = write_messages(tmp_path / "bag", good_messages(odom_rows=ROWS), zstd=zstd)
    sink = Sink()
    found = salvage_mcap(bag / "bag.mcap", sink, "bag x")
    assert found.reason is None
    assert found.count == ROWS + 3 == len(sink.messages)
    assert found.last_ns == stamp(ROWS - 1)
    assert sink.msgtypes == {ODOM: ODOM_TYPE, LANE: PATH_TYPE}
    assert odometry_times(sink) == [stamp(k) for k in range(ROWS)]


def test_cut_plain_chunk_keeps_its_complete_messages(tmp_path: Path) -> None:
    bag = write_messages(tmp_path / "bag", good_messages(odom_rows=ROWS))
    file = bag / "bag.mcap"
    starts = chunk_starts(file)
    assert len(starts) >= 2
    cut = starts[1] + (starts[2] - starts[1]) // 2 if len(starts) > 2 else starts[1] + 5000
    file.write_bytes(file.read_bytes()[:cut])
    sink = Sink()
    found = salvage_mcap(file, sink, "bag x")
    assert found.reason == f"chunk at byte {starts[1]} is cut"
    times = odometry_times(sink)
    # Every message of the first chunk and some of the cut one, in order, none made up.
    assert len(times) > 0 and times == [stamp(k) for k in range(len(times))]
    assert found.last_ns == times[-1]


def test_cut_zstd_chunk_is_skipped_whole(tmp_path: Path) -> None:
    bag = write_messages(tmp_path / "bag", good_messages(odom_rows=ROWS), zstd=True)
    file = bag / "bag.mcap"
    starts = chunk_starts(file)
    file.write_bytes(file.read_bytes()[: starts[1] + 100])
    sink = Sink()
    found = salvage_mcap(file, sink, "bag x")
    assert found.reason == f"zstd chunk at byte {starts[1]} is cut"
    first_chunk = odometry_times(sink)
    assert 0 < len(first_chunk) < ROWS
    assert first_chunk == [stamp(k) for k in range(len(first_chunk))]


def test_corrupt_zstd_chunk_stops_the_scan_and_says_why(tmp_path: Path) -> None:
    bag = write_messages(tmp_path / "bag", good_messages(odom_rows=ROWS), zstd=True)
    file = bag / "bag.mcap"
    start, length = chunks(file)[1]
    data = bytearray(file.read_bytes())
    middle = start + length // 2  # inside the compressed data of the second chunk
    data[middle : middle + 64] = bytes(64)
    file.write_bytes(bytes(data))
    sink = Sink()
    found = salvage_mcap(file, sink, "bag x")
    assert found.reason is not None
    assert found.reason.startswith(f"zstd chunk at byte {start}: ")
    # The first chunk's messages are kept, in order; none of the corrupt one's.
    times = odometry_times(sink)
    assert found.count == len(sink.messages) and 0 < len(times) < ROWS
    assert times == [stamp(k) for k in range(len(times))]


def test_file_cut_in_its_magic_is_bag_error(tmp_path: Path) -> None:
    (tmp_path / "short.mcap").write_bytes(b"\x89MCAP")
    with pytest.raises(BagError, match=r"^bag x: short.mcap is not an MCAP file \(too short\)$"):
        salvage_mcap(tmp_path / "short.mcap", Sink(), "bag x")


def test_other_file_is_bag_error(tmp_path: Path) -> None:
    (tmp_path / "notes.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match=r"^bag x: notes.mcap is not an MCAP file \(bad magic\)$"):
        salvage_mcap(tmp_path / "notes.mcap", Sink(), "bag x")


def test_unreadable_file_is_bag_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=r"^bag x: cannot read gone.mcap: "):
        salvage_mcap(tmp_path / "gone.mcap", Sink(), "bag x")


def test_header_only_file_has_no_messages(tmp_path: Path) -> None:
    bag = write_messages(tmp_path / "bag", good_messages())
    file = bag / "bag.mcap"
    first = chunk_starts(file)[0]
    file.write_bytes(file.read_bytes()[:first])
    found = salvage_mcap(file, Sink(), "bag x")
    assert found.reason == f"record header at byte {first} is cut"
    assert (found.count, found.last_ns) == (0, None)
