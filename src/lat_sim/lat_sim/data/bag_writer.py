"""Writing a raw bag (design section 3) from a :class:`~lat_sim.data.bag_types.RawDrive`.

:func:`write_raw_bag` checks the drive against the raw-bag contract
(:mod:`lat_sim.data.bag_checks`) first, so every bag it writes reads back, then writes it
with ``rosbags`` through the explicit ROS 2 Jazzy typestore: MCAP (optionally with
zstd-compressed chunks, rosbags' own storage-side compression) or SQLite 3. The output is
a function of the drive alone, byte for byte. rosbags writes MCAP chunks without their
CRC (0: "not computed"); :func:`write_chunk_crcs` fills each chunk's CRC-32 of its
uncompressed records in afterwards (the MCAP specification's ``uncompressed_crc``), so
that a reader detects a damaged chunk instead of decoding changed values. Every problem
leaves as
:class:`~lat_sim.errors.BagError` naming the bag, and the topic and bag time where that
applies.
"""

from __future__ import annotations

import io
import shutil
import struct
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
from lat_planner.stamps_and_frames import split_ns, yaw_quaternion
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream
from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    StoragePlugin,
    Writer,
    WriterError,
)

from lat_sim.data.bag_checks import (
    check_frame,
    check_increasing,
    check_lane,
    check_stamp_range,
    check_track,
)
from lat_sim.data.bag_types import (
    DEFAULT_TOPICS,
    LANE_MODEL_MSGTYPE,
    ODOMETRY_MSGTYPE,
    BagTopics,
    LaneModel,
    OdometryTrack,
    RawDrive,
    jazzy_typestore,
)
from lat_sim.errors import BagError
from lat_sim.output_files import cause

__all__ = ["STORAGES", "write_chunk_crcs", "write_raw_bag"]

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
# The rosbag2 metadata version that ROS 2 Jazzy writes.
_ROSBAG2_VERSION: Final = 9
# Message kinds in the write order: odometry before a lane model of the same stamp.
_ODOMETRY, _LANE = 0, 1


def write_raw_bag(
    path: str | Path,
    drive_or_parts: RawDrive | tuple[OdometryTrack, Sequence[LaneModel]],
    topics: BagTopics = DEFAULT_TOPICS,
    storage: str = "mcap",
    compress: bool = False,
) -> Path:
    """Write a raw bag (a new rosbag2 directory) and return its path.

    Odometry rows become ``nav_msgs/Odometry`` on ``topics.odometry`` (pose in the frame,
    ``twist.linear.x`` = speed, ``twist.angular.z`` = yaw rate), lane models become
    ``nav_msgs/Path`` on ``topics.lane_model`` (``header.stamp`` = estimate time, each pose's
    quaternion = heading). The bag timestamp of each message is its ``stamp_ns``. The drive
    must satisfy what :func:`~lat_sim.data.bag_reader.read_raw_bag` checks, so every bag
    written here reads back.

    Args:
        path: bag directory to create; must not exist.
        drive_or_parts: a RawDrive, or a pair (OdometryTrack, sequence of LaneModel).
        topics: topic and frame names.
        storage: ``"mcap"`` or ``"sqlite3"``.
        compress: MCAP only: zstd-compressed chunks (rosbags' storage compression, about
            4x smaller; any MCAP reader decodes them).

    Raises:
        BagError: bad storage name, compression asked of SQLite 3, path exists, the drive
            breaks the contract, or writing failed (the partial directory is removed).
    """
    path = Path(path)
    label = f"cannot write bag {path}"
    odometry, lanes = _split_parts(drive_or_parts, label)
    plugin = STORAGES.get(storage)
    if plugin is None:
        raise BagError(f"{label}: storage {storage!r} is not one of {', '.join(STORAGES)}")
    if compress and plugin != StoragePlugin.MCAP:
        raise BagError(f"{label}: compression is for MCAP bags, not {storage}")
    try:
        exists = path.exists()
    except OSError as err:  # e.g. a name longer than the file system takes
        raise BagError(f"{label}: {err.strerror or err}") from err
    if exists:
        raise BagError(f"{label}: it exists already, not overwriting")
    _check_drive(label, topics, odometry, lanes)

    try:
        writer = Writer(path, version=_ROSBAG2_VERSION, storage_plugin=plugin)
    except WriterError as err:  # e.g. the path appeared since the check above
        raise BagError(f"{label}: {err}") from err
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    store = jazzy_typestore()
    try:
        with writer:
            connections = (
                writer.add_connection(topics.odometry, ODOMETRY_MSGTYPE, typestore=store),
                writer.add_connection(topics.lane_model, LANE_MODEL_MSGTYPE, typestore=store),
            )
            for stamp, kind, index in _write_order(odometry, lanes):
                if kind == _ODOMETRY:
                    msg = _odometry_message(odometry, index, topics.child_frame)
                    msgtype = ODOMETRY_MSGTYPE
                else:
                    msg, msgtype = _lane_message(lanes[index]), LANE_MODEL_MSGTYPE
                data = store.serialize_cdr(msg, msgtype, little_endian=True)
                writer.write(connections[kind], stamp, data)
        for file in sorted(path.glob("*.mcap")):
            write_chunk_crcs(file)
    except Exception as err:  # rosbags, serialiser or file system: all end the same way
        # The path did not exist before, so whatever is there now was made by this call.
        shutil.rmtree(path, ignore_errors=True)
        raise BagError(f"{label}: {cause(err)}") from err
    except BaseException:  # Ctrl-C or an exit: no partial bag is left behind either
        shutil.rmtree(path, ignore_errors=True)
        raise
    return path


_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length of the record's body
# A chunk's body: message start and end time, uncompressed size (u64 each), then the CRC.
_CHUNK_CRC_AT = 24


def write_chunk_crcs(file: Path) -> int:
    """Fill in the CRC-32 of every chunk of an MCAP file whose CRC is 0 (rosbags' writer
    leaves it so), in place; the rest of the file is unchanged byte for byte. Returns
    how many chunks got one."""
    data = bytearray(file.read_bytes())
    if not data.startswith(_MAGIC):
        raise BagError(f"{file} is not an MCAP file")
    at, filled = len(_MAGIC), 0
    while at + _RECORD_HEAD.size <= len(data):
        opcode, length = _RECORD_HEAD.unpack_from(data, at)
        body = at + _RECORD_HEAD.size
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(bytes(data[body : body + length]))))
            if chunk.uncompressed_crc == 0:
                records, _ = get_chunk_data_stream(chunk)
                crc = zlib.crc32(records.read(chunk.uncompressed_size))
                struct.pack_into("<I", data, body + _CHUNK_CRC_AT, crc)
                filled += 1
        if opcode == Opcode.FOOTER:
            break
        at = body + length
    file.write_bytes(data)
    return filled


def _split_parts(
    drive_or_parts: RawDrive | tuple[OdometryTrack, Sequence[LaneModel]], label: str
) -> tuple[OdometryTrack, list[LaneModel]]:
    if isinstance(drive_or_parts, RawDrive):
        return drive_or_parts.odometry, list(drive_or_parts.lanes)
    try:
        odometry, lanes = drive_or_parts
        lanes = list(lanes)
    except (TypeError, ValueError):
        odometry, lanes = None, []
    if not isinstance(odometry, OdometryTrack) or not all(isinstance(x, LaneModel) for x in lanes):
        raise BagError(f"{label}: expected a RawDrive or (OdometryTrack, [LaneModel, ...])")
    return odometry, lanes


def _check_drive(
    label: str, topics: BagTopics, odometry: OdometryTrack, lanes: list[LaneModel]
) -> None:
    """Raise BagError unless the drive is one that read_raw_bag would accept."""
    if len(odometry) == 0 or not lanes:
        raise BagError(
            f"{label}: a raw bag needs at least one odometry row and one lane model, got "
            f"{len(odometry)} and {len(lanes)}"
        )
    odo_stamps = odometry.stamp_ns
    lane_stamps = np.array([lane.stamp_ns for lane in lanes], dtype=np.int64)
    check_stamp_range(label, topics.odometry, odo_stamps)
    check_stamp_range(label, topics.lane_model, lane_stamps)
    check_frame(label, topics.odometry, odo_stamps[0], odometry.frame_id, topics.frame)
    check_track(label, topics.odometry, odometry, odo_stamps)
    for lane in lanes:
        check_frame(label, topics.lane_model, lane.stamp_ns, lane.frame_id, topics.frame)
        check_lane(label, topics.lane_model, lane, lane.stamp_ns)
    check_increasing(label, topics.lane_model, lane_stamps, lane_stamps)


def _write_order(odometry: OdometryTrack, lanes: list[LaneModel]) -> list[tuple[int, int, int]]:
    """``(stamp ns, kind, index)`` of every message in bag-time order, odometry first on ties."""
    return sorted(
        [(int(s), _ODOMETRY, i) for i, s in enumerate(odometry.stamp_ns)]
        + [(lane.stamp_ns, _LANE, j) for j, lane in enumerate(lanes)]
    )


def _header(stamp_ns: int, frame_id: str) -> Any:
    types = jazzy_typestore().types
    sec, nanosec = split_ns(stamp_ns)
    return types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def _pose(x_m: float, y_m: float, yaw_rad: float) -> Any:
    types = jazzy_typestore().types
    qx, qy, qz, qw = yaw_quaternion(yaw_rad)
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(x_m), y=float(y_m), z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
    )


def _odometry_message(track: OdometryTrack, i: int, child_frame: str) -> Any:
    types = jazzy_typestore().types
    vector3 = types["geometry_msgs/msg/Vector3"]
    return types[ODOMETRY_MSGTYPE](
        header=_header(track.stamp_ns[i], track.frame_id),
        child_frame_id=child_frame,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=_pose(track.x_m[i], track.y_m[i], track.yaw_rad[i]),
            covariance=np.zeros(36),
        ),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](
                linear=vector3(x=float(track.speed_mps[i]), y=0.0, z=0.0),
                angular=vector3(x=0.0, y=0.0, z=float(track.yaw_rate_radps[i])),
            ),
            covariance=np.zeros(36),
        ),
    )


def _lane_message(lane: LaneModel) -> Any:
    types = jazzy_typestore().types
    pose_stamped = types["geometry_msgs/msg/PoseStamped"]
    poses = [
        pose_stamped(header=_header(lane.stamp_ns, lane.frame_id), pose=_pose(x, y, heading))
        for (x, y), heading in zip(lane.points_xy.tolist(), lane.headings_rad.tolist(), strict=True)
    ]
    return types[LANE_MODEL_MSGTYPE](header=_header(lane.stamp_ns, lane.frame_id), poses=poses)
