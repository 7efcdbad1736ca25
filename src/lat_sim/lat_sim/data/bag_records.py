"""Serialised message records of a raw bag's topics (design section 3), still undecoded.

:func:`read_topic_records` finds the storage of a bag (a rosbag2 directory, or one
``.mcap`` or ``.db3`` file), reads it with ``rosbags`` and keeps, per wanted topic, the
``(bag time ns, CDR bytes)`` of each message, plus the message type of every topic in the
bag; or hands each message, as it is read, to a sink of that topic (the reader decodes
there, so that the raw bytes of a long bag are never all held at once).
An MCAP file that rosbags cannot open (a recorder that died leaves no footer, often
no ``metadata.yaml``) is read by :func:`~lat_sim.data.mcap_salvage.salvage_mcap` up to its
last complete message, and the records carry a warning that says where it stops.
Decoding and checking the messages is :mod:`lat_sim.data.bag_reader`'s part.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from pathlib import Path

from rosbags.rosbag2 import Reader

from lat_sim.data.bag_checks import at
from lat_sim.data.mcap_salvage import salvage_mcap
from lat_sim.errors import BagError

__all__ = ["MessageSink", "TopicRecords", "read_into", "read_topic_records"]

#: Takes one message of a topic as it is read: (bag time ns, CDR bytes).
MessageSink = Callable[[int, bytes], None]


class TopicRecords:
    """Messages of the wanted topics and the message types of every topic, as read so far.

    Attributes:
        wanted: the topics whose messages are kept.
        msgtypes: every topic seen -> the message types it was recorded with.
        messages: wanted topic -> ``(bag time ns, CDR bytes)`` of each message (none kept
            for a topic with a sink).
        counts: wanted topic -> messages read.
        warnings: what reading had to give up on, one line each.
        truncated: whether some storage file ended before its end.
    """

    def __init__(
        self, wanted: Sequence[str], sinks: Mapping[str, MessageSink] | None = None
    ) -> None:
        self.wanted = set(wanted)
        self.sinks = dict(sinks or {})
        self.msgtypes: dict[str, set[str]] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in wanted}
        self.counts: dict[str, int] = dict.fromkeys(wanted, 0)
        self.warnings: list[str] = []
        self.truncated = False

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Note that the bag has ``topic`` with ``msgtype``."""
        self.msgtypes.setdefault(topic, set()).add(msgtype)

    def add(self, topic: str, bag_ns: int, data: bytes) -> None:
        """Keep a message if its topic is wanted, or give it to the topic's sink."""
        if topic not in self.wanted:
            return
        self.counts[topic] += 1
        sink = self.sinks.get(topic)
        if sink is None:
            self.messages[topic].append((bag_ns, bytes(data)))
        else:
            sink(bag_ns, data)

    def sort(self) -> None:
        """Order each topic's kept messages by bag time (split files may overlap)."""
        for records in self.messages.values():
            records.sort(key=lambda record: record[0])


def read_topic_records(path: Path, wanted: Sequence[str]) -> TopicRecords:
    """Read the messages of the ``wanted`` topics of the bag at ``path``, in bag-time order.

    Raises:
        BagError: nothing at ``path``, not a bag, unreadable storage, or a cut MCAP file
            without a single complete message.
    """
    return read_into(path, TopicRecords(wanted))


def read_into(path: Path, records: TopicRecords) -> TopicRecords:
    """Read the bag at ``path`` into ``records`` (see :func:`read_topic_records`).

    A topic with a sink in ``records`` is not kept: its messages go to the sink as they
    are read, in the storage's order (bag-time order within a file; the sink sorts if it
    must). ``records.msgtypes`` holds the types of every topic of a file before its first
    message reaches a sink. A BagError of a sink ends the read and goes to the caller.
    """
    label = f"bag {path}"
    if not path.exists():
        raise BagError(f"{label} does not exist")
    if path.is_dir():
        _read_directory(path, records, label)
    elif path.suffix == ".mcap":
        _read_mcap_file(path, records, label)
    elif path.suffix == ".db3":
        err = _read_with_rosbags(path, records, label)
        if err is not None:
            raise BagError(f"{label} could not be read: {err}") from err
    else:
        raise BagError(f"{label} is not a rosbag2 bag (a bag directory, .mcap or .db3 file)")
    records.sort()
    return records


def _read_directory(path: Path, records: TopicRecords, label: str) -> None:
    mcaps = sorted(path.glob("*.mcap"), key=_natural_key)
    if not (path / "metadata.yaml").is_file():
        if not mcaps:
            raise BagError(f"{label} is not a rosbag2 bag: no metadata.yaml and no .mcap file")
        # What a recorder that died leaves: the storage files, but no metadata.yaml.
        records.warnings.append(f"{label} has no metadata.yaml; read its MCAP files directly")
        for file in mcaps:
            _read_mcap_file(file, records, label)
        return
    err = _read_with_rosbags(path, records, label)
    if err is None:
        return
    if not mcaps:
        raise BagError(f"{label} could not be read: {err}") from err
    # rosbags opens every file or none; read the MCAP files one by one instead.
    before = len(records.warnings)
    for file in mcaps:
        _read_mcap_file(file, records, label)
    if len(records.warnings) == before:  # no file says what was wrong: say it here
        records.warnings.append(
            f"{label}: could not be opened as a whole ({err}); read its MCAP files one by one"
        )


def _natural_key(path: Path) -> list[int | str]:
    # bag_0.mcap, bag_1.mcap, ..., bag_10.mcap: the order rosbag2 splits files in.
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def _read_with_rosbags(target: Path, records: TopicRecords, label: str) -> Exception | None:
    """Read target with rosbags into records; return the error if it cannot even be opened.

    An error while iterating keeps the messages read before it and adds a warning.
    """
    try:
        reader = Reader(target)
        reader.open()
    except Exception as err:  # rosbags raises several kinds; the caller names the bag
        return err
    last_ns: int | None = None
    try:
        connections = reader.connections
        for conn in connections:
            records.add_topic(conn.topic, conn.msgtype)
        wanted = [conn for conn in connections if conn.topic in records.wanted]
        if wanted:  # an empty filter would mean "all connections"
            for conn, bag_ns, data in reader.messages(wanted):
                records.add(conn.topic, bag_ns, data)
                last_ns = bag_ns
    except BagError:  # a sink's: a message it cannot take, not a storage that stopped
        raise
    except Exception as err:
        where = "before the first message" if last_ns is None else f"after {at(last_ns)}"
        if "checksum mismatch" in str(err):  # rosbags' ReaderError of a chunk's CRC
            files = sorted(target.glob("*.mcap")) if target.is_dir() else [target]
            damaged = f"{label}: {files[0].name}" if len(files) == 1 else label  # the file
            raise BagError(
                f"{damaged} is damaged: a chunk's CRC does not match its data (the chunk "
                f"{where}); nothing of it is used"
            ) from err
        records.truncated = True
        records.warnings.append(f"{label}: reading {target.name} stopped {where}: {err}")
    finally:
        with suppress(Exception):
            reader.close()
    return None


def _read_mcap_file(file: Path, records: TopicRecords, label: str) -> None:
    """Read one MCAP file: through rosbags if it is whole, else by salvaging what is left."""
    err = _read_with_rosbags(file, records, label)
    if err is None:
        return
    found = salvage_mcap(file, records, label)
    if found.reason is None:
        # Intact records but rosbags refused it (e.g. an odd summary): nothing is missing.
        records.warnings.append(f"{label}: {file.name} read by record scan ({err})")
        return
    records.truncated = True
    if found.last_ns is None:
        raise BagError(
            f"{label}: {file.name} is truncated or corrupt ({found.reason}) and holds no "
            "complete message"
        )
    records.warnings.append(
        f"{label}: {file.name} is truncated or corrupt ({found.reason}); read its "
        f"{found.count} complete messages, up to {at(found.last_ns)}"
    )
