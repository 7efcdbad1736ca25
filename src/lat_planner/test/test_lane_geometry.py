"""The lane reader against paths sampled from known curves (exact geometry).

Cubics ``y = c0 + c1 x + c2 x^2 + c3 x^3`` in a vehicle frame rotated and
translated into ``odom`` (a lane camera's output) and clothoids (exact
Fresnel geometry), sampled every 1 m from 5 m behind, at, or 5 m ahead of
the vehicle to a view range of 60-100 m; the reference is compared with the
exact heading, curvature and curvature rate at the planned positions of
tau = 0, 10, 20, 30 (Ts = 0.1 s, 25 m/s).

Measured here (largest error in a group of 6 cases, in % of the exact value's
rms over all 36 cases at that tau; theta relative to the vehicle heading;
kappa_dot = dkappa/ds * 25 m/s):

========  =====  ==================  ==================  ==================  ==================
family    start  tau=0 th/ka/kd      tau=10              tau=20              tau=30
========  =====  ==================  ==================  ==================  ==================
cubic      -5 m  5e-11/2e-10/7e-9    3e-11/4e-11/1e-9    2e-11/2e-11/3e-9    1e-9/7e-10/5e-9
cubic       0 m  3e-10/1e-9/6e-8     7e-12/3e-11/2e-9    2e-11/6e-11/4e-9    1e-10/7e-11/3e-9
cubic      +5 m  5e-9/8e-9/2e-7      1e-11/5e-11/4e-9    7e-11/2e-11/4e-9    2e-11/1e-10/2e-9
clothoid   -5 m  3e-5/2e-4/0.007     1e-5/2e-4/0.015     2e-5/2e-4/0.041     3e-5/6e-4/0.085
clothoid    0 m  2e-4/6e-4/0.007     3e-6/1e-4/0.001     1e-6/2e-4/0.002     3e-6/3e-4/0.011
clothoid   +5 m  0.002/0.009/0.54    2e-5/2e-4/0.017     2e-5/5e-5/0.039     2e-5/9e-4/0.053
========  =====  ==================  ==================  ==================  ==================

The largest, kappa_dot of a clothoid 5 m before its first point (where the
fit's first piece is continued), is 0.5 %. Cubics viewed 60 m are read
beyond their view exactly (the continuation is their cubic). A clothoid is a
cubic in no frame, so beyond its last point it is continued as the fitted
cubic, not as a clothoid (checked by its own test): viewed 60 m at up to
1/150 m, its kappa_dot at tau = 30 (15-20 m beyond) is then off by up to
90 % of the rms (kappa 13 %), at up to 1/500 m by 2 % (kappa 0.3 %); so the
clothoid cases here are viewed 80-100 m.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from lat_planner.lane_geometry import LaneGeometryError, LaneReaderOptions, read_lane
from numpy.polynomial import Polynomial
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import fresnel

SPEED_MPS = 25.0
SAMPLE_TIME_S = 0.1
TAUS = (0, 10, 20, 30)
AHEAD_M = SPEED_MPS * SAMPLE_TIME_S * np.array(TAUS, dtype=float)
STARTS_M = (-5.0, 0.0, 5.0)
MAX_CURVATURE_1PM = 1 / 150
TOLERANCE = 0.01  # of the exact value's rms over the cases, at each tau
KAPPA_DOT_FLOOR = 1e-7  # 1/(m s)
CASES_PER_GROUP = 6


def rotation(yaw: float) -> np.ndarray:
    return np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])


@dataclass
class Case:
    family: str
    start_m: float
    points: np.ndarray  # (P, 2) in odom
    vehicle_xy: np.ndarray
    vehicle_yaw: float
    offset_m: float  # exact d of the vehicle from the lane
    reference: np.ndarray  # exact (4, 3): theta, kappa, dkappa/ds at AHEAD_M from the foot


class CameraCubic:
    """y(x) in the vehicle frame (vehicle at its origin, heading along x), placed in odom."""

    def __init__(self, coefficients: np.ndarray, yaw: float, origin: np.ndarray) -> None:
        self.y = Polynomial(coefficients)
        self.yaw, self.origin = yaw, origin

    def to_odom(self, x: np.ndarray) -> np.ndarray:
        return self.origin + np.column_stack([x, self.y(x)]) @ rotation(self.yaw).T

    def arc(self, a: float, b: float) -> float:
        slope = self.y.deriv()
        return quad(lambda x: math.hypot(1.0, slope(x)), a, b, epsabs=1e-13, epsrel=1e-13)[0]

    def foot_x(self, point: np.ndarray) -> float:
        """x of the foot of a vehicle-frame point."""
        slope = self.y.deriv()
        return brentq(lambda x: (x - point[0]) + (self.y(x) - point[1]) * slope(x), -30, 30)

    def reference_at(self, x: float) -> tuple[float, float, float]:
        y1, y2, y3 = (float(self.y.deriv(m)(x)) for m in (1, 2, 3))
        g = 1.0 + y1**2
        dkappa_dx = y3 / g**1.5 - 3.0 * y1 * y2**2 / g**2.5
        return self.yaw + math.atan(y1), y2 / g**1.5, dkappa_dx / math.sqrt(g)

    def offset(self, point: np.ndarray) -> tuple[float, float]:
        """(d, x of the foot) of a vehicle-frame point, d positive to the left."""
        xf = self.foot_x(point)
        slope = float(self.y.deriv()(xf))
        normal = np.array([-slope, 1.0]) / math.hypot(1.0, slope)
        return float((point - (xf, self.y(xf))) @ normal), xf

    def x_at(self, x_from: float, arc: float) -> float:
        return brentq(lambda x: self.arc(x_from, x) - arc, x_from - 1.0, x_from + arc + 1.0)


class Clothoid:
    """theta(s) = theta0 + kappa0 s + rate s^2 / 2 through ``origin`` at s = 0 (Fresnel)."""

    def __init__(self, theta0: float, kappa0: float, rate: float, origin: np.ndarray) -> None:
        self.theta0, self.kappa0, self.rate, self.origin = theta0, kappa0, rate, origin

    def xy(self, s: np.ndarray) -> np.ndarray:
        # theta = phi + rate (s + kappa0 / rate)^2 / 2: a Fresnel integral in t.
        scale = math.sqrt(math.pi / abs(self.rate))
        shift = self.kappa0 / self.rate
        phi = self.theta0 - self.kappa0**2 / (2.0 * self.rate)
        sine, cosine = fresnel((np.asarray(s) + shift) / scale)
        sine0, cosine0 = fresnel(shift / scale)
        z = scale * ((cosine - cosine0) + 1j * np.sign(self.rate) * (sine - sine0))
        z = z * np.exp(1j * phi)
        return self.origin + np.column_stack([z.real, z.imag])

    def heading(self, s: np.ndarray) -> np.ndarray:
        return self.theta0 + self.kappa0 * s + self.rate * s**2 / 2

    def normal(self, s: float) -> np.ndarray:
        h = float(self.heading(np.array(s)))
        return np.array([-math.sin(h), math.cos(h)])


def curvature_and_rate(rng: np.random.Generator) -> tuple[float, float]:
    """Camera-like: |kappa| <= 1/150 m over 120 m, |dkappa/ds| in 1e-5..1e-4 1/m^2."""
    kappa = float(rng.uniform(-1.0, 1.0)) * MAX_CURVATURE_1PM
    rate = float(rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-5.0, -4.0))
    room = (math.copysign(MAX_CURVATURE_1PM, rate) - kappa) / 120.0
    return kappa, rate if abs(rate) <= abs(room) else room


def cubic_case(rng: np.random.Generator, start: float, view: float) -> Case:
    kappa, rate = curvature_and_rate(rng)
    coefficients = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.03, 0.03), kappa / 2, rate / 6])
    yaw, origin = float(rng.uniform(-math.pi, math.pi)), rng.uniform(-2000.0, 2000.0, 2)
    cubic = CameraCubic(coefficients, yaw, origin)
    offset, xf = cubic.offset(np.zeros(2))
    reference = [cubic.reference_at(cubic.x_at(xf, a)) for a in AHEAD_M]
    points = cubic.to_odom(np.arange(start, view + 1e-9, 1.0))
    return Case("cubic", start, points, origin, yaw, offset, np.array(reference))


def clothoid_case(rng: np.random.Generator, start: float, view: float) -> Case:
    kappa, rate = curvature_and_rate(rng)
    theta0, origin = float(rng.uniform(-math.pi, math.pi)), rng.uniform(-2000.0, 2000.0, 2)
    clothoid = Clothoid(theta0, kappa, rate, origin)
    offset = float(rng.uniform(-0.8, 0.8))
    vehicle = origin + offset * clothoid.normal(0.0)  # foot at s = 0
    yaw = theta0 + float(rng.uniform(-0.03, 0.03))
    reference = np.column_stack(
        [clothoid.heading(AHEAD_M), kappa + rate * AHEAD_M, np.full(AHEAD_M.size, rate)]
    )
    points = clothoid.xy(np.arange(start, view + 1e-9, 1.0))
    return Case("clothoid", start, points, vehicle, yaw, offset, reference)


def read(case: Case) -> tuple[float, np.ndarray]:
    lane = read_lane(case.points, case.vehicle_xy, case.vehicle_yaw)
    foot = lane.foot(case.vehicle_xy)
    got = lane.reference(foot.arc_length_m + AHEAD_M)
    assert got.valid.all()
    return foot.offset_m, np.column_stack(
        [got.heading_rad, got.curvature_1pm, got.curvature_slope_1pm2]
    )


@pytest.fixture(scope="module")
def cases() -> list[Case]:
    rng = np.random.default_rng(2025)
    made = []
    for start in STARTS_M:
        for i in range(CASES_PER_GROUP):
            made.append(cubic_case(rng, start, (60.0, 80.0, 100.0)[i % 3]))
            # Views from 80 m: the horizon's 75 m stay on the clothoid's points
            # (beyond them the reader continues a cubic, not a clothoid).
            made.append(clothoid_case(rng, start, (80.0, 100.0)[i % 2]))
    return made


@pytest.fixture(scope="module")
def errors(cases: list[Case]) -> dict[str, np.ndarray]:
    """Errors (cases, tau, 3) and the exact values' rms (tau, 3), kappa_dot = dkappa/ds v."""
    to_rate = np.array([1.0, 1.0, SPEED_MPS])
    exact = np.array([c.reference for c in cases]) * to_rate
    got = np.array([read(c)[1] for c in cases]) * to_rate
    relative = exact.copy()
    relative[:, :, 0] -= np.array([c.vehicle_yaw for c in cases])[:, None]
    return {"error": got - exact, "rms": np.sqrt(np.mean(relative**2, axis=0))}


@pytest.mark.parametrize("start", STARTS_M)
@pytest.mark.parametrize("family", ["cubic", "clothoid"])
def test_reference_is_recovered_at_every_look_ahead(
    cases: list[Case], errors: dict[str, np.ndarray], family: str, start: float
) -> None:
    """<= 1 % of the exact rms at each tau (theta relative to the vehicle heading, since
    the rms of the absolute heading grows with the frame's rotation)."""
    group = np.array([c.family == family and c.start_m == start for c in cases])
    worst = np.max(np.abs(errors["error"][group]), axis=0)  # (tau, 3)
    allowed = TOLERANCE * errors["rms"]
    allowed[:, 2] = np.maximum(allowed[:, 2], KAPPA_DOT_FLOOR)
    assert np.all(worst <= allowed), (
        f"% of rms (rows tau {TAUS}; theta, kappa, kappa_dot):\n"
        f"{np.array2string(100 * worst / errors['rms'], precision=3)}"
    )


def test_camera_cubics_are_read_exactly(cases: list[Case], errors: dict[str, np.ndarray]) -> None:
    """A cubic lies in the fit's space: what is left is rounding (and the exact reference's
    quadrature), also where the horizon reaches beyond a 60 m view."""
    group = np.array([c.family == "cubic" for c in cases])
    assert np.max(np.abs(errors["error"][group]) / errors["rms"]) < 1e-7


def test_offset_of_the_vehicle_is_exact(cases: list[Case]) -> None:
    """d of the vehicle (up to 0.8 m off the lane), also 5 m before the first point."""
    worst = max(abs(read(c)[0] - c.offset_m) for c in cases)
    assert worst < 2e-6


@pytest.mark.parametrize("arc_m", [-8.0, -2.0, 0.0, 0.4, 37.3, 59.5])
@pytest.mark.parametrize("offset_m", [-2.0, -0.3, 0.5, 1.7])
def test_offset_points_give_their_offset_and_foot(arc_m: float, offset_m: float) -> None:
    """Points on the normals of a clothoid (1/200 m, 5e-5 1/m^2) sampled every 2 m from 0
    to 60 m: d to 10 um (measured: 3e-6 m at 8 m before the first point, 1e-7 m among the
    points), the foot to 10 um."""
    clothoid = Clothoid(2.8, 1 / 200, 5e-5, np.array([350.0, -120.0]))
    lane = read_lane(clothoid.xy(np.arange(0.0, 60.5, 2.0)), clothoid.xy(0.0)[0], 2.8)
    point = clothoid.xy(arc_m)[0] + offset_m * clothoid.normal(arc_m)
    foot = lane.foot(point)
    assert foot.offset_m == pytest.approx(offset_m, abs=1e-5)
    assert foot.arc_length_m == pytest.approx(arc_m, abs=1e-5)


def test_lane_is_continued_as_the_cubic_fitted_to_its_end() -> None:
    """Beyond the last point, the cubic least-squares fit of the path's last
    ``continuation_fit_m`` in the vehicle frame, up to ``max_continuation_m``."""
    options = LaneReaderOptions()
    clothoid = Clothoid(0.3, 1 / 300, 4e-5, np.array([10.0, 20.0]))
    points = clothoid.xy(np.arange(0.0, 45.5, 1.0))
    lane = read_lane(points, points[0], 0.3, options)
    local = (points - points[0]) @ rotation(0.3)
    end = local[:, 0] >= local[-1, 0] - options.continuation_fit_m
    cubic = Polynomial.fit(local[end, 0], local[end, 1], 3)
    beyond = lane.length_m + np.array([5.0, 20.0, options.max_continuation_m])
    got = lane.reference(beyond)
    assert got.valid.all()
    np.testing.assert_allclose(got.outside_m, beyond - lane.length_m)
    # The cubic's x at those arc lengths, from the last point.
    x_last = local[-1, 0]
    slope = cubic.deriv()
    for arc, theta, kappa in zip(
        beyond - lane.length_m, got.heading_rad, got.curvature_1pm, strict=True
    ):
        x = brentq(
            lambda x, a=arc: quad(lambda t: math.hypot(1, slope(t)), x_last, x)[0] - a,
            x_last,
            x_last + arc + 1.0,
        )
        y1, y2 = slope(x), cubic.deriv(2)(x)
        assert theta == pytest.approx(0.3 + math.atan(y1), abs=1e-8)
        assert kappa == pytest.approx(y2 / (1 + y1**2) ** 1.5, abs=1e-9)


def test_beyond_the_continuation_limits_nothing_is_read() -> None:
    options = LaneReaderOptions(max_backward_m=10.0, max_continuation_m=50.0)
    cubic = CameraCubic(np.array([0.2, 0.01, 1e-3, 2e-6]), 1.0, np.array([5.0, 5.0]))
    lane = read_lane(cubic.to_odom(np.arange(5.0, 45.5, 2.0)), [5.0, 5.0], 1.0, options)
    arcs = np.array([-10.5, -9.5, 0.0, lane.length_m + 49.5, lane.length_m + 50.5])
    got = lane.reference(arcs)
    np.testing.assert_array_equal(got.valid, [False, True, True, True, False])
    assert np.isnan(got.curvature_1pm[[0, -1]]).all()
    assert np.isfinite(got.curvature_1pm[1:-1]).all()
    np.testing.assert_allclose(got.outside_m, [-10.5, -9.5, 0.0, 49.5, 50.5])


def test_repeated_points_are_one_point() -> None:
    points = np.repeat(np.column_stack([np.arange(0.0, 20.0), np.zeros(20)]), 2, axis=0)
    lane = read_lane(points, [0.0, 0.0], 0.0)
    assert lane.length_m == pytest.approx(19.0)
    assert lane.foot([3.0, 0.5]).offset_m == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("points", "yaw", "match"),
    [
        (np.zeros((0, 2)), 0.0, r"has 0 distinct point\(s\), needs at least 4"),
        (np.array([[0.0, 0], [1, 0], [1, 0], [2, 0]]), 0.0, r"has 3 distinct point\(s\)"),
        (np.column_stack([np.arange(10.0, 0, -1), np.zeros(10)]), 0.0, "reversed"),
        (np.array([[0.0, 0], [1, 0], [3, 0], [2, 0], [4, 0]]), 0.0, "point 3 does not lie"),
        (np.column_stack([np.arange(10.0), np.zeros(10)]), math.pi, "reversed"),
        (np.array([[0.0, 0], [1, 0], [np.nan, 0], [2, 0], [4, 0]]), 0.0, "point 2 is not finite"),
        (np.zeros((5, 3)), 0.0, r"shape \(P, 2\)"),
    ],
)
def test_bad_paths_are_rejected_with_the_problem(
    points: np.ndarray, yaw: float, match: str
) -> None:
    with pytest.raises(LaneGeometryError, match=match):
        read_lane(points, [0.0, 0.0], yaw)


def test_bad_options_are_rejected() -> None:
    with pytest.raises(LaneGeometryError, match="min_points must be >= 4"):
        LaneReaderOptions(min_points=3)
    with pytest.raises(LaneGeometryError, match="max_continuation_m must be finite"):
        LaneReaderOptions(max_continuation_m=math.inf)
    with pytest.raises(LaneGeometryError, match="knot_spacing_m must be > 0"):
        LaneReaderOptions(knot_spacing_m=0.0)


def test_imports_no_ros_and_nothing_of_lat_sim() -> None:
    source = Path(__file__).parents[1] / "lat_planner" / "lane_geometry.py"
    imported = set()
    for node in ast.walk(ast.parse(source.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split(".")[0])
    assert imported <= {
        "__future__",
        "bisect",
        "math",
        "dataclasses",
        "typing",
        "numpy",
        "scipy",
        "lat_planner",
    }


def test_scalar_evaluation_is_ppolys_to_the_bit(cases: list[Case]) -> None:
    """foot() steps with the lane's own scalar evaluation: PPoly's values, bit for bit,
    among the points, at breakpoints, before the first and beyond the last."""
    rng = np.random.default_rng(7)
    for case in cases[::5]:
        lane = read_lane(case.points, case.vehicle_xy, case.vehicle_yaw)
        curve = lane._curve
        xs = np.concatenate(
            [curve.x, rng.uniform(curve.x[0] - 15.0, curve.x[-1] + 15.0, 40), [-1e3, 1e3]]
        )
        for x in xs.tolist():
            assert lane._local(x) == tuple(float(curve(x, m)) for m in (0, 1, 2)), x


def test_continuation_fit_is_numpys_polyfit_to_the_bit() -> None:
    from lat_planner.lane_geometry import _polyfit
    from numpy.polynomial import polynomial

    rng = np.random.default_rng(11)
    for size in (4, 7, 31):
        x = np.sort(rng.uniform(-30.0, 0.0, size))
        x[-1] = 0.0
        y = rng.normal(0.0, 2.0, size)
        np.testing.assert_array_equal(_polyfit(x, y, 3), polynomial.polyfit(x, y, 3))


@pytest.mark.parametrize(
    ("points", "reason"),
    [
        (np.zeros((3, 2)), "too_few_points"),
        (np.array([[0.0, 0], [1, 0], [np.nan, 0], [2, 0], [4, 0]]), "not_finite"),
        (np.array([[0.0, 0], [1, 0], [3, 0], [2, 0], [4, 0]]), "out_of_order"),
        (np.zeros((5, 3)), "shape"),
    ],
)
def test_a_refusal_names_its_reason(points: np.ndarray, reason: str) -> None:
    with pytest.raises(LaneGeometryError) as caught:
        read_lane(points, [0.0, 0.0], 0.0)
    assert caught.value.reason == reason


def circle_points(radius_m: float, turn_rad: float, spacing_m: float = 2.0) -> np.ndarray:
    """A lane turning left on a circle from (0, 0), heading 0, through ``turn_rad``."""
    phi = np.arange(0.0, turn_rad, spacing_m / radius_m)
    return radius_m * np.column_stack([np.sin(phi), 1.0 - np.cos(phi)])


def test_a_lane_turning_back_is_read_up_to_where_it_turns() -> None:
    # An on-ramp loop: 15 m radius through 200 degrees, seen from the vehicle at its start.
    points = circle_points(15.0, math.radians(200.0))
    chords = np.diff(points, axis=0)
    within = int(np.argmax(np.arctan2(chords[:, 1], chords[:, 0]) > math.pi / 4)) + 1
    lane = read_lane(points, [0.0, 0.0], 0.0)
    assert lane.read_in_part
    prefix = read_lane(points[:within], [0.0, 0.0], 0.0)
    assert not prefix.read_in_part
    # The part read is the prefix read as such, to the bit.
    sigma = np.linspace(-2.0, 30.0, 31)
    for got, want in zip(lane.reference(sigma), prefix.reference(sigma), strict=True):
        np.testing.assert_array_equal(got, want)
    assert lane.foot([1.0, 0.2]) == prefix.foot([1.0, 0.2])
    assert lane.length_m == pytest.approx(15.0 * math.pi / 4, abs=2.0)


@pytest.mark.parametrize("radius_m", [15.0, 50.0])
def test_the_part_read_of_a_lane_turning_back_is_accurate(radius_m: float) -> None:
    lane = read_lane(circle_points(radius_m, math.radians(270.0)), [0.0, 0.0], 0.0)
    assert lane.read_in_part
    sigma = np.linspace(0.0, lane.length_m, 20)
    read = lane.reference(sigma)
    np.testing.assert_allclose(read.curvature_1pm, 1 / radius_m, rtol=0.3)
    np.testing.assert_allclose(read.heading_rad, sigma / radius_m, atol=0.025)


def test_a_lane_readable_whole_is_not_read_in_part() -> None:
    assert not read_lane(circle_points(15.0, math.radians(80.0)), [0.0, 0.0], 0.0).read_in_part


def test_a_lane_turning_back_before_it_has_enough_points_is_refused() -> None:
    points = circle_points(3.0, math.radians(150.0), spacing_m=1.0)  # 45 degrees in 3 points
    with pytest.raises(LaneGeometryError, match=r"turns back, and 3 distinct point\(s\)") as caught:
        read_lane(points, [0.0, 0.0], 0.0)
    assert caught.value.reason == "turns_back"
