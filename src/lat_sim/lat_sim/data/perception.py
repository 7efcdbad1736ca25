"""A camera-like lane model: the exact centreline plus a cubic error (design section 3).

What a production lane camera reports. Per frame, a lane camera (e.g. the
Mobileye lane messages of its standard CAN output protocol: lane position C0,
heading C1, curvature C2, curvature derivative C3, view range, quality) gives
the lane as a cubic in the vehicle frame (x forward, y to the left),
``y(x) = c0 + c1 x + c2 x^2 + c3 x^3`` (offset, heading, curvature / 2,
curvature rate / 6), valid out to a view range. Its error is therefore the
error of those four coefficients, carried from frame to frame by the camera's
lane tracker, plus the view range it reports. This module builds exactly that:

    estimate(x) = centreline(x) + e(x),   e(x) = a0 + a1 x + a2 x^2 + a3 x^3,
    0 <= x <= view range,

with ``centreline(x)`` the exact true centre (the :class:`CentreLine` polyline)
as a graph in the frame of the centreline at the vehicle, and no other error:
no point noise and no smoothing (a smoothing spline with natural ends, as an
earlier version had, forces the curvature to zero at the first point and
makes the curvature rate noisy). The lane path of a bag is this curve sampled
every ``point_spacing_m`` along x, as a camera driver publishes its cubic as a
``nav_msgs/Path``; :mod:`lat_planner.lane_geometry` reads such a path without
errors of its own.

Structure (fixed before calibration, from how lane cameras behave):

* Error coefficients. ``a0`` (m), ``a1`` (rad), ``2 a2`` (1/m, curvature
  error) and ``6 a3`` (1/m^2, curvature-rate error) are independent
  first-order Gauss-Markov processes (stationary, standard deviation
  ``*_std_*``, correlation time ``*_time_constant_s``), sampled at the frame
  rate. A camera tracks its lane with a filter over frames, so its error is
  carried over frames and renews as the road it is estimated from is
  replaced: the near field that fixes offset and heading (the first 10-20 m)
  within about a second at 50-100 km/h, the far field that fixes curvature and
  its rate (out to the view range, 50-100 m) within about two seconds. The
  offset's time constant is longer: it also carries the slowly varying
  camera pitch and roll (body motion on the suspension, seconds).
* View range. The lane is valid out to ``view_range_m`` (100 m: the far end of
  the range in which a forward camera resolves lane markings on a highway),
  and never farther than the point where the lane centre leaves the camera's
  horizontal field of view (``half_field_of_view_rad``, 25 degrees, a typical
  forward ADAS camera's 50 degrees): on a curve of radius R that is about
  ``0.9 R`` ahead (60 m at R = 70 m), the range-dependent validity of a camera
  on tight curves. The path starts at the vehicle (x = 0: a camera's cubic is
  expressed in the vehicle frame, its near end extrapolated a few metres from
  where the road first appears below the bonnet).
* Degraded episodes (worn markings, rain, glare, construction: the
  conditions in which a lane camera reports lower quality or a shorter view):
  a two-state Markov chain, mean durations ``mean_normal_duration_s`` (40 s)
  and ``mean_degraded_duration_s`` (4 s), so about 9 % of the time degraded;
  in a degraded episode the error coefficients are ``degraded_factor`` (3)
  times larger and the view is cut to ``degraded_view_range_m`` (45 m).

Levels. The four error amplitudes are the only levels calibrated (with the
yaw-rate noise of the synthetic odometry,
:class:`lat_sim.data.drives.OdometryNoiseModel`): once, on the paper-size
dataset, to the paper's own figures (the neutral weights of its procedure
against Table 1 and its optimised planner's mean absolute deviations;
EXPERIMENTS.md, "Calibration"). No public recording with camera lane
estimates was reachable to measure them (data/real/README.md). Calibrated
(normal view, 1 sigma): offset 0.04 m, heading 6.6 mrad, curvature 5.5e-5
1/m, curvature rate 1e-6 1/m^2 (the last not identified by the paper's
figures: kept at its prior). Fixed beforehand, from the camera's behaviour
above: the time constants (offset 2 s, heading 1 s, curvature and its rate
2 s), the view ranges (100 m, 45 m degraded), the field of view (50 degrees),
the episodes (40 s / 4 s, errors x3) and the 2 m point spacing. Every level
is a parameter of :class:`PerceptionErrorModel`.

The frame: the error cubic is expressed in the frame of the true centreline at
the vehicle (origin at the centreline point at the vehicle's arc length, x
along its heading). For synthetic drives that is the vehicle's own frame; for
real drives, whose true centreline is the smoothed driven path, it differs
from the recorded pose by the odometry's noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.polynomial.polynomial import polyval
from numpy.typing import ArrayLike, NDArray

from lat_sim.data.true_reference import CentreLine

# The centreline is looked at this far behind the vehicle (it is fitted as a graph).
_BEHIND_M = 5.0
# Shortest view a frame reports (a lane path needs a few points to be read).
_MIN_VIEW_M = 10.0
# The field-of-view limit is checked from this distance on (bearings are
# meaningless at the vehicle's reference point).
_FOV_FROM_M = 5.0


@dataclass(frozen=True)
class PerceptionErrorModel:
    """Parameters of the camera lane model (units in the names; module docstring).

    The four ``*_std_*`` are the stationary standard deviations of the error
    cubic's offset ``a0``, heading ``a1``, curvature ``2 a2`` and curvature
    rate (slope of the curvature along the lane) ``6 a3`` in normal conditions.
    """

    offset_std_m: float = 0.04
    heading_std_rad: float = 6.6e-3
    curvature_std_1pm: float = 5.5e-5
    curvature_slope_std_1pm2: float = 1e-6
    offset_time_constant_s: float = 2.0
    heading_time_constant_s: float = 1.0
    curvature_time_constant_s: float = 2.0
    curvature_slope_time_constant_s: float = 2.0
    view_range_m: float = 100.0
    half_field_of_view_rad: float = float(np.radians(25.0))
    point_spacing_m: float = 2.0
    degraded_factor: float = 3.0
    degraded_view_range_m: float = 45.0
    mean_normal_duration_s: float = 40.0
    mean_degraded_duration_s: float = 4.0

    @property
    def coefficient_std(self) -> NDArray[np.float64]:
        """Standard deviations of the cubic's coefficients a0, a1, a2, a3 (normal view)."""
        return np.array(
            [
                self.offset_std_m,
                self.heading_std_rad,
                self.curvature_std_1pm / 2.0,
                self.curvature_slope_std_1pm2 / 6.0,
            ]
        )

    @property
    def time_constants_s(self) -> NDArray[np.float64]:
        return np.array(
            [
                self.offset_time_constant_s,
                self.heading_time_constant_s,
                self.curvature_time_constant_s,
                self.curvature_slope_time_constant_s,
            ]
        )

    def exact(self) -> PerceptionErrorModel:
        """The same camera without coefficient errors (view ranges and episodes kept)."""
        from dataclasses import replace

        return replace(
            self,
            offset_std_m=0.0,
            heading_std_rad=0.0,
            curvature_std_1pm=0.0,
            curvature_slope_std_1pm2=0.0,
        )


class LaneEstimate(NamedTuple):
    """One estimated lane centre: points ordered along the lane, heading at each.

    ``error_cubic`` holds a0..a3 of the error ``e(x) = a0 + a1 x + a2 x^2 + a3 x^3``
    added to the true centreline in the frame (``origin_xy``, ``yaw_rad``).
    """

    points_xy: NDArray[np.float64]  # (P, 2), m
    headings_rad: NDArray[np.float64]  # (P,)
    degraded: bool
    error_cubic: NDArray[np.float64]  # (4,)
    origin_xy: NDArray[np.float64]  # (2,)
    yaw_rad: float
    view_range_m: float


def gauss_markov(
    rng: np.random.Generator,
    steps: int,
    std: NDArray[np.float64],
    time_constant_s: NDArray[np.float64],
    sample_time_s: float,
) -> NDArray[np.float64]:
    """Stationary first-order Gauss-Markov series sampled at ``sample_time_s``,
    shape (steps, len(std)): ``g_{k+1} = rho g_k + sqrt(1 - rho^2) std w_k``,
    ``rho = exp(-Ts / tau)``, standard normal ``w``."""
    rho = np.exp(-sample_time_s / np.asarray(time_constant_s, dtype=np.float64))
    innovation = np.asarray(std, dtype=np.float64) * np.sqrt(1.0 - rho**2)
    out = np.empty((steps, len(std)))
    if steps == 0:
        return out
    out[0] = rng.normal(0.0, 1.0, len(std)) * std
    for k in range(1, steps):
        out[k] = rho * out[k - 1] + rng.normal(0.0, 1.0, len(std)) * innovation
    return out


def degraded_episodes(
    rng: np.random.Generator, steps: int, sample_time_s: float, model: PerceptionErrorModel
) -> NDArray[np.bool_]:
    """The two-state Markov chain of degraded frames (starts in normal conditions)."""
    p_enter = 1.0 - np.exp(-sample_time_s / model.mean_normal_duration_s)
    p_leave = 1.0 - np.exp(-sample_time_s / model.mean_degraded_duration_s)
    draws = rng.random(steps)
    out = np.zeros(steps, dtype=bool)
    degraded = False
    for k in range(steps):
        degraded = bool(draws[k] < (1.0 - p_leave if degraded else p_enter))
        out[k] = degraded
    return out


class CentreInFrame(NamedTuple):
    """The true centreline near the vehicle as a graph y(x) in the frame at the vehicle."""

    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    heading_rad: NDArray[np.float64]  # relative to the frame
    origin_xy: NDArray[np.float64]
    yaw_rad: float


def centre_in_frame(centre: CentreLine, s0: float, length_m: float) -> CentreInFrame:
    """The polyline vertices of ``centre`` from ``_BEHIND_M`` behind ``s0`` to ``length_m``
    ahead, in the frame of the centreline at ``s0`` (beyond its end the line goes on
    straight, as :meth:`CentreLine.at`)."""
    lo, hi = s0 - _BEHIND_M, s0 + length_m
    first, last = np.searchsorted(centre.s_m, [lo, hi], side="right")
    # The vertices that bracket [lo, hi] (interpolating on them alone is the same).
    near = slice(max(int(first) - 1, 0), min(int(last) + 1, centre.s_m.shape[0]))
    local = CentreLine(centre.s_m[near], centre.xy_m[near], centre.heading_rad[near])
    s = np.unique(np.concatenate(([lo, s0], centre.s_m[first:last], [hi])))
    xy, heading = local.at(s)
    origins, yaws = local.at(np.array([s0]))
    origin, yaw = origins[0], float(yaws[0])
    tangent = np.array([np.cos(yaw), np.sin(yaw)])
    normal = np.array([-np.sin(yaw), np.cos(yaw)])
    rel = xy - origin
    x, y = rel @ tangent, rel @ normal
    # A graph over x only while x increases (a lane turning back is seen no farther).
    turning_back = np.flatnonzero(np.diff(x) <= 0.0)
    end = int(turning_back[0]) + 1 if turning_back.size else x.shape[0]
    return CentreInFrame(x[:end], y[:end], (heading - yaw)[:end], origin, yaw)


def visible_range_m(frame: CentreInFrame, range_m: float, half_fov_rad: float) -> float:
    """How far (in x) the centreline is seen: at most ``range_m``, up to where it leaves
    the horizontal field of view, and only while it is a graph over x."""
    x, y = frame.x_m, frame.y_m
    reach = min(range_m, float(x[-1]))
    check = x >= _FOV_FROM_M
    outside = check & (np.abs(np.arctan2(y, np.maximum(x, 1e-9))) > half_fov_rad)
    if np.any(outside):
        reach = min(reach, float(x[int(np.argmax(outside))]))
    return max(reach, _MIN_VIEW_M)


def lane_estimates(
    centre: CentreLine,
    vehicle_s_m: ArrayLike,
    sample_time_s: float,
    model: PerceptionErrorModel = PerceptionErrorModel(),
    seed: int = 0,
) -> list[LaneEstimate]:
    """One lane estimate per vehicle position ``vehicle_s_m`` (one per frame,
    frames ``sample_time_s`` apart), deterministic for a seed."""
    rng = np.random.default_rng(seed)
    s_vehicle = np.asarray(vehicle_s_m, dtype=np.float64)
    steps = s_vehicle.shape[0]
    degraded = degraded_episodes(rng, steps, sample_time_s, model)
    unit = gauss_markov(rng, steps, model.coefficient_std, model.time_constants_s, sample_time_s)
    estimates = []
    look = max(model.view_range_m, model.degraded_view_range_m) * 1.5 + 20.0
    for k, s0 in enumerate(s_vehicle):
        factor = model.degraded_factor if degraded[k] else 1.0
        a = factor * unit[k]
        frame = centre_in_frame(centre, float(s0), look)
        view = visible_range_m(
            frame,
            model.degraded_view_range_m if degraded[k] else model.view_range_m,
            model.half_field_of_view_rad,
        )
        x = np.arange(0.0, view + 1e-9, model.point_spacing_m)
        y = np.interp(x, frame.x_m, frame.y_m) + polyval(x, a)
        slope = np.tan(np.interp(x, frame.x_m, frame.heading_rad)) + polyval(
            x, np.array([a[1], 2.0 * a[2], 3.0 * a[3]])
        )
        tangent = np.array([np.cos(frame.yaw_rad), np.sin(frame.yaw_rad)])
        normal = np.array([-np.sin(frame.yaw_rad), np.cos(frame.yaw_rad)])
        points = frame.origin_xy + x[:, None] * tangent + y[:, None] * normal
        estimates.append(
            LaneEstimate(
                points,
                frame.yaw_rad + np.arctan(slope),
                bool(degraded[k]),
                a,
                frame.origin_xy,
                frame.yaw_rad,
                float(view),
            )
        )
    return estimates
