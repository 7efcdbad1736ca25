"""Reading a lane path: foot point, lateral offset and the reference ahead (design sections 3-4).

One reader for ``prepare`` (offline) and the planner node (online), importing no
ROS. Input: a lane path (``nav_msgs/Path`` points in ``odom``, ordered along the
lane, design section 3) and the vehicle frame (position and yaw in ``odom``).
Output: the foot of a point on the lane (its arc length and the signed lateral
offset ``d``, positive to the left of the lane: ``Delta_d`` of the reference
switch, paper eq. 8-9) and ``[theta_ref, kappa_ref, dkappa/ds]`` at arc lengths
along the lane (paper eq. 4 reads them at the planned positions; ``kappa_dot_ref``
is ``dkappa/ds`` times the planned speed).

Method. In the vehicle frame (x forward along the vehicle's yaw, y to the left)
a lane is the graph ``y(x)`` of its lateral offset, the form in which a lane
camera reports it (a cubic ``c0 + c1 x + c2 x^2 + c3 x^3``, design section 3).
``y(x)`` is fitted by least squares with a quintic spline (scipy
``make_lsq_spline``, interior knots about ``knot_spacing_m`` apart): local
polynomials joined with four continuous derivatives and no boundary
conditions, so there is no end effect at the first or last point (an
interpolating spline with natural ends forces ``dkappa/ds = 0`` there). A cubic
lies in that spline space, so a path sampled from a camera's cubic is read
exactly (to rounding); any other smooth curve is read to the fit's
approximation error: for clothoids up to 1/150 m sampled every metre, within
0.1 % of the signal's rms among the points and 0.5 % 5 m before the first
point (``test_lane_geometry`` measures it). The knot spacing sets the
resolution: a step in curvature rate (where a road's clothoid meets an arc)
is spread over about one knot interval either side, and finer knots follow
the point noise of a real estimate (on this project's perception lanes of
the comma drive, 5 m knots make kappa_dot_ref 3 times noisier from one step
to the next than 10 m). Heading, curvature and its slope follow from
``y', y'', y'''``:
``theta = yaw + atan y'``, ``kappa = y'' / g^(3/2)`` and
``dkappa/ds = (y''' / g^(3/2) - 3 y' y''^2 / g^(5/2)) / g^(1/2)`` with
``g = 1 + y'^2``. Arc lengths are integrated along the fitted curve
(Gauss-Legendre) from the first lane point, and a point's foot is found by
Newton's method on the fitted curve, not on the polyline (whose chords cut the
curve by ``kappa h^2 / 8``, 3 mm at 1/150 m and 2 m spacing).

Only positions are read; the poses' orientations are not. The positions are
the path's geometry and fix the heading (from points sampled every 1-2 m the
fit recovers it to 1e-8 rad), while a ``nav_msgs/Path`` orientation is often
left at identity or set from finite differences by the producer, and heading
and position data that disagree (the perception model of this project, for
example, adds the offset's slope to the road heading without the
``1 - kappa d`` factor) would pull a joint fit off both.

Continuation (where a lane path ends before the arc lengths asked for):

* before the first point, for at most ``max_backward_m``: the first piece of
  the fit, continued (for a camera's lane, its cubic). A camera's lane starts
  at or ahead of the vehicle (a windscreen camera sees the road from a few
  metres ahead of the bumper, the vehicle's reference point is behind it).
  Over those few metres the quintic piece stays accurate for any smooth
  curve; a cubic fitted there would miss a clothoid's curvature rate by
  10 % 5 m back at 1/150 m (a cubic's curvature rate carries
  ``-3 y' kappa^2``, a clothoid's does not);
* beyond the last point, for at most ``max_continuation_m``: the cubic fitted
  by least squares to the last ``continuation_fit_m`` of the path, in the
  vehicle frame. A camera's cubic is its estimate beyond its view range too,
  and a cubic, unlike the quintic pieces, extrapolates stably (on this
  project's noisy perception lanes, the Taylor cubic of the fit's end varies
  8 times more in ``dkappa/ds`` from one lane to the next). It is not forced
  to meet the fit's end: for a camera's lane both are the same cubic; for
  other curves the step is the cubic's misfit of the path's end (a clothoid
  is a cubic in no frame: at 1/150 m, up to 1 mrad and 3e-4 1/m). The
  default 50 m covers the 3 s horizon at 110 km/h (92 m) from a degraded
  45 m view (47 m beyond it); farther, a short view would stand for most of
  a horizon.

Arc lengths outside those limits are reported as not valid (NaN values).

What is read of a path, and what is refused (each refusal a
:class:`LaneGeometryError` whose ``reason`` says why, so that callers can drop the
estimate and count it):

* a path whose points stop advancing along the vehicle's heading with a smooth
  turn (a lane turning by more than 90 degrees from the vehicle's heading within
  its view: an on-ramp, a hairpin) is read up to where its chords turn by more
  than ``MAX_PART_HEADING_RAD`` (45 degrees) from the vehicle's heading
  (``LanePath.read_in_part``) and continued beyond as beyond any path's end. A
  path that advances all along is read whole, as it always was;
* refused: fewer than ``min_points`` distinct points (``too_few_points``), or
  fewer before the path turns back (``turns_back``); a point that is not finite
  (``not_finite``); a point that steps back with a turn of more than
  ``MAX_POINT_TURN_RAD`` between the chords on either side of it (``out_of_order``:
  no road turns so sharply between two samples, the points are out of order or
  reversed); a foot that Newton's method does not find (``no_foot``, from
  :meth:`LanePath.foot`).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PPoly, make_lsq_spline

from lat_planner.errors import PlannerError

__all__ = [
    "MAX_POINT_TURN_RAD",
    "Foot",
    "LaneGeometryError",
    "LanePath",
    "LaneReaderOptions",
    "LaneReference",
    "read_lane",
]

SPLINE_DEGREE = 5
CONTINUATION_DEGREE = 3
# Points closer than this are one point (paths often repeat their first pose).
DUPLICATE_POINT_M = 1e-6
# Spacing of the arc-length table where the lane is continued beyond its points.
_TABLE_STEP_M = 2.0
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)
# From the chordal guess (within kappa h^2 / 8 of it, 2 mm), one Newton step on the
# arc length reaches 1e-8 m (the error squares, times kappa).
_NEWTON_STEPS = 1
_FOOT_MAX_STEPS = 20
_FOOT_TOLERANCE_M = 1e-10
# A step back after a turn of more than this between the chords either side of a point is
# a point out of order, not a lane turning back: a lane sampled every metre or two turns by
# 2 / R rad per point, 8 degrees at R = 15 m; 60 degrees is a 2 m radius at 2 m spacing.
MAX_POINT_TURN_RAD = math.pi / 3
# Of a lane that turns back, the part read: up to where its chords turn by more than this
# from the vehicle's heading. Near 90 degrees y(x) is steep, and the fit of the steep end
# spoils the whole path (a 15 m circle read to 85 degrees: kappa off by 7x at its start);
# read to 45 degrees, circles of 15 m and 50 m radius come out within 30 % in kappa and
# 0.025 rad in heading, the worst at the last point (test_lane_geometry).
MAX_PART_HEADING_RAD = math.pi / 4


class LaneGeometryError(PlannerError, ValueError):
    """A lane path cannot be read: too few points, out of order, not finite, bad options.

    Attributes:
        reason: why, as a short key (module docstring): ``too_few_points``,
            ``turns_back``, ``not_finite``, ``out_of_order``, ``no_foot``, ``shape``
            (not a (P, 2) array or a bad vehicle frame) or ``options``.
    """

    def __init__(self, message: str, reason: str = "options") -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class LaneReaderOptions:
    """How a lane path is fitted and how far it is continued (units in the names).

    Attributes:
        knot_spacing_m: distance of the quintic spline's interior knots along x (10 m:
            the resolution of the fit, see the module docstring).
        min_points: fewest distinct points a lane path must have (a cubic needs 4).
        max_backward_m: how far before its first point a lane is continued (10 m:
            a camera's lane starts a few metres ahead of the vehicle's reference point).
        continuation_fit_m: length of the path's end to which the forward cubic is fitted.
        max_continuation_m: how far beyond its last point a lane is continued (50 m: the
            3 s horizon at 110 km/h from a degraded 45 m view, see the module docstring).
    """

    knot_spacing_m: float = 10.0
    min_points: int = 4
    max_backward_m: float = 10.0
    continuation_fit_m: float = 30.0
    max_continuation_m: float = 50.0

    def __post_init__(self) -> None:
        lengths = {
            "knot_spacing_m": self.knot_spacing_m,
            "max_backward_m": self.max_backward_m,
            "continuation_fit_m": self.continuation_fit_m,
            "max_continuation_m": self.max_continuation_m,
        }
        checks = [
            (f"{name} must be finite, got {value}", math.isfinite(value))
            for name, value in lengths.items()
        ] + [
            (f"knot_spacing_m must be > 0, got {self.knot_spacing_m}", self.knot_spacing_m > 0),
            (
                f"min_points must be >= {CONTINUATION_DEGREE + 1}, got {self.min_points}",
                self.min_points >= CONTINUATION_DEGREE + 1,
            ),
            (f"max_backward_m must be >= 0, got {self.max_backward_m}", self.max_backward_m >= 0),
            (
                f"continuation_fit_m must be > 0, got {self.continuation_fit_m}",
                self.continuation_fit_m > 0,
            ),
            (
                f"max_continuation_m must be >= 0, got {self.max_continuation_m}",
                self.max_continuation_m >= 0,
            ),
        ]
        for message, ok in checks:
            if not ok:
                raise LaneGeometryError(f"lane reader options: {message}", "options")


class Foot(NamedTuple):
    """The foot of a point on a lane.

    Attributes:
        offset_m: signed lateral offset of the point from the lane, m, positive to the left.
        arc_length_m: arc length of the foot from the lane's first point, m (< 0 before it).
    """

    offset_m: float
    arc_length_m: float


class LaneReference(NamedTuple):
    """The lane's reference at arc lengths (arrays of the arc lengths' shape).

    Attributes:
        heading_rad: theta_ref, lane heading in the path's frame, rad.
        curvature_1pm: kappa_ref, 1/m (positive to the left).
        curvature_slope_1pm2: dkappa/ds, 1/m^2.
        outside_m: how far each arc length lies beyond the last point (> 0) or
            before the first (< 0), 0 among the points, m.
        valid: within the continuation limits; where not, the values are NaN.
    """

    heading_rad: NDArray[np.float64]
    curvature_1pm: NDArray[np.float64]
    curvature_slope_1pm2: NDArray[np.float64]
    outside_m: NDArray[np.float64]
    valid: NDArray[np.bool_]


class LanePath:
    """A lane path fitted in a vehicle frame; build it with :func:`read_lane`.

    The fitted lane is one piecewise polynomial ``y(x)`` (scipy ``PPoly``): the
    quintic spline's pieces over the points, its first piece continued before
    them and the continuation cubic as a last piece after them.

    Attributes:
        length_m: arc length of the fitted lane from its first to its last point read, m.
        read_in_part: the path turns back, and only its points up to there were read
            (module docstring).
    """

    def __init__(
        self,
        origin_xy: NDArray[np.float64],
        yaw_rad: float,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        options: LaneReaderOptions,
        read_in_part: bool = False,
    ) -> None:
        self.read_in_part = read_in_part
        self._origin = origin_xy
        self._yaw = yaw_rad
        self._rotation = _rotation(yaw_rad)
        self._options = options
        degree = min(SPLINE_DEGREE, x.size - 1)
        # Interior knots at quantiles of x: every knot interval holds points
        # (Schoenberg-Whitney), with at least one point per coefficient.
        span = float(x[-1] - x[0])
        intervals = max(1, min(round(span / options.knot_spacing_m), x.size - degree))
        inner = np.interp(*_knot_quantiles(x.size, intervals), x)
        knots = np.concatenate(([x[0]] * (degree + 1), inner, [x[-1]] * (degree + 1)))
        # x, y finite (read_lane checks them), so are the knots: no second check
        spline = PPoly.from_spline(make_lsq_spline(x, y, knots, k=degree, check_finite=False))
        end = x >= x[-1] - options.continuation_fit_m
        end[-(CONTINUATION_DEGREE + 1) :] = True
        # polyfit scales its columns, so powers of (x - x_last) up to 30^3 are harmless.
        around_end = _polyfit(x[end] - x[-1], y[end], CONTINUATION_DEGREE)
        spline_c = spline.c
        piece = np.zeros((spline_c.shape[0], 1))
        piece[-around_end.size :, 0] = around_end[::-1]  # PPoly: highest power first
        ahead = x[-1] + max(options.max_continuation_m, 1.0)
        # spline.extend(piece, [ahead]), without its checks: the same arrays
        curve = PPoly.construct_fast(
            np.concatenate((spline_c, piece), axis=1), np.append(spline.x, ahead)
        )
        self._curve = curve
        # The same pieces as Python floats, for the scalar Newton steps of foot().
        self._breaks = curve.x.tolist()
        self._pieces = curve.c.T.tolist()  # per interval, highest power first
        # Arc length from the first point: Gauss-Legendre between table nodes
        # (the points, and nodes every _TABLE_STEP_M where the lane is continued).
        back = np.linspace(
            x[0] - options.max_backward_m,
            x[0],
            max(2, math.ceil(options.max_backward_m / _TABLE_STEP_M) + 1),
        )
        forward = np.linspace(x[-1], ahead, max(2, math.ceil((ahead - x[-1]) / _TABLE_STEP_M) + 1))
        self._nodes = np.concatenate((back[:-1], x, forward[1:]))
        arc = np.concatenate(([0.0], np.cumsum(self._arc(self._nodes[:-1], self._nodes[1:]))))
        self._node_arcs = arc - arc[back.size - 1]
        self.length_m = float(self._node_arcs[back.size - 1 + x.size - 1])

    def _arc(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """Arc length of the fitted lane from x = a to x = b, elementwise (Gauss-Legendre)."""
        middle, half = (a + b) / 2, (b - a) / 2
        slope = self._curve(middle[..., None] + half[..., None] * _GAUSS_X, 1)
        arc: NDArray[np.float64] = half * np.sum(_GAUSS_W * np.sqrt(1.0 + slope**2), axis=-1)
        return arc

    def _arc_at(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        j = np.clip(np.searchsorted(self._nodes, x, side="right") - 1, 0, self._nodes.size - 2)
        arc: NDArray[np.float64] = self._node_arcs[j] + self._arc(self._nodes[j], x)
        return arc

    def _x_at(self, arc: NDArray[np.float64]) -> NDArray[np.float64]:
        """x at arc lengths ``arc``: Newton's method on the arc from the chordal guess."""
        x: NDArray[np.float64] = np.interp(arc, self._node_arcs, self._nodes)
        for _ in range(_NEWTON_STEPS):
            x = x - (self._arc_at(x) - arc) / np.sqrt(1.0 + self._curve(x, 1) ** 2)
        return x

    def _local(self, x: float) -> tuple[float, float, float]:
        """``y, y', y''`` of the fitted lane at a scalar x with PPoly's own arithmetic (its
        interval, the first and last continued, and its sums of powers, lowest first), so
        the values are PPoly's to the bit, without its per-call overhead."""
        breaks = self._breaks
        if x < breaks[0]:
            j = 0
        elif x >= breaks[-1]:
            j = len(breaks) - 2
        elif x != x:  # NaN
            return math.nan, math.nan, math.nan
        else:
            j = bisect_right(breaks, x) - 1
        c = self._pieces[j]
        s = x - breaks[j]
        top = len(c) - 1
        powers = [1.0]
        for _ in range(top):
            powers.append(powers[-1] * s)
        y = y1 = y2 = 0.0
        for kp in range(top + 1):
            y = y + c[top - kp] * powers[kp] * 1.0
        for kp in range(1, top + 1):
            y1 = y1 + c[top - kp] * powers[kp - 1] * float(kp)
        for kp in range(2, top + 1):
            y2 = y2 + c[top - kp] * powers[kp - 2] * float(kp * (kp - 1))
        return y, y1, y2

    def to_vehicle_frame(self, point_xy: ArrayLike) -> NDArray[np.float64]:
        """A point of the path's frame (``odom``) in the vehicle frame."""
        return (np.asarray(point_xy, dtype=np.float64) - self._origin) @ self._rotation

    def foot(self, point_xy: ArrayLike) -> Foot:
        """The foot of ``point_xy`` (in the path's frame) on the lane and its signed offset.

        The foot is the nearest point of the fitted curve, continued beyond
        the path's ends as the module docstring says (its arc length then is
        negative or beyond :attr:`length_m`).
        """
        p = self.to_vehicle_frame(point_xy)
        if p.shape != (2,) or not np.isfinite(p).all():
            raise LaneGeometryError(
                f"point must be 2 finite coordinates, got {point_xy!r}", "shape"
            )
        # Newton's method on (curve(x) - point) . (1, y'(x)) = 0 from the point's own x
        # (a lane is a graph over x, so that is within |d sin(angle)| of the foot).
        px, py = float(p[0]), float(p[1])
        xf = px
        for _ in range(_FOOT_MAX_STEPS):
            y, y1, y2 = self._local(xf)
            step = ((xf - px) + (y - py) * y1) / (1.0 + y1**2 + (y - py) * y2)
            xf -= step
            if abs(step) <= _FOOT_TOLERANCE_M:
                break
        else:
            raise LaneGeometryError(
                f"no foot on the lane for point {np.asarray(point_xy).tolist()}: Newton's "
                f"method did not converge in {_FOOT_MAX_STEPS} steps (last step {step:.3g} m)",
                "no_foot",
            )
        y, slope, _ = self._local(xf)
        normal = np.array([-slope, 1.0]) / math.hypot(slope, 1.0)  # left of the lane
        offset = float((p - (xf, y)) @ normal)
        return Foot(offset, float(self._arc_at(np.array(xf))))

    def position(self, arc_length_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points (..., 2) of the fitted lane in the path's frame and its headings (rad) at
        arc lengths from the first lane point (continued as :meth:`reference` is; not
        limited: callers check :meth:`reference`'s ``valid``)."""
        arc = np.asarray(arc_length_m, dtype=np.float64)
        x = self._x_at(arc)
        local = np.stack([x, self._curve(x)], axis=-1)
        return self._origin + local @ self._rotation.T, self._yaw + np.arctan(self._curve(x, 1))

    def reference(self, arc_length_m: ArrayLike) -> LaneReference:
        """theta_ref, kappa_ref and dkappa/ds at arc lengths from the first lane point."""
        arc = np.asarray(arc_length_m, dtype=np.float64)
        outside = np.where(arc > self.length_m, arc - self.length_m, np.minimum(arc, 0.0))
        valid = (
            np.isfinite(arc)
            & (arc >= -self._options.max_backward_m)
            & (outside <= self._options.max_continuation_m)
        )
        everywhere = bool(valid.all())  # the usual case: nothing to blank out
        x = self._x_at(arc if everywhere else np.where(valid, arc, 0.0))
        y1, y2, y3 = (self._curve(x, m) for m in (1, 2, 3))
        g = 1.0 + y1**2
        g_15 = g**1.5
        heading = self._yaw + np.arctan(y1)
        curvature = y2 / g_15
        slope = (y3 / g_15 - 3.0 * y1 * y2**2 / g**2.5) / np.sqrt(g)
        if everywhere:
            return LaneReference(heading, curvature, slope, outside, valid)
        return LaneReference(
            np.where(valid, heading, np.nan),
            np.where(valid, curvature, np.nan),
            np.where(valid, slope, np.nan),
            outside,
            valid,
        )


_KNOT_QUANTILES: dict[tuple[int, int], tuple[NDArray[np.float64], NDArray[np.int64]]] = {}


def _knot_quantiles(size: int, intervals: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Where the interior knots lie among ``size`` points (fractional indices) and the
    indices: ``np.interp``'s first two arguments, kept per (size, intervals)."""
    key = (size, intervals)
    kept = _KNOT_QUANTILES.get(key)
    if kept is None:
        if len(_KNOT_QUANTILES) > 1024:
            _KNOT_QUANTILES.clear()
        kept = (np.linspace(0, size - 1, intervals + 1)[1:-1], np.arange(size))
        for array in kept:
            array.flags.writeable = False
        _KNOT_QUANTILES[key] = kept
    return kept


def _polyfit(x: NDArray[np.float64], y: NDArray[np.float64], degree: int) -> NDArray[np.float64]:
    """``numpy.polynomial.polynomial.polyfit(x, y, degree)`` (lowest power first) in its own
    steps (Vandermonde rows, column scaling, ``lstsq`` with its rcond), without its
    argument checks: the same floats."""
    van = np.empty((degree + 1, x.size))
    van[0] = x * 0 + 1
    van[1] = x
    for i in range(2, degree + 1):
        van[i] = van[i - 1] * x
    scale = np.sqrt(np.square(van).sum(1))
    scale[scale == 0] = 1
    c = np.linalg.lstsq(van.T / scale, y, x.size * np.finfo(np.float64).eps)[0]
    coefficients: NDArray[np.float64] = c / scale
    return coefficients


def _rotation(yaw_rad: float) -> NDArray[np.float64]:
    """Columns: the vehicle frame's x and y axes in the path's frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])


def read_lane(
    points_xy: ArrayLike,
    origin_xy: ArrayLike,
    yaw_rad: float,
    options: LaneReaderOptions = LaneReaderOptions(),
) -> LanePath:
    """Fit a lane path (P, 2 points in ``odom``, ordered along the lane) in the vehicle frame
    at ``origin_xy`` with heading ``yaw_rad`` (rad, in ``odom``).

    A path that turns back smoothly (by more than 90 degrees from the vehicle's heading)
    is read up to its last point ahead of the one before (module docstring).

    Raises LaneGeometryError (its ``reason``: module docstring) for fewer than
    ``options.min_points`` distinct points (also before the path turns back), non-finite
    values, or points out of order or reversed.
    """
    points = np.asarray(points_xy, dtype=np.float64)
    origin = np.asarray(origin_xy, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise LaneGeometryError(f"lane points must have shape (P, 2), got {points.shape}", "shape")
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise LaneGeometryError(
            f"lane point {bad[0]} is not finite: {points[bad[0]].tolist()}", "not_finite"
        )
    if origin.shape != (2,) or not np.isfinite(origin).all() or not math.isfinite(yaw_rad):
        raise LaneGeometryError(
            f"vehicle frame must be a finite position (2,) and yaw, got {origin_xy!r}, {yaw_rad!r}",
            "shape",
        )
    index = np.arange(points.shape[0])
    if points.shape[0]:
        step = np.hypot(*np.diff(points, axis=0).T)
        keep = np.concatenate(([True], step > DUPLICATE_POINT_M))
        points, index = points[keep], index[keep]
    if points.shape[0] < options.min_points:
        raise LaneGeometryError(
            f"lane path has {points.shape[0]} distinct point(s), "
            f"needs at least {options.min_points}",
            "too_few_points",
        )
    local = (points - origin) @ _rotation(yaw_rad)
    advance = np.diff(local[:, 0])
    back = np.flatnonzero(advance <= 0.0)
    if back.size:
        j = int(back[0])
        where = (
            f"lane point {index[j + 1]} does not lie ahead of point {index[j]} along the "
            f"vehicle heading {yaw_rad:.4f} rad (moves {advance[j]:+.3f} m)"
        )
        if j == 0 or _turn_rad(local[j - 1], local[j], local[j + 1]) > MAX_POINT_TURN_RAD:
            raise LaneGeometryError(
                f"{where}: points out of order or reversed (a turn of more than "
                f"{math.degrees(MAX_POINT_TURN_RAD):.0f} degrees between two chords)",
                "out_of_order",
            )
        # The lane turns by more than 90 degrees from the vehicle's heading: its part up
        # to where it turns by MAX_PART_HEADING_RAD is read (the constant says why).
        chords = np.diff(local[: j + 1], axis=0)
        steep = np.abs(np.arctan2(chords[:, 1], chords[:, 0])) > MAX_PART_HEADING_RAD
        read = int(np.argmax(steep)) + 1 if steep.any() else j + 1
        if read < options.min_points:
            raise LaneGeometryError(
                f"{where}: the lane turns back, and {read} distinct point(s) lie within "
                f"{math.degrees(MAX_PART_HEADING_RAD):.0f} degrees of the vehicle heading, "
                f"too few to read (needs {options.min_points})",
                "turns_back",
            )
        return LanePath(origin, float(yaw_rad), local[:read, 0], local[:read, 1], options, True)
    return LanePath(origin, float(yaw_rad), local[:, 0], local[:, 1], options)


def _turn_rad(
    before: NDArray[np.float64], at: NDArray[np.float64], after: NDArray[np.float64]
) -> float:
    """The angle (rad, in [0, pi]) between the chords ``before -> at`` and ``at -> after``."""
    a, b = at - before, after - at
    return abs(math.atan2(float(a[0] * b[1] - a[1] * b[0]), float(a @ b)))
