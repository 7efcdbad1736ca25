"""The camera lane model (lat_sim.data.perception): the exact centreline plus a cubic
error whose coefficients are Gauss-Markov processes, a view range, degraded episodes;
deterministic for a seed."""

from dataclasses import replace

import numpy as np
import pytest
from lat_planner.lane_geometry import read_lane
from lat_sim.data.perception import (
    PerceptionErrorModel,
    centre_in_frame,
    degraded_episodes,
    gauss_markov,
    lane_estimates,
)
from lat_sim.data.synthetic import Road, road_positions
from lat_sim.data.true_reference import CentreLine
from numpy.polynomial.polynomial import polyval

MODEL = PerceptionErrorModel()
TS = 0.1
SPEED = 25.0


def centre_of(road: Road, length: float) -> CentreLine:
    return CentreLine(*road_positions(road, length))


@pytest.fixture(scope="module")
def curvy() -> CentreLine:
    """A road with a clothoid into a 1/300 arc and out, heading past +-pi."""
    road = Road.from_segments(
        [(100.0, 0.0, 0.0), (120.0, 0.0, 1 / 300), (400.0, 1 / 300, 1 / 300),
         (150.0, 1 / 300, -1 / 500), (2000.0, -1 / 500, -1 / 500)],
        heading0=3.0,
    )  # fmt: skip
    return centre_of(road, 3500.0)


@pytest.fixture(scope="module")
def straight() -> CentreLine:
    s = np.linspace(0.0, 32000.0, 128001)
    return CentreLine(s, np.column_stack([s, np.zeros_like(s)]), np.zeros_like(s))


@pytest.fixture(scope="module")
def long_run(straight: CentreLine) -> list:
    """1200 s of frames at 25 m/s: about 27 degraded episodes."""
    return lane_estimates(straight, 10.0 + SPEED * TS * np.arange(12000), TS, seed=4)


def in_frame(points: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return (points - origin) @ rotation


def test_the_estimate_is_the_centreline_plus_its_error_cubic(curvy: CentreLine) -> None:
    estimates = lane_estimates(curvy, 20.0 + SPEED * TS * np.arange(120), TS, seed=7)
    for k, estimate in enumerate(estimates):
        s0 = 20.0 + SPEED * TS * k
        origin, yaw = curvy.at(np.array([s0]))
        np.testing.assert_allclose(estimate.origin_xy, origin[0], atol=1e-12)
        assert estimate.yaw_rad == pytest.approx(float(yaw[0]), abs=1e-12)
        local = in_frame(estimate.points_xy, estimate.origin_xy, estimate.yaw_rad)
        x, y = local.T
        assert x[0] == pytest.approx(0.0, abs=1e-9)  # the camera's cubic starts at the vehicle
        np.testing.assert_allclose(np.diff(x), MODEL.point_spacing_m, atol=1e-9)
        frame = centre_in_frame(curvy, s0, 300.0)
        error = y - np.interp(x, frame.x_m, frame.y_m)
        np.testing.assert_allclose(error, polyval(x, estimate.error_cubic), atol=1e-9)
        slope = np.tan(estimate.headings_rad - estimate.yaw_rad)
        expected = np.tan(np.interp(x, frame.x_m, frame.heading_rad)) + polyval(
            x, estimate.error_cubic[1:] * [1.0, 2.0, 3.0]
        )
        np.testing.assert_allclose(slope, expected, atol=1e-9)


def test_without_errors_the_estimate_lies_on_the_centreline(curvy: CentreLine) -> None:
    s = np.linspace(0.0, 1200.0, 120001)
    xy, _ = curvy.at(s)
    vehicle_s = [50.0, 400.0, 900.0]
    estimates = lane_estimates(curvy, vehicle_s, TS, MODEL.exact(), seed=1)
    for s0, estimate in zip(vehicle_s, estimates, strict=True):
        assert np.all(estimate.error_cubic == 0.0)
        nearest = int(np.searchsorted(s, s0))
        for point in estimate.points_xy:
            window = slice(max(nearest - 400, 0), nearest + 400)
            distance = np.hypot(*(xy[window] - point).T)
            nearest = window.start + int(np.argmin(distance))
            # Distance to the polyline: onto the segments either side of the nearest sample.
            gaps = []
            for a, b in ((xy[nearest - 1], xy[nearest]), (xy[nearest], xy[nearest + 1])):
                t = np.clip((point - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
                gaps.append(np.hypot(*(point - a - t * (b - a))))
            assert min(gaps) < 1e-9


def test_on_a_straight_road_the_reader_gets_the_cubic_exactly(straight: CentreLine) -> None:
    """A straight centreline makes the estimate a pure cubic: the lane reader returns
    offset a0, heading a1, curvature 2 a2 and curvature rate 6 a3 at the vehicle."""
    for estimate in lane_estimates(straight, [100.0, 1000.0, 5000.0], TS, seed=2):
        a0, a1, a2, a3 = estimate.error_cubic
        lane = read_lane(estimate.points_xy, estimate.origin_xy, estimate.yaw_rad)
        foot = lane.foot(estimate.origin_xy)
        reference = lane.reference(np.array([0.0]))
        assert foot.offset_m == pytest.approx(-a0 / np.hypot(1.0, a1), abs=1e-9)
        assert reference.heading_rad[0] == pytest.approx(np.arctan(a1), abs=1e-10)
        g = 1.0 + a1**2
        assert reference.curvature_1pm[0] == pytest.approx(2 * a2 / g**1.5, rel=1e-6)
        slope = (6 * a3 / g**1.5 - 3 * a1 * (2 * a2) ** 2 / g**2.5) / np.sqrt(g)
        assert reference.curvature_slope_1pm2[0] == pytest.approx(slope, rel=1e-5, abs=1e-13)


def test_gauss_markov_has_the_stated_deviation_and_correlation() -> None:
    std = np.array([0.05, 7e-3, 3e-5, 2e-7])
    tau = np.array([2.0, 1.0, 0.5, 0.2])
    series = gauss_markov(np.random.default_rng(3), 100000, std, tau, TS)
    np.testing.assert_allclose(series.std(axis=0), std, rtol=0.06)
    np.testing.assert_allclose(np.abs(series.mean(axis=0)) / std, 0.0, atol=0.05)
    for i in range(4):
        lag1 = np.corrcoef(series[:-1, i], series[1:, i])[0, 1]
        assert lag1 == pytest.approx(np.exp(-TS / tau[i]), abs=0.01)
        lag10 = np.corrcoef(series[:-10, i], series[10:, i])[0, 1]
        assert lag10 == pytest.approx(np.exp(-10 * TS / tau[i]), abs=0.03)
    assert abs(np.corrcoef(series[:, 0], series[:, 1])[0, 1]) < 0.03


@pytest.mark.slow
def test_error_coefficients_have_the_model_statistics(long_run: list) -> None:
    """Normal frames: a0, a1, 2 a2, 6 a3 with the model's deviations and time constants;
    degraded frames: degraded_factor times larger."""
    cubic = np.array([e.error_cubic for e in long_run])
    degraded = np.array([e.degraded for e in long_run])
    as_levels = cubic * [1.0, 1.0, 2.0, 6.0]
    levels = [
        MODEL.offset_std_m,
        MODEL.heading_std_rad,
        MODEL.curvature_std_1pm,
        MODEL.curvature_slope_std_1pm2,
    ]
    normal = as_levels[~degraded]
    np.testing.assert_allclose(normal.std(axis=0), levels, rtol=0.15)
    np.testing.assert_allclose(
        as_levels[degraded].std(axis=0), np.multiply(levels, MODEL.degraded_factor), rtol=0.3
    )
    both = ~degraded[:-1] & ~degraded[1:]
    for i, tau in enumerate(MODEL.time_constants_s):
        lag1 = np.corrcoef(as_levels[:-1][both, i], as_levels[1:][both, i])[0, 1]
        assert lag1 == pytest.approx(np.exp(-TS / tau), abs=0.02)


def test_degraded_episodes_come_as_stated() -> None:
    degraded = degraded_episodes(np.random.default_rng(8), 400000, TS, MODEL)
    expected = MODEL.mean_degraded_duration_s / (
        MODEL.mean_degraded_duration_s + MODEL.mean_normal_duration_s
    )
    assert degraded.mean() == pytest.approx(expected, rel=0.1)
    starts = np.flatnonzero(degraded[1:] & ~degraded[:-1])
    mean_episode_s = degraded.sum() * TS / starts.size
    assert mean_episode_s == pytest.approx(MODEL.mean_degraded_duration_s, rel=0.1)
    assert not degraded[0]


@pytest.mark.slow
def test_degraded_frames_have_the_shorter_view(long_run: list) -> None:
    assert 0.03 < np.mean([e.degraded for e in long_run]) < 0.2
    for e in long_run[::50]:
        reach = in_frame(e.points_xy, e.origin_xy, e.yaw_rad)[-1, 0]
        view = MODEL.degraded_view_range_m if e.degraded else MODEL.view_range_m
        assert e.view_range_m == view
        assert view - MODEL.point_spacing_m < reach <= view + 1e-9


def test_the_view_ends_where_a_tight_curve_leaves_the_field_of_view() -> None:
    radius = 70.0
    road = Road.from_segments([(5.0, 1 / radius, 1 / radius), (400.0, 1 / radius, 1 / radius)])
    centre = centre_of(road, 420.0)
    (estimate,) = lane_estimates(centre, [10.0], TS, MODEL.exact(), seed=0)
    # A circle through the vehicle: the bearing of a point s ahead is s / (2 R).
    expected = 2 * radius * MODEL.half_field_of_view_rad
    x, y = in_frame(estimate.points_xy, estimate.origin_xy, estimate.yaw_rad).T
    assert estimate.view_range_m < MODEL.view_range_m
    assert np.all(np.abs(np.arctan2(y[1:], x[1:])) <= MODEL.half_field_of_view_rad + 1e-9)
    # ... and its x there is R sin(2 * half field of view).
    at_edge = radius * np.sin(2 * MODEL.half_field_of_view_rad)
    assert estimate.view_range_m == pytest.approx(at_edge, abs=0.3)
    assert estimate.view_range_m < expected


def test_estimates_are_deterministic_for_a_seed(curvy: CentreLine) -> None:
    s = 20.0 + SPEED * TS * np.arange(60)
    first = lane_estimates(curvy, s, TS, seed=11)
    again = lane_estimates(curvy, s, TS, seed=11)
    other = lane_estimates(curvy, s, TS, seed=12)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.points_xy, b.points_xy)
        np.testing.assert_array_equal(a.headings_rad, b.headings_rad)
    assert not np.array_equal(first[5].points_xy, other[5].points_xy)


def test_levels_are_parameters(curvy: CentreLine) -> None:
    doubled = replace(
        MODEL,
        offset_std_m=2 * MODEL.offset_std_m,
        heading_std_rad=2 * MODEL.heading_std_rad,
        curvature_std_1pm=2 * MODEL.curvature_std_1pm,
        curvature_slope_std_1pm2=2 * MODEL.curvature_slope_std_1pm2,
    )
    s = 20.0 + SPEED * TS * np.arange(30)
    base = lane_estimates(curvy, s, TS, seed=5)
    twice = lane_estimates(curvy, s, TS, doubled, seed=5)
    for a, b in zip(base, twice, strict=True):
        np.testing.assert_allclose(b.error_cubic, 2 * a.error_cubic, rtol=1e-12)
