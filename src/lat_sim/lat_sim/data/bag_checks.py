"""The raw-bag contract (design section 3) as checks that the reader and the writer share.

What the contract asks of the values: header stamps strictly increasing per topic and
within the range a header holds, every used field finite (a speed of 0 or below is a
standstill, which ``prepare`` splits sections at, not a fault), poses in the bag's
frame, at least 2 points per lane model. The writer applies these checks before it
writes, so that every bag it writes reads back; the reader applies them to what it
decoded, except to a lane model's content (its number of points and their values: a
camera's estimate, which ``prepare`` drops and counts where it cannot be read). Each
failure is a :class:`~lat_sim.errors.BagError` whose message names the bag,
the topic and the bag time of the message (``t=12.300 s``).
"""

from __future__ import annotations

import math

import numpy as np
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from numpy.typing import NDArray

from lat_sim.data.bag_types import TRACK_FLOAT_FIELDS, LaneModel, OdometryTrack
from lat_sim.errors import BagError

__all__ = [
    "MAX_STAMP_NS",
    "at",
    "check_finite",
    "check_frame",
    "check_increasing",
    "check_lane",
    "check_stamp_range",
    "check_track",
    "contract_error",
]

# Header stamps carry int32 seconds; bag timestamps are unsigned.
MAX_STAMP_NS = (2**31 - 1) * NS_PER_S


def at(bag_ns: int) -> str:
    """Where a message is, as errors say it: ``t=12.300 s`` (bag time, ms)."""
    return f"t={bag_ns / NS_PER_S:.3f} s"


def contract_error(label: str, topic: str, bag_ns: int, problem: str) -> BagError:
    """``<label>: topic <topic> at t=<bag time> s: <problem>`` as a BagError."""
    return BagError(f"{label}: topic {topic} at {at(int(bag_ns))}: {problem}")


def check_frame(label: str, topic: str, bag_ns: int, frame_id: str, expected: str) -> None:
    """Raise BagError unless ``frame_id`` is the bag's frame."""
    if frame_id != expected:
        raise contract_error(label, topic, bag_ns, f"frame_id {frame_id!r}, expected {expected!r}")


def check_finite(label: str, topic: str, bag_ns: int, values: dict[str, float]) -> None:
    """Raise BagError naming the first of the named field values that is not finite."""
    for name, value in values.items():
        if not math.isfinite(value):
            raise contract_error(label, topic, bag_ns, f"{name} is {value}")


def check_increasing(
    label: str, topic: str, stamps: NDArray[np.int64], bag_ns: NDArray[np.int64]
) -> None:
    """Raise BagError at the first header stamp that is not later than the one before."""
    steps = np.diff(stamps)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        how = "duplicates" if steps[i - 1] == 0 else "is earlier than"
        raise contract_error(
            label,
            topic,
            bag_ns[i],
            f"header stamp {stamp_text(stamps[i])} s {how} the previous one "
            f"({stamp_text(stamps[i - 1])} s); stamps must be strictly increasing",
        )


def check_stamp_range(label: str, topic: str, stamps: NDArray[np.int64]) -> None:
    """Raise BagError at the first stamp outside ``[0, MAX_STAMP_NS]``."""
    bad = np.flatnonzero((stamps < 0) | (stamps > MAX_STAMP_NS))
    if bad.size:
        i = int(bad[0])
        raise BagError(
            f"{label}: topic {topic}: stamp {stamp_text(stamps[i])} s (row {i}) is outside "
            f"[0, {stamp_text(MAX_STAMP_NS)} s]"
        )


def check_track(label: str, topic: str, track: OdometryTrack, bag_ns: NDArray[np.int64]) -> None:
    """Raise BagError for the first row that is not finite or not later than the one before.

    Any finite speed passes: a standstill (0, or a reversing speed) is recorded data,
    and ``prepare`` splits sections there (design section 3).
    """
    for name in TRACK_FLOAT_FIELDS:
        values = getattr(track, name)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            raise contract_error(label, topic, bag_ns[i], f"{name} is {values[i]}")
    check_increasing(label, topic, track.stamp_ns, bag_ns)


def check_lane(label: str, topic: str, lane: LaneModel, bag_ns: int) -> None:
    """Raise BagError unless the lane model has >= 2 points, all finite with finite headings."""
    count = lane.points_xy.shape[0]
    if count < 2:
        raise contract_error(
            label, topic, bag_ns, f"lane model has {count} point(s), needs at least 2"
        )
    bad = np.flatnonzero(~np.isfinite(lane.points_xy).all(axis=1))
    if bad.size:
        j = int(bad[0])
        raise contract_error(
            label, topic, bag_ns, f"point {j} is {tuple(lane.points_xy[j].tolist())}"
        )
    bad = np.flatnonzero(~np.isfinite(lane.headings_rad))
    if bad.size:
        j = int(bad[0])
        raise contract_error(
            label, topic, bag_ns, f"heading of point {j} is {lane.headings_rad[j]}"
        )
