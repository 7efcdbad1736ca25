"""Drives that prepare once refused (issue 21), built by the tests themselves.

A motorway with an on-ramp loop whose lane turns by more than 90 degrees within the
view, an urban drive with stops and 15 m radius turns, and lane messages broken at a
given rate (NaN, too few points, out of order). Their lane models follow the road along
its arc, as a map- or fusion-based lane model does (not as a graph over the vehicle's x,
which the camera model of :mod:`lat_sim.data.perception` is), with a seeded offset and
heading error per message, so that they do turn back within their view.

The vehicle drives the road's centre at a speed planned along it: at most ``v_max``,
at most ``sqrt(a_lat / |kappa|)`` on curves, braking and accelerating at most
``ACCEL_MPS2``, and standing ``STOP_S`` at each stop.
"""

from __future__ import annotations

import math

import numpy as np
from lat_planner.stamps_and_frames import NS_PER_S
from lat_sim.data.bag_types import LaneModel, OdometryTrack, RawDrive
from lat_sim.data.drives import SYNTHETIC_EPOCH_NS
from lat_sim.data.synthetic import Road, road_positions
from lat_sim.data.true_reference import CentreLine
from numpy.typing import NDArray

ACCEL_MPS2 = 1.5
LATERAL_ACCEL_MPS2 = 2.0
STOP_S = 5.0
ODOMETRY_RATE_HZ = 20.0
LANE_RATE_HZ = 10.0

#: A motorway (90 km/h) with a cloverleaf on-ramp loop: 50 m radius through 270
#: degrees (40 km/h), an 80 m view turns by 92 degrees on it.
ON_RAMP = Road.from_segments(
    [
        (250.0, 0.0, 0.0),
        (60.0, 0.0, 1 / 50),
        (50 * 1.5 * math.pi - 60.0, 1 / 50, 1 / 50),
        (60.0, 1 / 50, 0.0),
        (600.0, 0.0, 0.0),
    ]
)

#: Urban blocks: straights and 90 degree turns of 15 m radius, left and right.
URBAN = Road.from_segments(
    [
        (120.0, 0.0, 0.0),
        (6.0, 0.0, 1 / 15),
        (15 * math.pi / 2 - 6.0, 1 / 15, 1 / 15),
        (6.0, 1 / 15, 0.0),
        (150.0, 0.0, 0.0),
        (6.0, 0.0, -1 / 15),
        (15 * math.pi / 2 - 6.0, -1 / 15, -1 / 15),
        (6.0, -1 / 15, 0.0),
        (150.0, 0.0, 0.0),
        (6.0, 0.0, 1 / 15),
        (15 * math.pi / 2 - 6.0, 1 / 15, 1 / 15),
        (6.0, 1 / 15, 0.0),
        (400.0, 0.0, 0.0),
    ]
)
URBAN_STOPS_M = (100.0, 280.0, 450.0)


def _speed_limit(
    road: Road, s: NDArray[np.float64], v_max: float, stops_m: tuple[float, ...]
) -> NDArray[np.float64]:
    """The highest speed at each arc length s (a grid) that curves, braking and stops allow."""
    kappa = np.abs(road.curvature(s))
    limit = np.minimum(v_max, np.sqrt(LATERAL_ACCEL_MPS2 / np.maximum(kappa, 1e-9)))
    for stop in stops_m:
        limit[np.searchsorted(s, stop)] = 0.0
    ds = s[1] - s[0]
    for i in range(s.size - 2, -1, -1):  # brake in time for what comes
        limit[i] = min(limit[i], math.sqrt(limit[i + 1] ** 2 + 2 * ACCEL_MPS2 * ds))
    return limit


def _drive_along(
    road: Road, duration_s: float, v_max: float, stops_m: tuple[float, ...]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Time, arc length and speed of the vehicle at the odometry rate."""
    grid = np.arange(0.0, v_max * duration_s + 200.0, 0.1)
    limit = _speed_limit(road, grid, v_max, stops_m)
    dt = 1.0 / ODOMETRY_RATE_HZ
    t = np.arange(0.0, duration_s + dt / 2, dt)
    s, v = np.zeros(t.size), np.zeros(t.size)
    pending = sorted(stops_m)
    standing_until = -1.0
    speed, position = 0.0, 0.0
    for k in range(t.size):
        s[k], v[k] = position, speed
        if t[k] < standing_until:
            continue
        if pending and position >= pending[0] - 0.5 and speed < 0.5:
            standing_until = t[k] + STOP_S  # stand, then drive on past the stop
            pending.pop(0)
            speed = 0.0
            continue
        # The limit falls to 0 at a stop: creep the last metres to it.
        ahead = max(float(np.interp(position, grid, limit)), 0.4)
        speed = min(speed + ACCEL_MPS2 * dt, ahead)
        position += speed * dt
    return t, s, v


def road_lane_models(
    centre: CentreLine,
    stamps_ns: NDArray[np.int64],
    vehicle_s_m: NDArray[np.float64],
    view_m: float,
    seed: int,
) -> list[LaneModel]:
    """Lane models along the road's arc from the vehicle to ``view_m`` ahead, a point every
    2 m, offset by ``a0 + a1 u`` (u: arc from the vehicle; a0 ~ 4 cm, a1 ~ 3 mrad, drawn
    per message)."""
    rng = np.random.default_rng(seed)
    errors = rng.normal(0.0, [0.04, 0.003], (stamps_ns.size, 2))
    lanes = []
    u = np.arange(0.0, view_m + 1e-9, 2.0)
    for stamp, s0, (a0, a1) in zip(stamps_ns, vehicle_s_m, errors, strict=True):
        xy, heading = centre.at(s0 + u)
        normal = np.column_stack([-np.sin(heading), np.cos(heading)])
        points = xy + (a0 + a1 * u)[:, None] * normal
        lanes.append(LaneModel(int(stamp), points, heading + a1))
    return lanes


def road_drive(
    road: Road,
    duration_s: float,
    v_max_mps: float,
    stops_m: tuple[float, ...] = (),
    view_m: float = 80.0,
    seed: int = 0,
) -> RawDrive:
    """The vehicle on the road's centre (exact odometry at 20 Hz) with lane models along
    the road (10 Hz)."""
    t, s, v = _drive_along(road, duration_s, v_max_mps, stops_m)
    s_grid, xy_grid, heading_grid = road_positions(road, float(s[-1]) + view_m + 50.0)
    centre = CentreLine(s_grid, xy_grid, heading_grid)
    xy, heading = centre.at(s)
    stamps = SYNTHETIC_EPOCH_NS + np.round(t * NS_PER_S).astype(np.int64)
    odometry = OdometryTrack(
        stamp_ns=stamps,
        x_m=xy[:, 0],
        y_m=xy[:, 1],
        yaw_rad=np.angle(np.exp(1j * heading)),
        speed_mps=v,
        yaw_rate_radps=road.curvature(s) * v,
    )
    every = round(ODOMETRY_RATE_HZ / LANE_RATE_HZ)
    lanes = road_lane_models(centre, stamps[::every], s[::every], view_m, seed)
    return RawDrive(odometry=odometry, lanes=lanes, warnings=[], source=None)


BREAKS = ("nan", "too_few_points", "out_of_order")


def broken(lane: LaneModel, how: str) -> LaneModel:
    """The lane model broken ``how`` (one of :data:`BREAKS`)."""
    points = lane.points_xy.copy()
    headings = lane.headings_rad.copy()
    if how == "nan":
        points[len(points) // 2, 0] = math.nan
    elif how == "too_few_points":
        points, headings = points[:1], headings[:1]
    elif how == "out_of_order":
        points[[5, 6]] = points[[6, 5]]
    else:
        raise ValueError(how)
    return LaneModel(lane.stamp_ns, points, headings)


def with_broken_lanes(
    drive: RawDrive, every: int, first: int = 7
) -> tuple[RawDrive, dict[int, str]]:
    """The drive with every ``every``-th lane model from ``first`` on broken, the ways of
    :data:`BREAKS` in turn; and which were broken how (index -> way)."""
    lanes = list(drive.lanes)
    ways = {i: BREAKS[n % len(BREAKS)] for n, i in enumerate(range(first, len(lanes), every))}
    for i, how in ways.items():
        lanes[i] = broken(lanes[i], how)
    return RawDrive(drive.odometry, lanes, [], None), ways


def moving_time_s(drive: RawDrive, standstill_mps: float = 1.0) -> float:
    """How long the vehicle moves at ``standstill_mps`` or faster, s."""
    track = drive.odometry
    dt = np.diff(track.stamp_ns) / NS_PER_S
    return float(np.sum(dt[track.speed_mps[:-1] >= standstill_mps]))
