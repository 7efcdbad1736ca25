"""Reading a raw bag (design section 3) into a checked :class:`~lat_sim.data.bag_types.RawDrive`.

:func:`read_raw_bag` takes the message records of the two topics
(:mod:`lat_sim.data.bag_records`), decodes them with the explicit ROS 2 Jazzy typestore
and checks them against the raw-bag contract (:mod:`lat_sim.data.bag_checks`). Every
problem leaves as :class:`~lat_sim.errors.BagError`, whose message names the bag, the
topic and the bag time of the message (``t=12.300 s``) where that applies.
"""

from __future__ import annotations

import math
from array import array
from pathlib import Path
from typing import Any

import numpy as np
from lat_planner.stamps_and_frames import join_ns, quaternion_yaw
from numpy.typing import NDArray

from lat_sim.data.bag_checks import (
    check_finite,
    check_frame,
    check_increasing,
    contract_error,
)
from lat_sim.data.bag_records import TopicRecords, read_into
from lat_sim.data.bag_types import (
    DEFAULT_TOPICS,
    LANE_MODEL_MSGTYPE,
    ODOMETRY_MSGTYPE,
    BagTopics,
    OdometryTrack,
    PackedLaneModels,
    RawDrive,
    jazzy_typestore,
)
from lat_sim.errors import BagError

__all__ = ["read_raw_bag"]

# A pose quaternion further than this from unit norm is not an orientation (e.g. all zeros).
_QUATERNION_NORM_TOL = 1e-3


def read_raw_bag(path: str | Path, topics: BagTopics = DEFAULT_TOPICS) -> RawDrive:
    """Read and check a raw bag (a rosbag2 directory, or one ``.mcap`` / ``.db3`` file).

    Checks, each failing with a BagError that names the bag, the topic and the bag time of
    the offending message (``t=12.300 s``): both topics present with messages and of the
    right type; every used odometry field finite (position, orientation, speed, yaw
    rate); unit pose quaternions; ``header.frame_id == topics.frame`` (and the lane
    poses' own frames, where set); header stamps strictly increasing per topic. A speed
    of 0 (or below) is a standstill, not a fault: it is kept, and ``prepare`` splits
    sections there. A lane model's content is kept as recorded, however few its points
    and whatever their values (a non-finite orientation reads as a NaN heading):
    ``prepare`` drops the estimates it cannot read and counts them.

    A file cut short (MCAP without its footer) is read up to its last complete message and
    ``RawDrive.warnings`` says where it stops; if nothing in it is readable, BagError.

    Args:
        path: bag directory or storage file.
        topics: topic and frame names.

    Returns:
        The drive, with ``source`` = path.
    """
    path = Path(path)
    label = f"bag {path}"
    odometry = _OdometryDecoder(label, topics)
    lanes = _LaneDecoder(label, topics)
    records = TopicRecords(
        (topics.odometry, topics.lane_model), {topics.odometry: odometry, topics.lane_model: lanes}
    )
    odometry.types = lanes.types = records.msgtypes
    read_into(path, records)
    _check_topic(label, records, topics.odometry, ODOMETRY_MSGTYPE)
    _check_topic(label, records, topics.lane_model, LANE_MODEL_MSGTYPE)
    return RawDrive(
        odometry.track(), lanes.lanes(), list(records.warnings), path, records.truncated
    )


def _check_topic(label: str, records: TopicRecords, topic: str, msgtype: str) -> None:
    """BagError unless the bag has topic, of msgtype only, with messages."""
    note = " (the bag is truncated)" if records.truncated else ""
    if topic not in records.msgtypes:
        present = ", ".join(sorted(records.msgtypes)) or "none"
        raise BagError(f"{label}: topic {topic} not found{note}; topics in the bag: {present}")
    found = records.msgtypes[topic]
    if found != {msgtype}:
        raise BagError(
            f"{label}: topic {topic} has type {', '.join(sorted(found))}, expected {msgtype}"
        )
    if not records.counts[topic]:
        raise BagError(f"{label}: topic {topic} has no messages{note}")


class _Decoder:
    """Decodes one topic's messages as they are read (the bytes are not kept): the
    memory a drive takes is what its values take, not its messages' serialised size.

    A topic recorded with another type (or with two) is not decoded at all: the type
    check after reading (:func:`_check_topic`) reports it.
    """

    msgtype = ""

    def __init__(self, label: str, topics: BagTopics, topic: str) -> None:
        self.label, self.topics, self.topic = label, topics, topic
        self.bag_ns = array("q")
        self.stamps = array("q")
        self.types: dict[str, set[str]] = {}  # the records' msgtypes, as read so far

    def __call__(self, bag_ns: int, data: bytes) -> None:
        if self.types.get(self.topic) != {self.msgtype}:
            return
        msg = _decode(self.label, self.topic, bag_ns, data, self.msgtype)
        check_frame(self.label, self.topic, bag_ns, msg.header.frame_id, self.topics.frame)
        self.take(bag_ns, msg)
        self.bag_ns.append(bag_ns)
        self.stamps.append(join_ns(msg.header.stamp.sec, msg.header.stamp.nanosec))

    def take(self, bag_ns: int, msg: Any) -> None:
        raise NotImplementedError

    def order(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.intp]]:
        """Bag times and header stamps in bag-time order (split files may overlap), the
        order, and the check that the stamps increase in it."""
        bag_ns = np.frombuffer(self.bag_ns, dtype=np.int64)
        order = np.argsort(bag_ns, kind="stable")
        stamps = np.frombuffer(self.stamps, dtype=np.int64)[order]
        check_increasing(self.label, self.topic, stamps, bag_ns[order])
        return bag_ns[order], stamps, order


class _OdometryDecoder(_Decoder):
    msgtype = ODOMETRY_MSGTYPE

    def __init__(self, label: str, topics: BagTopics) -> None:
        super().__init__(label, topics, topics.odometry)
        self.rows = array("d")  # x, y, yaw, speed, yaw rate of each message

    def take(self, bag_ns: int, msg: Any) -> None:
        pose, twist = msg.pose.pose, msg.twist.twist
        values = {
            "pose.pose.position.x": pose.position.x,
            "pose.pose.position.y": pose.position.y,
            "twist.twist.linear.x": twist.linear.x,
            "twist.twist.angular.z": twist.angular.z,
        }
        check_finite(self.label, self.topic, bag_ns, values)
        yaw = _yaw(self.label, self.topic, bag_ns, "pose.pose.orientation", pose.orientation)
        self.rows.extend((pose.position.x, pose.position.y, yaw, twist.linear.x, twist.angular.z))

    def track(self) -> OdometryTrack:
        # Every value was checked finite above. Speed is not held to > 0: a recorder logs 0
        # while the car stands, and prepare splits sections there.
        _, stamps, order = self.order()
        rows = np.frombuffer(self.rows, dtype=np.float64).reshape(-1, 5)[order]
        x, y, yaw, speed, yaw_rate = rows.T
        return OdometryTrack(stamps, x, y, yaw, speed, yaw_rate, frame_id=self.topics.frame)


class _LaneDecoder(_Decoder):
    msgtype = LANE_MODEL_MSGTYPE

    def __init__(self, label: str, topics: BagTopics) -> None:
        super().__init__(label, topics, topics.lane_model)
        self.counts = array("q")
        self.points = array("d")  # x, y, heading of every point

    def take(self, bag_ns: int, msg: Any) -> None:
        # A lane estimate's content (how many points, their values) is the camera's: one
        # that cannot be read is kept as it is and dropped by prepare, which counts it, so
        # that one broken estimate does not cost the drive. Its frames are the bag's.
        topic, label, frame = self.topic, self.label, self.topics.frame
        for j, stamped in enumerate(msg.poses):
            # Poses of a Path may leave their own frame empty; if set, it must agree.
            if stamped.header.frame_id not in ("", frame):
                raise contract_error(
                    label,
                    topic,
                    bag_ns,
                    f"poses[{j}] frame_id {stamped.header.frame_id!r}, expected {frame!r}",
                )
            position, q = stamped.pose.position, stamped.pose.orientation
            finite = all(math.isfinite(getattr(q, k)) for k in "xyzw")
            name = f"poses[{j}].pose.orientation"
            heading = _yaw(label, topic, bag_ns, name, q) if finite else math.nan
            self.points.extend((position.x, position.y, heading))
        self.counts.append(len(msg.poses))

    def lanes(self) -> PackedLaneModels:
        _, stamps, order = self.order()
        counts = np.frombuffer(self.counts, dtype=np.int64)
        starts = np.concatenate(([0], np.cumsum(counts)))
        points = np.frombuffer(self.points, dtype=np.float64).reshape(-1, 3)
        if not np.array_equal(order, np.arange(order.size)):  # files out of order: regroup
            points = np.concatenate([points[starts[i] : starts[i + 1]] for i in order])
            counts = counts[order]
        offsets = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
        return PackedLaneModels(stamps, offsets, points, frame_id=self.topics.frame)


def _decode(label: str, topic: str, bag_ns: int, data: bytes, msgtype: str) -> Any:
    try:
        return jazzy_typestore().deserialize_cdr(data, msgtype)
    except Exception as err:  # the CDR decoder raises what the bytes provoke
        raise contract_error(label, topic, bag_ns, f"cannot decode {msgtype}: {err}") from err


def _yaw(label: str, topic: str, bag_ns: int, name: str, q: Any) -> float:
    """Yaw of the pose quaternion q (ZYX convention), rad in [-pi, pi], once q is a unit one."""
    check_finite(label, topic, bag_ns, {f"{name}.{k}": getattr(q, k) for k in "xyzw"})
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > _QUATERNION_NORM_TOL:
        raise contract_error(
            label, topic, bag_ns, f"{name} has norm {norm:.6g}, not a unit quaternion"
        )
    return quaternion_yaw(q.x, q.y, q.z, q.w)
