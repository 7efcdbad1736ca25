"""How much of a truncated bag was read (a file cut short, salvaged: ``mcap_salvage``).

One record for the two places that tell it: ``prepare.json``'s per-bag ``salvaged``
(``lat_sim prepare``) and the ``salvaged_bag`` warning of tune and experiment
(``lat_tuner.data``), whether they read the bag themselves or a folder prepared from it:
the message is the same either way.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from lat_sim.data.bag_types import RawDrive

__all__ = ["SalvagedBag", "recorded_duration_s", "salvaged_bag"]


class SalvagedBag(NamedTuple):
    """A bag read only in part: how long its odometry read spans and how long the bag
    was recorded (None where its metadata.yaml does not say)."""

    bag: str
    read_s: float
    recorded_s: float | None

    @property
    def lost_s(self) -> float | None:
        """The time lost, s (None where the recorded duration is not known)."""
        if self.recorded_s is None or self.recorded_s <= self.read_s:
            return None
        return self.recorded_s - self.read_s

    def message(self) -> str:
        """The warning's one line: the bag, and the time lost where it is known."""
        lost = self.lost_s
        if lost is not None and self.recorded_s is not None:
            told = (
                f"read {self.read_s:.1f} s of its {self.recorded_s:.1f} s: {lost:.1f} s "
                f"({100 * lost / self.recorded_s:.0f} %) lost"
            )
        else:
            told = (
                f"read its first {self.read_s:.1f} s; the rest is lost (how long it was is "
                "not recorded: no metadata.yaml)"
            )
        return f"bag {self.bag} is truncated (salvaged): {told}"

    def as_json(self) -> dict[str, float | None]:
        """``prepare.json``'s per-bag ``salvaged`` (``bag`` is the entry's own)."""
        return {"read_s": self.read_s, "recorded_s": self.recorded_s, "lost_s": self.lost_s}

    @classmethod
    def from_json(cls, bag: str, record: object) -> SalvagedBag:
        """The record :meth:`as_json` wrote for ``bag``; ValueError if it is not one."""
        if not isinstance(record, dict):
            raise ValueError("salvaged is not an object")
        read_s, recorded_s = record.get("read_s"), record.get("recorded_s")
        if not isinstance(read_s, int | float) or isinstance(read_s, bool):
            raise ValueError("salvaged.read_s is not a number")
        if recorded_s is not None and (
            not isinstance(recorded_s, int | float) or isinstance(recorded_s, bool)
        ):
            raise ValueError("salvaged.recorded_s is neither a number nor null")
        return cls(bag, float(read_s), None if recorded_s is None else float(recorded_s))


def salvaged_bag(drive: RawDrive) -> SalvagedBag | None:
    """What was read of a truncated drive's bag; None for a whole one."""
    if not drive.truncated:
        return None
    stamps = drive.odometry.stamp_ns
    read_s = (int(stamps[-1]) - int(stamps[0])) / 1e9 if len(stamps) else 0.0
    return SalvagedBag(str(drive.source), read_s, recorded_duration_s(drive.source))


def recorded_duration_s(bag: Path | None) -> float | None:
    """The duration rosbag2's metadata.yaml gives for ``bag`` (None without one)."""
    import yaml

    if bag is None or not (bag / "metadata.yaml").is_file():
        return None
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())
        return int(info["rosbag2_bagfile_information"]["duration"]["nanoseconds"]) / 1e9
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None
