"""Raw-bag value types (design section 3): what a raw bag holds, as plain values.

A raw bag holds two topics, both in one fixed frame (``odom`` unless configured):

* odometry, ``nav_msgs/msg/Odometry``: pose of the vehicle in the frame,
  ``twist.linear.x`` = speed (m/s, > 0), ``twist.angular.z`` = yaw rate (rad/s);
* lane model, ``nav_msgs/msg/Path``: estimated lane centre, poses ordered along the lane,
  each pose's orientation = lane heading; ``header.stamp`` = time of the estimate.

This module holds the message type names, the one explicit ROS 2 Jazzy typestore they are
serialised with, and the values a bag turns into (:class:`OdometryTrack`,
:class:`LaneModel`, :class:`RawDrive`, :class:`BagTopics`). All stamps are integer
nanoseconds. It imports nothing of this package but its errors, so that the reader, the
writer and the drive builders can all use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, overload

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore

from lat_sim.errors import BagError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    "DEFAULT_TOPICS",
    "LANE_MODEL_MSGTYPE",
    "ODOMETRY_MSGTYPE",
    "TRACK_FLOAT_FIELDS",
    "BagTopics",
    "LaneModel",
    "OdometryTrack",
    "PackedLaneModels",
    "RawDrive",
    "jazzy_typestore",
    "lane_stamps_ns",
]

ODOMETRY_MSGTYPE = "nav_msgs/msg/Odometry"
LANE_MODEL_MSGTYPE = "nav_msgs/msg/Path"
#: The float fields of :class:`OdometryTrack`, one value per odometry message each.
TRACK_FLOAT_FIELDS = ("x_m", "y_m", "yaw_rad", "speed_mps", "yaw_rate_radps")


@cache
def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore every raw bag is written and read with (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _stamp_vector(name: str, value: Any) -> NDArray[np.int64]:
    array = np.asarray(value)
    if array.ndim != 1 or (array.size and array.dtype.kind not in "iu"):
        raise BagError(
            f"{name} must be a 1-D array of integer nanoseconds, got {array.dtype} "
            f"with shape {array.shape}"
        )
    array = np.array(array, dtype=np.int64)
    array.setflags(write=False)
    return array


def _float_array(name: str, value: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise BagError(f"{name} must have shape {shape}, got {array.shape}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class OdometryTrack:
    """Vehicle odometry, K rows in time order (one ``nav_msgs/Odometry`` message each).

    Arrays are copied on construction and read-only.

    Attributes:
        stamp_ns: header stamps, ns, int64 (K,).
        x_m: position x in ``frame_id``, m (K,).
        y_m: position y in ``frame_id``, m (K,).
        yaw_rad: heading of the vehicle, rad (K,); read from the pose quaternion, so in
            [-pi, pi] after a round trip through a bag.
        speed_mps: ``twist.linear.x``, m/s (K,).
        yaw_rate_radps: ``twist.angular.z``, rad/s (K,).
        frame_id: frame of the pose.
    """

    stamp_ns: NDArray[np.int64]
    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    yaw_rad: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    yaw_rate_radps: NDArray[np.float64]
    frame_id: str = "odom"

    def __post_init__(self) -> None:
        stamps = _stamp_vector("stamp_ns", self.stamp_ns)
        object.__setattr__(self, "stamp_ns", stamps)
        for name in TRACK_FLOAT_FIELDS:
            object.__setattr__(self, name, _float_array(name, getattr(self, name), stamps.shape))

    def __len__(self) -> int:
        """Number of rows K."""
        return int(self.stamp_ns.shape[0])


@dataclass(frozen=True, eq=False)
class LaneModel:
    """One lane estimate (one ``nav_msgs/Path`` message), P points ordered along the lane.

    Attributes:
        stamp_ns: header stamp = time of the estimate, ns.
        points_xy: lane centre points in ``frame_id``, m, float64 (P, 2), read-only copy.
        headings_rad: lane heading at each point (the pose quaternion's yaw), rad (P,).
        frame_id: frame of the points.
    """

    stamp_ns: int
    points_xy: NDArray[np.float64]
    headings_rad: NDArray[np.float64]
    frame_id: str = "odom"

    def __post_init__(self) -> None:
        if not isinstance(self.stamp_ns, int | np.integer) or isinstance(self.stamp_ns, bool):
            raise BagError(f"stamp_ns must be integer nanoseconds, got {self.stamp_ns!r}")
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        points = np.array(self.points_xy, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2:
            raise BagError(f"points_xy must have shape (P, 2), got {points.shape}")
        points.setflags(write=False)
        object.__setattr__(self, "points_xy", points)
        object.__setattr__(
            self, "headings_rad", _float_array("headings_rad", self.headings_rad, points.shape[:1])
        )


class PackedLaneModels(Sequence[LaneModel]):
    """Lane models in three arrays instead of one object each.

    A drive of an hour holds tens of thousands of lane estimates; as LaneModel objects
    (two arrays and a dataclass each) they cost several times their points. Indexing
    gives a LaneModel (a copy of that estimate's points); ``stamps_ns`` all stamps at once.

    Args:
        stamps_ns: header stamp of each estimate, ns (L,).
        offsets: estimate i's points are rows ``offsets[i]:offsets[i + 1]`` (L + 1,).
        points: ``[x, y, heading]`` of every point, m and rad (offsets[-1], 3).
        frame_id: frame of the points.
    """

    def __init__(
        self,
        stamps_ns: NDArray[np.int64],
        offsets: NDArray[np.int64],
        points: NDArray[np.float64],
        frame_id: str = "odom",
    ) -> None:
        self.stamps_ns = _stamp_vector("stamps_ns", stamps_ns)
        self._offsets = np.asarray(offsets, dtype=np.int64)
        self._points = np.asarray(points, dtype=np.float64)
        if self._offsets.shape != (self.stamps_ns.size + 1,) or self._points.shape != (
            int(self._offsets[-1]),
            3,
        ):
            raise BagError(
                f"packed lane models: {self.stamps_ns.size} stamps need {self.stamps_ns.size + 1} "
                f"offsets and (offsets[-1], 3) points, got {self._offsets.shape} and "
                f"{self._points.shape}"
            )
        self.frame_id = frame_id

    def __len__(self) -> int:
        return int(self.stamps_ns.size)

    @overload
    def __getitem__(self, index: int) -> LaneModel: ...
    @overload
    def __getitem__(self, index: slice) -> list[LaneModel]: ...

    def __getitem__(self, index: int | slice) -> LaneModel | list[LaneModel]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        i = range(len(self))[index]  # IndexError and negative indices as a list has them
        rows = self._points[self._offsets[i] : self._offsets[i + 1]]
        return LaneModel(int(self.stamps_ns[i]), rows[:, :2], rows[:, 2], frame_id=self.frame_id)


def lane_stamps_ns(lanes: Sequence[LaneModel]) -> NDArray[np.int64]:
    """The header stamps of lane models, ns (without building each one when packed)."""
    if isinstance(lanes, PackedLaneModels):
        return lanes.stamps_ns
    return np.array([lane.stamp_ns for lane in lanes], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class RawDrive:
    """Content of a raw bag: odometry, lane estimates in time order and reading warnings.

    Attributes:
        odometry: the vehicle's odometry track.
        lanes: lane models, strictly increasing ``stamp_ns`` (a list, or packed as the
            reader gives them).
        warnings: what the reader had to give up on (e.g. a truncated file), one line each.
        source: path of the bag read, None for a drive built in memory.
        truncated: the bag was read only in part (a file cut short: salvaged).
    """

    odometry: OdometryTrack
    lanes: Sequence[LaneModel] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    source: Path | None = None
    truncated: bool = False


@dataclass(frozen=True)
class BagTopics:
    """Topic and frame names of a raw bag.

    Attributes:
        odometry: topic of the ``nav_msgs/Odometry`` messages.
        lane_model: topic of the ``nav_msgs/Path`` lane estimates.
        frame: the frame every pose is in (``header.frame_id``).
        child_frame: ``child_frame_id`` written into odometry; not checked on reading.
    """

    odometry: str = "/vehicle/odom"
    lane_model: str = "/lane_model"
    frame: str = "odom"
    child_frame: str = "base_link"

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise BagError unless both topics are distinct absolute names and frame is set."""
        for name in ("odometry", "lane_model"):
            topic = getattr(self, name)
            if not topic.startswith("/") or len(topic) < 2:
                raise BagError(f"topic {name}={topic!r} must be an absolute name like '/x'")
        if self.odometry == self.lane_model:
            raise BagError(f"odometry and lane_model must differ, both are {self.odometry!r}")
        if not self.frame:
            raise BagError("frame must not be empty")


#: The topic and frame names of design section 3 (frozen, so safe as a shared default).
DEFAULT_TOPICS = BagTopics()
