"""Preparing raw drives for tuning (paper section 5.1, design section 3).

From a raw drive (odometry + lane models, :mod:`lat_sim.data.bag_types`) to
prepared sections (:mod:`lat_sim.closed_loop.section`), whose closed-loop cost
is J (paper eq. 11):

1. Resample the odometry to the grid ``t_k = t_first + k Ts`` (linear
   interpolation; heading unwrapped). Grid rows inside an odometry gap longer
   than ``max_odometry_gap_s``, below ``standstill_speed_mps``, or without a
   lane estimate at most ``max_lane_age_s`` old are invalid. A standstill (speed
   0, as recorders log it, or any speed below ``standstill_speed_mps``, reversing
   included) is not a fault of the drive: it splits it.
2. True reference: the smoothed driven path (:func:`true_reference.driven_path`)
   gives the centreline point at the vehicle and its heading; theta, kappa and
   kappa_dot come from the Kalman filter + RTS smoother of
   :func:`true_reference.smooth_path_states` with the path heading and
   ``yaw_rate / speed`` as measurements. Each stretch between standstills is
   smoothed on its own (a path has no direction where the car stands).
3. Planned speeds are the recorded future speeds ``v_plan[k, tau] = v(t_{k+tau})``
   and the planned positions along the estimated lane are their integral
   ``sigma_tau = sum_{j<tau} v_plan[k, j] Ts``, measured from the foot of the
   true-centreline point on the lane estimated at k (the latest with a stamp
   at or before t_k). The lane is read by :mod:`lat_planner.lane_geometry`
   (the planner node's reader too): fitted in the vehicle frame at the
   estimate's stamp (the odometry pose then, the frame a camera reports its
   lane in), it gives ``[theta_ref, kappa_ref, dkappa/ds]`` at sigma_tau, and
   ``kappa_dot_ref = dkappa/ds * v_plan``.
   A lane model that cannot be read is dropped, with its reason (the reader's
   ``LaneGeometryError.reason``: ``too_few_points``, ``turns_back``,
   ``not_finite``, ``out_of_order``, ``no_foot``; ``fit_failed`` where the fit
   itself fails, ``reference_not_finite`` where it gives NaN): the row plans with
   the newest lane model before it that can be read, if that is at most
   ``max_lane_age_s`` old, else the row is cut (``no_usable_lane_model``), which
   splits the section there; the rows before it keep their plans (a plan needs
   the recorded future speeds, not the future lanes). A lane model that a row
   has already planned with and that fails at a later row (its foot) is not
   dropped: that row is cut (``lane_unreadable_at_row``), as the planner node
   skips a cycle whose lane it cannot read. A lane that turns back (by more
   than 90 degrees from the vehicle's heading within its view) is read in part,
   up to where it turns by 45 degrees from it (the reader's rule). The reading is
   :mod:`lat_sim.data.lane_models`'s. A drive fails only when no section is left,
   with the reasons.
4. Where a lane model does not reach sigma_N, or starts ahead of the foot,
   the reader continues it (beyond its last point as its fitted cubic, for
   at most ``lane.max_continuation_m``; before its first point, for at most
   ``lane.max_backward_m``: :class:`lat_planner.lane_geometry.LaneReaderOptions`).
   A row needing more is invalid (``lane_too_short``, ``lane_starts_ahead``),
   which cuts the section there: ``max_continuation_m`` (50 m) is the limit of
   extrapolation beyond an estimate's view. Each section keeps how far every
   horizon point lies beyond (or before) its estimate's points
   (``horizon_outside_m``; :mod:`lat_sim.data.extrapolation` sums it up).
5. ``delta_d`` is the signed offset of the true-centreline point from the lane
   estimate at its foot (reference switch, paper eq. 8-9; positive to the left).
6. Sections are the runs of rows whose next N rows are valid too (the plan
   needs the recorded future), split into equal pieces of at most
   ``max_section_s`` and dropped below ``min_section_s``.

:func:`prepare_drive` returns the sections, the reader's warnings, the number
of rows cut for each reason (``invalid_rows``, which ``lat_sim prepare`` writes
to ``prepare.json``), the number of usable rows whose horizon reads a
continued lane (``continued_rows``), the lane models dropped per reason and the
time their loss cost (``dropped_lane_models``, ``lane_time_lost_s``).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from lat_planner.lane_geometry import LaneReaderOptions
from lat_planner.stamps_and_frames import NS_PER_S
from numpy.typing import NDArray

from lat_sim.closed_loop.section import PreparedSection, SectionGeometry
from lat_sim.data.bag_types import (
    DEFAULT_TOPICS,
    OdometryTrack,
    RawDrive,
    lane_stamps_ns,
)
from lat_sim.data.extrapolation import SectionExtrapolation, section_extrapolation
from lat_sim.data.lane_models import LaneModels, Refusal, RowPlan, VehicleFrames, row_plan
from lat_sim.data.true_reference import CurvatureFilterModel, driven_path, smooth_path_states
from lat_sim.errors import SimError


class PrepareError(SimError, ValueError):
    """A drive cannot be prepared (too short, no valid section, bad options)."""


@dataclass(frozen=True)
class PrepareOptions:
    """Options of :func:`prepare_drive` (units in the names; ``lane``: how lane models
    are read and how far they are continued)."""

    sample_time_s: float = 0.1
    horizon_steps: int = 30
    min_section_s: float = 6.0
    max_section_s: float = 60.0
    standstill_speed_mps: float = 1.0
    max_odometry_gap_s: float = 0.5
    max_lane_age_s: float = 0.5
    lane: LaneReaderOptions = field(default_factory=LaneReaderOptions)
    u_min: float = -math.inf
    u_max: float = math.inf
    position_cutoff_hz: float = 0.5
    filter_model: CurvatureFilterModel = field(default_factory=CurvatureFilterModel)

    def __post_init__(self) -> None:
        checks = [
            (self.sample_time_s > 0, f"sample time must be > 0 s, got {self.sample_time_s}"),
            (self.horizon_steps >= 1, f"horizon must be >= 1 step, got {self.horizon_steps}"),
            (
                0 < self.min_section_s <= self.max_section_s,
                f"need 0 < min section ({self.min_section_s} s) <= max ({self.max_section_s} s)",
            ),
            (self.u_min < self.u_max, f"need u_min < u_max, got {self.u_min}, {self.u_max}"),
        ]
        for ok, message in checks:
            if not ok:
                raise PrepareError(f"prepare options: {message}")


class PreparedDrive(NamedTuple):
    """What :func:`prepare_drive` made of one drive.

    Attributes:
        sections: the prepared sections, in time order (empty where they were handed to
            ``on_section`` instead).
        warnings: the bag reader's warnings.
        invalid_rows: grid rows cut, per reason (a row may have several reasons:
            ``standstill``, ``odometry_gap``, ``no_fresh_lane_model``; of the
            other rows, ``lane_too_short``: the horizon reaches farther beyond the
            lane's last point than the reader continues it, ``lane_starts_ahead``:
            the foot lies farther before its first point, ``no_usable_lane_model``:
            no lane model at most ``max_lane_age_s`` old could be read,
            ``lane_unreadable_at_row``: the lane model the rows before planned with
            fails at this row; module docstring, step 3).
        continued_rows: rows (of the sections) whose horizon reads a continued
            lane: ``beyond_last_point`` and ``before_first_point``.
        section_names: the names of the sections made, in time order.
        duration_s: their total duration, s.
        dropped_lane_models: lane models dropped, per reason (module docstring, step 3;
            only lane models that some row needed are read).
        dropped_lane_examples: the first dropped lane model of each reason: where it is
            (topic, stamp) and the reader's words, one line.
        lane_models_read_in_part: lane models read up to where they turn back.
        lane_time_lost_s: the section time the unreadable lane models cost, s: the
            sections' duration had the rows that lost their plan for want of a readable
            lane model (``no_usable_lane_model``, ``lane_unreadable_at_row``) been usable,
            less their duration (a lost row costs the steps into and out of it, and a
            piece it leaves shorter than ``min_section_s``).
        extrapolation: each section's horizon points beyond the view
            (:func:`lat_sim.data.extrapolation.section_extrapolation`), in time order.
    """

    sections: list[PreparedSection]
    warnings: list[str]
    invalid_rows: dict[str, int]
    continued_rows: dict[str, int]
    section_names: list[str]
    duration_s: float
    dropped_lane_models: dict[str, int]
    dropped_lane_examples: dict[str, str]
    lane_models_read_in_part: int
    lane_time_lost_s: float
    extrapolation: list[SectionExtrapolation]


def _drive_error(drive: RawDrive, message: str) -> PrepareError:
    """A PrepareError that also says what reading the bag gave up on (a truncated file:
    a drive cut short is why it is too short or has no section)."""
    if drive.warnings:
        message += f"; reading the bag: {'; '.join(drive.warnings)}"
    return PrepareError(message)


def _section_geometry(
    drive: RawDrive,
    lane_index: NDArray[np.int64],
    row_ns: NDArray[np.int64],
    centre_xy: NDArray[np.float64],
    centre_heading: NDArray[np.float64],
    v_plan_last: NDArray[np.float64],
) -> SectionGeometry:
    """The section's drive as geometry (what a ROS replay publishes): the true centreline
    point and heading at every row, and the lane estimates the rows plan with, as recorded."""
    used, lane_of_row = np.unique(lane_index, return_inverse=True)
    lanes = [drive.lanes[int(i)] for i in used]
    points = [np.column_stack([lane.points_xy, lane.headings_rad]) for lane in lanes]
    offsets = np.concatenate(([0], np.cumsum([len(x) for x in points])))
    return SectionGeometry(
        row_stamps=row_ns.astype(np.int64),
        centre_pose=np.column_stack([centre_xy, centre_heading]),
        lane_points=np.concatenate(points),
        lane_offsets=offsets.astype(np.int64),
        lane_stamps=np.array([lane.stamp_ns for lane in lanes], dtype=np.int64),
        lane_of_row=lane_of_row.astype(np.int64),
        v_plan_last=np.asarray(v_plan_last, dtype=np.float64).copy(),
    )


def _section_bounds(
    usable: NDArray[np.bool_], min_rows: int, max_rows: int
) -> list[tuple[int, int]]:
    """[start, stop) of each section of the usable rows: each run split into equal pieces
    of at most ``max_rows``, those of fewer than ``min_rows`` dropped (module docstring,
    step 6)."""
    bounds = []
    for start, stop in _runs(usable):
        if stop - start < min_rows:
            continue
        pieces = math.ceil((stop - start) / max_rows)
        edges = np.linspace(start, stop, pieces + 1).round().astype(int)
        bounds += [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b - a >= min_rows]
    return bounds


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _true_reference(
    odometry: OdometryTrack,
    t_odom: NDArray[np.float64],
    t: NDArray[np.float64],
    speed: NDArray[np.float64],
    yaw_rate: NDArray[np.float64],
    moving: NDArray[np.bool_],
    options: PrepareOptions,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The true centreline point, its heading and ``[theta, kappa, kappa_dot]`` at each row.

    Each stretch of moving rows (between standstills) is smoothed on its own: the
    odometry samples of the stretch and the one on each side of it. At a standstill the
    driven path has no direction (the fitted velocity is noise, its angle anything), and
    a path or filter run through it would carry that into the rows on either side. A
    drive that never stops is one stretch fitted on all its samples. Rows outside the
    stretches are zeros and not ``referenced``; a stretch too short to fit (fewer than
    5 samples) is not referenced either (it is far shorter than any section).
    """
    rows = t.size
    centre_xy = np.zeros((rows, 2))
    heading = np.zeros(rows)
    ref_true = np.zeros((rows, 3))
    referenced = np.zeros(rows, dtype=bool)
    floor = options.standstill_speed_mps
    for a, b in _runs(moving):
        first = 0 if a == 0 else int(np.searchsorted(t_odom, t[a], side="right")) - 1
        last = t_odom.size if b == rows else int(np.searchsorted(t_odom, t[b - 1])) + 1
        if last - first < 5 or b - a < 2:
            continue
        samples = slice(max(first, 0), last)
        path = driven_path(
            t_odom[samples],
            odometry.x_m[samples],
            odometry.y_m[samples],
            options.position_cutoff_hz,
        )
        centre_xy[a:b] = path.point(t[a:b])
        heading[a:b] = path.heading(t[a:b])
        states = smooth_path_states(
            np.maximum(speed[a:b], floor),
            heading[a:b],
            yaw_rate[a:b] / np.maximum(speed[a:b], floor),
            options.sample_time_s,
            options.filter_model,
        )
        ref_true[a:b] = np.column_stack(
            [states.heading_rad, states.curvature_1pm, states.curvature_rate_1pms]
        )
        referenced[a:b] = True
    return centre_xy, heading, ref_true, referenced


def prepare_drive(
    drive: RawDrive,
    name: str,
    options: PrepareOptions = PrepareOptions(),
    *,
    lane_topic: str = DEFAULT_TOPICS.lane_model,
    on_section: Callable[[PreparedSection], None] | None = None,
) -> PreparedDrive:
    """All prepared sections of one raw drive (see the module docstring).

    With ``on_section``, each section goes to it as soon as it is made and is not kept
    (``prepare`` writes it and holds only one section at a time of a long drive).

    ``name`` names the drive in section names, and in errors where the drive was not read
    from a bag (``drive.source``, else the bag is named); ``lane_topic`` is the topic the
    lane models were read from, for errors about a lane model. An error about a drive whose
    bag was read only in part (truncated) carries the reader's warnings.
    """
    ts, n = options.sample_time_s, options.horizon_steps
    label = name if drive.source is None else f"bag {drive.source}"
    odometry = drive.odometry
    t_odom = (odometry.stamp_ns - odometry.stamp_ns[0]) / NS_PER_S
    t0_ns = int(odometry.stamp_ns[0])
    rows = math.floor(t_odom[-1] / ts + 1e-9) + 1
    if rows < n + 2:
        raise _drive_error(
            drive,
            f"{label}: odometry spans {t_odom[-1]:.2f} s, shorter than one step plus the "
            f"{n}-step horizon at Ts={ts} s",
        )
    t = ts * np.arange(rows)
    speed = np.interp(t, t_odom, odometry.speed_mps)
    yaw_rate = np.interp(t, t_odom, odometry.yaw_rate_radps)
    # An odometry gap: no sample within max_odometry_gap_s on both sides of a row.
    index = np.searchsorted(t_odom, t)
    before = t - t_odom[np.clip(index - 1, 0, None)]
    after = t_odom[np.clip(index, None, t_odom.size - 1)] - t
    exact = np.isclose(t_odom[np.clip(index, None, t_odom.size - 1)], t, rtol=0, atol=1e-9)
    in_gap = ~exact & (before + after > options.max_odometry_gap_s)

    moving = speed >= options.standstill_speed_mps
    centre_xy, heading, ref_true, referenced = _true_reference(
        odometry, t_odom, t, speed, yaw_rate, moving, options
    )

    lane_stamps = lane_stamps_ns(drive.lanes)
    row_ns = t0_ns + np.round(t * NS_PER_S).astype(np.int64)
    lane_index = np.searchsorted(lane_stamps, row_ns, side="right") - 1
    age = np.where(
        lane_index >= 0, (row_ns - lane_stamps[np.clip(lane_index, 0, None)]) / NS_PER_S, np.inf
    )
    fresh = age <= options.max_lane_age_s
    base_valid = moving & ~in_gap & fresh & referenced

    # Horizon data of every row whose next N rows exist.
    frames = VehicleFrames(odometry)
    where = f"{label}: topic {lane_topic}"
    models = LaneModels(drive, frames, options.lane, where)
    row_lane = lane_index.copy()
    ref_plan = np.zeros((rows, n + 1, 3))
    outside = np.zeros((rows, n + 1))
    delta_d = np.zeros(rows)
    plan_valid = np.zeros(rows, dtype=bool)
    lane_lost = np.zeros(rows, dtype=bool)  # no plan for want of a readable lane model
    cut = {"lane_too_short": 0, "lane_starts_ahead": 0}
    cut |= {"no_usable_lane_model": 0, "lane_unreadable_at_row": 0}
    for k in range(rows - n):
        if not base_valid[k]:
            continue
        v_future = speed[k : k + n + 1]
        # The newest lane model that can be read, at most max_lane_age_s old (step 3).
        i = int(lane_index[k])
        plan: RowPlan | Refusal = Refusal("no_usable_lane_model")
        while i >= 0 and (row_ns[k] - lane_stamps[i]) / NS_PER_S <= options.max_lane_age_s:
            lane = models.lane(i)
            if lane is None:
                i -= 1
                continue
            plan = row_plan(lane, centre_xy[k], v_future, ts, float(ref_true[k, 0]))
            if isinstance(plan, Refusal) and plan.problem:  # the lane's reading failed
                if i in models.used:  # planned with before: this row is cut, the lane stays
                    plan = Refusal("lane_unreadable_at_row")
                    break
                models.drop(i, plan.reason, f"row t={t[k]:.1f} s: {plan.problem}")
                plan = Refusal("no_usable_lane_model")
                i -= 1
                continue
            break
        if isinstance(plan, Refusal):
            cut[plan.reason] += 1
            lane_lost[k] = plan.reason in ("no_usable_lane_model", "lane_unreadable_at_row")
            continue
        models.used.add(i)
        row_lane[k] = i
        ref_plan[k] = plan.reference
        outside[k] = plan.outside_m
        delta_d[k] = plan.offset_m
        plan_valid[k] = True
    beyond_last = outside[:, -1] > 0
    before_first = outside[:, 0] < 0

    # A row is usable if its plan is valid and its next N rows are valid drive.
    window = np.lib.stride_tricks.sliding_window_view(base_valid, n + 1)
    future_ok = np.zeros(rows, dtype=bool)
    future_ok[: rows - n] = window.all(axis=1)
    usable = plan_valid & future_ok
    max_rows = math.floor(options.max_section_s / ts + 1e-9) + 1
    min_rows = math.ceil(options.min_section_s / ts - 1e-9) + 1
    sections: list[PreparedSection] = []
    names: list[str] = []
    total_s = 0.0
    extrapolation: list[SectionExtrapolation] = []
    in_section = np.zeros(rows, dtype=bool)
    for a, b in _section_bounds(usable, min_rows, max_rows):
        x0 = np.array([0.0, *ref_true[a]])
        in_section[a:b] = True
        geometry = _section_geometry(
            drive,
            row_lane[a:b],
            row_ns[a:b],
            centre_xy[a:b],
            heading[a:b],
            speed[a + n : b + n],
        )
        section = PreparedSection(
            name=f"{name}_{len(names):03d}",
            t=(t0_ns / NS_PER_S) + t[a:b],
            v_plan=np.lib.stride_tricks.sliding_window_view(speed, n)[a:b].copy(),
            ref_plan=ref_plan[a:b].copy(),
            delta_d=delta_d[a:b].copy(),
            v_sim=speed[a:b].copy(),
            ref_true=ref_true[a:b].copy(),
            x0=x0,
            ts=ts,
            u_min=options.u_min,
            u_max=options.u_max,
            geometry=geometry,
            horizon_outside_m=outside[a:b].copy(),
        )
        view = section_extrapolation(section)
        if view is not None:
            extrapolation.append(view)
        names.append(section.name)
        total_s += (section.steps - 1) * ts
        if on_section is None:
            sections.append(section)
        else:
            on_section(section)
    invalid = {
        "standstill": int(np.sum(~moving)),
        "odometry_gap": int(np.sum(in_gap)),
        "no_fresh_lane_model": int(np.sum(~fresh)),
        **cut,
    }
    # The time the unreadable lane models cost: the sections' steps had the rows that lost
    # their lane been usable (the pieces they split, some too short now, whole again), less
    # the sections' steps.
    lost = lane_lost & future_ok
    had = sum(b - a - 1 for a, b in _section_bounds(usable | lost, min_rows, max_rows))
    lost_s = (had - sum(b - a - 1 for a, b in _section_bounds(usable, min_rows, max_rows))) * ts
    warnings = list(drive.warnings)
    if not names:
        dropped = f", lane models dropped: {models.counts}" if models.counts else ""
        example = "".join(f"; first {r}: {e}" for r, e in models.examples.items())
        raise _drive_error(
            drive,
            f"{label}: no section of at least {options.min_section_s} s "
            f"(rows {rows}, invalid: {invalid}{dropped}{example})",
        )
    continued = {
        "beyond_last_point": int(np.sum(beyond_last & in_section)),
        "before_first_point": int(np.sum(before_first & in_section)),
    }
    return PreparedDrive(
        sections,
        warnings,
        invalid,
        continued,
        names,
        total_s,
        dict(models.counts),
        dict(models.examples),
        models.read_in_part,
        lost_s,
        extrapolation,
    )


def section_name(bag: Path) -> str:
    """A section name stem from a bag path (directory or file)."""
    return bag.name.split(".")[0] if bag.is_file() else bag.name


def section_names(bags: Sequence[str | Path]) -> list[str]:
    """Section name stems of bags prepared together, one per bag and all different.

    A bag's stem is :func:`section_name`; bags that share one are told apart by as many of
    their parent folders as it takes (``va/drive``, ``vb/drive``: ``va_drive``,
    ``vb_drive``), so a batch of recordings that each keep the recorder's folder name all
    get prepared, and a bag whose name is its own keeps its usual section names.

    Raises:
        PrepareError: a bag is given twice, or two bags differ only in their file
            extension (``x/drive.mcap``, ``x/drive.db3``): nothing tells them apart.
    """
    paths = [Path(bag) for bag in bags]
    seen: dict[Path, Path] = {}
    for path in paths:
        key = path.resolve()
        if key in seen:
            raise PrepareError(f"bag {path} is given twice (also as {seen[key]})")
        seen[key] = path
    # Folder names from the innermost out, then the bag's stem: what a name can be built of.
    parts = [[*Path(os.path.abspath(p)).parent.parts[1:], section_name(p)] for p in paths]
    depth = [1] * len(paths)
    while True:
        names = ["_".join(part[-d:]) for part, d in zip(parts, depth, strict=True)]
        holders: dict[str, list[int]] = {}
        for i, stem in enumerate(names):
            holders.setdefault(stem, []).append(i)
        clashes = [group for group in holders.values() if len(group) > 1]
        if not clashes:
            return names
        for group in clashes:
            longer = [i for i in group if depth[i] < len(parts[i])]
            if not longer:
                first, second = (paths[i] for i in group[:2])
                raise PrepareError(
                    f"bags {first} and {second} would both give sections "
                    f"{section_name(first)}_NNN, whatever folders are added; rename one"
                )
            for i in longer:
                depth[i] += 1
