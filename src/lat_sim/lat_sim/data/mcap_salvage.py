"""Salvage of a truncated MCAP file (design section 3: raw bags a recorder left cut short).

rosbags needs an MCAP file's footer and summary to open it; a recorder that died leaves
neither. The ``mcap`` library's ``StreamReader`` reads records in file order and needs no
footer, so every complete record before the cut is still readable, including the complete
messages of an uncompressed chunk that was cut. A compressed chunk that was cut (or whose
data does not decompress) is skipped. :func:`salvage_mcap` scans one file and hands each
channel and message to a :class:`RecordSink`; the caller decides what to keep and what to
warn about. Only :class:`~lat_sim.errors.BagError` leaves this module.
"""

from __future__ import annotations

import struct
from contextlib import suppress
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Protocol

from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, McapRecord, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from lat_sim.errors import BagError

__all__ = ["RecordSink", "Salvage", "salvage_mcap"]

# What the mcap library raises on data that ends early or is malformed: its own errors, a
# short read of a fixed-size field (struct.error) and a cut or bad name (UnicodeDecodeError).
_MCAP_READ_ERRORS = (McapError, struct.error, UnicodeDecodeError)
_MCAP_MAGIC_SIZE = 8
# A record starts with a 1-byte opcode and an 8-byte length.
_RECORD_HEADER_SIZE = 9


class RecordSink(Protocol):
    """Where the scan puts what it finds."""

    def add_topic(self, topic: str, msgtype: str) -> None:
        """A channel: topic and its schema name (the ROS message type, "" if unknown)."""

    def add(self, topic: str, bag_ns: int, data: bytes) -> None:
        """A complete message: topic, log time (bag time, ns) and serialised data."""


@dataclass(frozen=True)
class Salvage:
    """What a scan of an MCAP file found.

    Attributes:
        reason: why the scan stopped before the file's end, None if it reached the end.
        count: complete messages read (of every channel).
        last_ns: the latest log time among them, ns; None if there were none.
    """

    reason: str | None
    count: int
    last_ns: int | None


def salvage_mcap(file: Path, sink: RecordSink, label: str) -> Salvage:
    """Read every complete record of an MCAP file that may be cut short, in file order.

    Args:
        file: the ``.mcap`` file.
        sink: receives each channel and each complete message.
        label: what errors start with (e.g. ``bag <path>``).

    Raises:
        BagError: the file cannot be read, or is not MCAP at all (too short, bad magic).
    """
    scan = _McapScan(sink)
    try:
        with file.open("rb") as stream:
            if stream.seek(0, 2) < _MCAP_MAGIC_SIZE:
                raise BagError(f"{label}: {file.name} is not an MCAP file (too short)")
            stream.seek(0)
            try:
                reason = scan.top(stream)
            except InvalidMagic:
                raise BagError(f"{label}: {file.name} is not an MCAP file (bad magic)") from None
    except OSError as err:
        raise BagError(f"{label}: cannot read {file.name}: {err}") from err
    return Salvage(reason, scan.count, scan.last_ns)


class _CutError(Exception):
    """The scan met the end of the readable data before the end of the file's structure."""


class _McapScan:
    """Reads the complete records of an MCAP stream into a sink, keeping count."""

    def __init__(self, sink: RecordSink) -> None:
        self.sink = sink
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, str] = {}
        self.count = 0
        self.last_ns: int | None = None

    def top(self, stream: BinaryIO) -> str | None:
        """Scan the top-level records; return why the scan stopped early, None at the end."""
        start = _MCAP_MAGIC_SIZE  # where the record being read begins
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, DataEnd | Footer):
                    return None
                if isinstance(record, Chunk):
                    self._chunk(record, start)
                else:
                    self._record(record)
                start = stream.tell()
        except InvalidMagic:
            raise
        except _CutError as cut:
            return str(cut)
        except _MCAP_READ_ERRORS as err:
            return self._cut_record(stream, start, err)
        return "file ends before its footer"

    def _cut_record(self, stream: BinaryIO, start: int, err: Exception) -> str:
        """Say why the record at start could not be read; keep what a cut plain chunk holds."""
        size = stream.seek(0, 2)
        stream.seek(start)
        head = ReadDataStream(stream)
        try:
            opcode, length = head.read1(), head.read8()
        except _MCAP_READ_ERRORS:
            return f"record header at byte {start} is cut"
        if start + _RECORD_HEADER_SIZE + length <= size:
            return f"corrupt record at byte {start}: {str(err) or type(err).__name__}"
        if opcode != Opcode.CHUNK:
            return f"record at byte {start} is cut"
        try:
            chunk = Chunk.read(head)  # reads what is left of the chunk's data
        except _MCAP_READ_ERRORS:
            return f"chunk at byte {start} is cut in its header"
        if chunk.compression:
            return f"{chunk.compression} chunk at byte {start} is cut"
        # Read the chunk's records as a stream without magic: it stops at the first cut one.
        with suppress(*_MCAP_READ_ERRORS):
            for record in StreamReader(BytesIO(chunk.data), skip_magic=True).records:
                self._record(record)
        return f"chunk at byte {start} is cut"

    def _chunk(self, chunk: Chunk, start: int) -> None:
        try:
            records = breakup_chunk(chunk, validate_crc=True)  # decompresses, checks the CRC
        except Exception as err:  # the decompressor's own errors, whichever library
            where = f"{chunk.compression} chunk" if chunk.compression else "chunk"
            raise _CutError(f"{where} at byte {start}: {err}") from err
        for record in records:
            self._record(record)

    def _record(self, record: McapRecord) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record.name
        elif isinstance(record, Channel):
            self.channels[record.id] = record.topic
            self.sink.add_topic(record.topic, self.schemas.get(record.schema_id, ""))
        elif isinstance(record, Message):
            self.count += 1
            log_time = record.log_time
            self.last_ns = log_time if self.last_ns is None else max(self.last_ns, log_time)
            topic = self.channels.get(record.channel_id)
            if topic is not None:
                self.sink.add(topic, log_time, bytes(record.data))
