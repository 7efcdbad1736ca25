"""Raw drives (lat_sim.data.drives): a vehicle on the centre of a synthetic road
with perceived lane models, and lane models perceived along a recorded drive;
deterministic for a seed."""

from __future__ import annotations

import numpy as np
import pytest
from lat_sim.data.drives import (
    CALIBRATED_ODOMETRY_NOISE,
    SYNTHETIC_EPOCH_NS,
    OdometryNoiseModel,
    SyntheticDriveOptions,
    drive_with_perceived_lanes,
    synthetic_drive,
)
from lat_sim.data.synthetic import Road, SpeedProfile

OPTIONS = SyntheticDriveOptions(duration_s=20.0)


@pytest.fixture(scope="module")
def drive_and_truth():
    return synthetic_drive(12, OPTIONS)


def lateral_offsets(points: np.ndarray, xy: np.ndarray, heading: float) -> np.ndarray:
    normal = np.array([-np.sin(heading), np.cos(heading)])
    return (points - xy) @ normal


def test_synthetic_drive_is_seeded(drive_and_truth) -> None:
    drive, truth = drive_and_truth
    again, _ = synthetic_drive(12, OPTIONS)
    np.testing.assert_array_equal(again.odometry.x_m, drive.odometry.x_m)
    np.testing.assert_array_equal(again.lanes[-1].points_xy, drive.lanes[-1].points_xy)
    other, _ = synthetic_drive(13, OPTIONS)
    assert not np.array_equal(other.odometry.x_m, drive.odometry.x_m)
    assert truth.start_ns == SYNTHETIC_EPOCH_NS


def test_vehicle_drives_the_road_at_the_profile_speed(drive_and_truth) -> None:
    drive, truth = drive_and_truth
    odo = drive.odometry
    t = (odo.stamp_ns - odo.stamp_ns[0]) / 1e9
    np.testing.assert_allclose(np.diff(t), 1.0 / OPTIONS.odometry_rate_hz, rtol=0, atol=1e-9)
    assert t[-1] == pytest.approx(OPTIONS.duration_s)
    np.testing.assert_allclose(odo.speed_mps, truth.speed(t), rtol=1e-12)
    low, high = (v / 3.6 for v in OPTIONS.speed_kmh)
    assert low <= odo.speed_mps.min() and odo.speed_mps.max() <= high
    s = np.concatenate(
        ([0.0], np.cumsum((odo.speed_mps[:-1] + odo.speed_mps[1:]) / 2 * np.diff(t)))
    )
    np.testing.assert_allclose(odo.yaw_rate_radps, truth.road.curvature(s) * odo.speed_mps)
    # The pose comes from the road sampled on a grid: heading to its interpolation error.
    np.testing.assert_allclose(
        np.angle(np.exp(1j * (odo.yaw_rad - truth.road.heading(s)))), 0.0, atol=1e-6
    )
    assert drive.warnings == [] and drive.source is None


def test_lanes_come_at_their_rate_and_follow_the_vehicle(drive_and_truth) -> None:
    drive, _ = drive_and_truth
    odo = drive.odometry
    stamps = np.array([lane.stamp_ns for lane in drive.lanes])
    assert len(stamps) == round(OPTIONS.duration_s * OPTIONS.lane_rate_hz) + 1
    np.testing.assert_array_equal(np.diff(stamps), 100_000_000)
    assert stamps[0] == odo.stamp_ns[0]
    for lane in drive.lanes[::25]:
        k = int(np.searchsorted(odo.stamp_ns, lane.stamp_ns))
        vehicle = np.array([odo.x_m[k], odo.y_m[k]])
        nearest = int(np.argmin(np.hypot(*(lane.points_xy - vehicle).T)))
        offset = lateral_offsets(lane.points_xy[nearest], vehicle, odo.yaw_rad[k])
        assert abs(offset) < 1.0  # the estimate's error near the vehicle: decimetres
        assert lane.frame_id == "odom"


def test_given_road_and_speed_are_used() -> None:
    road = Road.from_segments([(5000.0, 0.0, 0.0)], heading0=0.5)
    drive, truth = synthetic_drive(1, OPTIONS, road=road, speed=SpeedProfile(20.0))
    assert truth.road is road
    np.testing.assert_allclose(drive.odometry.speed_mps, 20.0)
    np.testing.assert_allclose(drive.odometry.yaw_rad, 0.5, atol=1e-12)
    np.testing.assert_allclose(drive.odometry.yaw_rate_radps, 0.0)


def test_recorded_drive_gets_lanes_along_its_driven_path(drive_and_truth) -> None:
    drive, _ = drive_and_truth
    perceived = drive_with_perceived_lanes(drive.odometry, seed=3, lane_rate_hz=5.0)
    assert perceived.odometry is drive.odometry
    stamps = np.array([lane.stamp_ns for lane in perceived.lanes])
    assert stamps[0] == drive.odometry.stamp_ns[0] and len(stamps) == 101
    np.testing.assert_array_equal(np.diff(stamps), 200_000_000)
    again = drive_with_perceived_lanes(drive.odometry, seed=3, lane_rate_hz=5.0)
    np.testing.assert_array_equal(again.lanes[7].points_xy, perceived.lanes[7].points_xy)


def test_odometry_noise_reaches_the_yaw_rate_only() -> None:
    noise = OdometryNoiseModel(yaw_rate_std_radps=0.05, bias_std_radps=0.01)
    options = SyntheticDriveOptions(duration_s=200.0, odometry_noise=noise)
    noisy, _ = synthetic_drive(5, options)
    exact, _ = synthetic_drive(5, SyntheticDriveOptions(duration_s=200.0))
    odo = noisy.odometry
    for field in ("x_m", "y_m", "yaw_rad", "speed_mps"):
        np.testing.assert_array_equal(getattr(odo, field), getattr(exact.odometry, field))
    np.testing.assert_array_equal(noisy.lanes[40].points_xy, exact.lanes[40].points_xy)
    error = odo.yaw_rate_radps - exact.odometry.yaw_rate_radps
    white = np.diff(error) / np.sqrt(2.0)  # the bias barely moves in one sample
    assert white.std() == pytest.approx(noise.yaw_rate_std_radps, rel=0.05)
    assert error.std() == pytest.approx(np.hypot(0.05, 0.01), rel=0.25)
    again, _ = synthetic_drive(5, options)
    np.testing.assert_array_equal(again.odometry.yaw_rate_radps, odo.yaw_rate_radps)
    assert CALIBRATED_ODOMETRY_NOISE.yaw_rate_std_radps > 0.0
    assert SyntheticDriveOptions().odometry_noise is None
