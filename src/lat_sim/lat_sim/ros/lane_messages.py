"""Serialized lane estimates kept for the next replay of the same sections (a tuning
replays them for every candidate; serializing a 100-point ``nav_msgs/Path`` costs about
as much as the rest of a step): one cache for the sim node and the generic replay."""

from __future__ import annotations

from lat_planner.ros.topics import ODOM_FRAME, CdrWriter

from lat_sim.closed_loop.section import SectionGeometry

# Beyond this the cache starts again.
LANE_CACHE_BYTES = 64 * 2**20


class LaneMessages:
    """Lane estimate ``lane`` of a section's geometry as a serialized ``nav_msgs/Path`` in
    odom (its content is the recorded estimate's, whatever the loop does)."""

    def __init__(self, writer: CdrWriter, key: str, budget_bytes: int = LANE_CACHE_BYTES) -> None:
        """``writer``: its owner's (not shared between threads); ``key``: the writer's
        message slot for these paths."""
        self._writer = writer
        self._key = key
        self._budget = budget_bytes
        self._kept: dict[tuple[int, int, int], tuple[SectionGeometry, bytes]] = {}
        self._bytes = 0

    def __call__(self, geometry: SectionGeometry, lane: int, offset_ns: int = 0) -> bytes:
        """``offset_ns``: added to the estimate's stamp (a replay on a clock origin)."""
        key = (id(geometry), lane, offset_ns)
        kept = self._kept.get(key)
        if kept is not None and kept[0] is geometry:  # the geometry is held: ids stay unique
            return kept[1]
        points = geometry.lane(lane)
        stamp_ns = int(geometry.lane_stamps[lane]) + offset_ns
        data = self._writer.path(stamp_ns, points[:, :2], points[:, 2], ODOM_FRAME, key=self._key)
        if self._bytes + len(data) > self._budget:
            self._kept.clear()
            self._bytes = 0
        self._kept[key] = (geometry, data)
        self._bytes += len(data)
        return data
