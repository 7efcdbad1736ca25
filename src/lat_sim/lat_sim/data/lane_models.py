"""The lane models of a drive as ``prepare`` reads them (:mod:`lat_sim.data.prepare`, step 3).

Each lane model is read on demand, once (rows go forward), by the one lane reader
(:mod:`lat_planner.lane_geometry`) in the vehicle frame at its stamp; one that cannot be
read is dropped, never read again, and counted with its reason and a first example
naming topic and stamp. :func:`row_plan` is what one row's horizon reads on one lane
model: its reference profile, ``delta_d`` and how far each planned position lies beyond
the lane's points, or why not. Which lane model a row plans with (the newest readable
one, at most ``max_lane_age_s`` old) is prepare's rule.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from lat_planner.lane_geometry import LaneGeometryError, LanePath, LaneReaderOptions, read_lane
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from numpy.typing import NDArray

from lat_sim.data.bag_types import OdometryTrack, RawDrive

__all__ = ["LaneModels", "Refusal", "RowPlan", "VehicleFrames", "row_plan"]


class VehicleFrames:
    """Vehicle poses at lane stamps (the frame each lane estimate was made in)."""

    def __init__(self, odometry: OdometryTrack) -> None:
        self._t0_ns = int(odometry.stamp_ns[0])
        self._t_s = (odometry.stamp_ns - self._t0_ns) / NS_PER_S
        self._x, self._y = odometry.x_m, odometry.y_m
        self._yaw = np.unwrap(odometry.yaw_rad)

    def at(self, stamp_ns: int) -> tuple[tuple[float, float], float]:
        """Position (m) and yaw (rad) in ``odom``, linear between odometry samples."""
        t = (stamp_ns - self._t0_ns) / NS_PER_S
        x, y = (float(np.interp(t, self._t_s, v)) for v in (self._x, self._y))
        return (x, y), float(np.interp(t, self._t_s, self._yaw))


class LaneModels:
    """The drive's lane models read on demand, each once (rows go forward), and those that
    cannot be read: dropped, with their reason (module docstring, step 3)."""

    def __init__(
        self, drive: RawDrive, frames: VehicleFrames, options: LaneReaderOptions, where: str
    ) -> None:
        self._drive, self._frames, self._options, self._where = drive, frames, options, where
        self._read: dict[int, LanePath] = {}
        self.dropped: dict[int, str] = {}
        self.used: set[int] = set()
        self.counts: dict[str, int] = {}
        self.examples: dict[str, str] = {}
        self.read_in_part = 0

    def lane(self, i: int) -> LanePath | None:
        """Lane model i read in the vehicle frame at its stamp, or None if it is dropped."""
        if i in self.dropped:
            return None
        lane = self._read.get(i)
        if lane is None:
            model = self._drive.lanes[i]
            origin, yaw = self._frames.at(model.stamp_ns)
            try:
                if not np.isfinite(model.headings_rad).all():
                    bad = int(np.argmin(np.isfinite(model.headings_rad)))
                    raise LaneGeometryError(
                        f"heading of lane point {bad} is not finite", "not_finite"
                    )
                lane = read_lane(model.points_xy, origin, yaw, self._options)
            except LaneGeometryError as err:
                self.drop(i, err.reason, str(err))
                return None
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
                self.drop(i, "fit_failed", f"the fit failed: {err}")
                return None
            self.read_in_part += lane.read_in_part
            if len(self._read) > 8:  # the rows' lanes go forward: keep the newest few
                del self._read[min(self._read)]
            self._read[i] = lane
        return lane

    def drop(self, i: int, reason: str, problem: str) -> None:
        """Drop lane model i (never read again) and count it."""
        self.dropped[i] = reason
        self._read.pop(i, None)
        self.counts[reason] = self.counts.get(reason, 0) + 1
        if reason not in self.examples:
            model = self._drive.lanes[i]
            self.examples[reason] = (
                f"{self._where} at stamp {stamp_text(model.stamp_ns)}: lane model of "
                f"{model.points_xy.shape[0]} points: {' '.join(problem.split())}"
            )


class RowPlan(NamedTuple):
    """What a row's horizon reads on one lane model."""

    reference: NDArray[np.float64]
    offset_m: float
    outside_m: NDArray[np.float64]


class Refusal(NamedTuple):
    """Why a row has no plan on a lane model: the reason (a key of ``invalid_rows`` or of
    ``dropped_lane_models``) and, where the lane's reading failed, the problem."""

    reason: str
    problem: str = ""


def row_plan(
    lane: LanePath,
    point_xy: NDArray[np.float64],
    v_future: NDArray[np.float64],
    ts: float,
    true_heading: float,
) -> RowPlan | Refusal:
    """The row's ``ref_plan`` and ``delta_d`` on ``lane`` (module docstring, steps 3-5), or
    why not: ``lane_too_short``, ``lane_starts_ahead`` (the row's horizon), ``no_foot``,
    ``reference_not_finite`` (the lane's reading)."""
    try:
        foot = lane.foot(point_xy)
    except LaneGeometryError as err:
        return Refusal("no_foot", str(err))
    n = v_future.size - 1
    sigma = foot.arc_length_m + np.concatenate(([0.0], np.cumsum(v_future[:n] * ts)))
    read = lane.reference(sigma)
    if not read.valid.all():
        return Refusal("lane_too_short" if read.outside_m[-1] > 0 else "lane_starts_ahead")
    reference = np.stack(
        [read.heading_rad, read.curvature_1pm, read.curvature_slope_1pm2 * v_future], axis=-1
    )
    if not (np.isfinite(reference).all() and math.isfinite(foot.offset_m)):
        return Refusal("reference_not_finite", "the fitted lane's reference is not finite")
    # The lane heading on the same 2 pi branch as the true heading.
    reference[:, 0] += 2 * np.pi * np.round((true_heading - reference[0, 0]) / (2 * np.pi))
    return RowPlan(reference, foot.offset_m, read.outside_m)
