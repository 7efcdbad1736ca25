"""Real recorded drives as ENU odometry tracks (lat_sim.data.real_drives).

The drives are read from the bundled data folder: ``$LAT_REAL_DATA`` or, by default,
``data/real`` of the workspace. A missing folder fails the tests (it is part
of the project's data), it does not skip them.
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import LaneModel
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.real_drives import (
    COMMA2K19_EPOCH_OFFSET_NS,
    MIN_SPEED_MPS,
    WGS84_A_M,
    WGS84_E2,
    WGS84_F,
    RealDriveError,
    comma2k19_example1,
    course_difference,
    ecef_to_enu,
    ecef_to_geodetic,
    enu_rotation,
    geodetic_to_ecef,
    geodetic_to_enu,
    summarize,
    udacity_hmb1,
)
from scipy.spatial.transform import Rotation, Slerp

UDACITY_CSV = "udacity_hmb1_center.csv"
COMMA_DIR = "comma2k19_example1"
MAX_KAPPA = 0.02  # 1/m: tighter than any road a car drives at these speeds
KMH = 1.0 / 3.6


def _data_dir() -> Path:
    env = os.environ.get("LAT_REAL_DATA")
    return Path(env) if env else Path(__file__).parents[4] / "data" / "real"


@pytest.fixture(scope="module")
def data_dir() -> Path:
    path = _data_dir()
    if not (path / UDACITY_CSV).is_file() or not (path / COMMA_DIR).is_dir():
        pytest.fail(
            f"real drive data not found in {path.resolve()} (needs {UDACITY_CSV} and "
            f"{COMMA_DIR}/); set LAT_REAL_DATA to the folder that holds them"
        )
    return path


@pytest.fixture(scope="module")
def udacity(data_dir):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the recorded file needs no repair
        return udacity_hmb1(data_dir / UDACITY_CSV)


@pytest.fixture(scope="module")
def comma(data_dir):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return comma2k19_example1(data_dir / COMMA_DIR)


@pytest.fixture(scope="module")
def udacity_raw_enu(data_dir):
    """Raw GNSS fixes in ENU about the first, by an independent small-area formula."""
    with (data_dir / UDACITY_CSV).open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    lat = np.radians([float(r["lat_deg"]) for r in rows])
    lon = np.radians([float(r["lon_deg"]) for r in rows])
    # Local radii of curvature (meridian M, prime vertical N) at the first fix: good to a
    # few centimetres over the drive's few kilometres, enough for a course.
    s2 = math.sin(lat[0]) ** 2
    meridian = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
    prime = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s2)
    east = (lon - lon[0]) * prime * math.cos(lat[0])
    north = (lat - lat[0]) * meridian
    return east, north


# --------------------------------------------------------------------------- geodesy


def test_ecef_of_known_points():
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A_M, 0, 0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 10.0), [0, WGS84_A_M + 10, 0], atol=1e-8)
    b = WGS84_A_M * (1 - WGS84_F)  # semi-minor axis
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), [0, 0, b], atol=1e-8)
    np.testing.assert_allclose(geodetic_to_ecef(-90.0, 45.0, 5.0), [0, 0, -b - 5], atol=1e-8)


def test_ecef_to_geodetic_round_trip():
    lat = np.array([37.545269, -33.9, 0.0, 60.0, 37.721])
    lon = np.array([-122.326492, 151.2, 10.0, -179.9, -122.472])
    alt = np.array([8.1, -30.0, 0.0, 2000.0, 31.6])
    lat2, lon2, alt2 = ecef_to_geodetic(geodetic_to_ecef(lat, lon, alt))
    np.testing.assert_allclose(lat2, lat, atol=1e-11)
    np.testing.assert_allclose(lon2, lon, atol=1e-11)
    np.testing.assert_allclose(alt2, alt, atol=1e-6)


def test_enu_rotation_is_orthonormal_and_up_is_the_normal():
    rot = enu_rotation(37.5, -122.3)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    lat, lon = math.radians(37.5), math.radians(-122.3)
    normal = [math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)]
    np.testing.assert_allclose(rot[2], normal, atol=1e-15)


@pytest.mark.parametrize("lat0", [37.545269, -45.0, 0.0])
def test_point_100_m_north_and_east(lat0):
    lon0, alt0, s = -122.326492, 8.0, 100.0
    sin2 = math.sin(math.radians(lat0)) ** 2
    # Radii of curvature at height alt0: meridian M + h, prime vertical N + h.
    meridian = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * sin2) ** 1.5 + alt0
    prime = WGS84_A_M / math.sqrt(1 - WGS84_E2 * sin2) + alt0
    # 100 m north along the meridian (an arc of radius M + h at the same height): the
    # tangent plane sees north = (M + h) sin(s / (M + h)), up = -(M + h) (1 - cos(...)).
    dlat = s / meridian
    north = geodetic_to_enu(lat0 + math.degrees(dlat), lon0, alt0, lat0, lon0, alt0)
    np.testing.assert_allclose(north[:2], [0.0, 100.0], atol=1e-3)
    assert abs(north[2]) < 1e-3
    expected = [0.0, meridian * math.sin(dlat), -meridian * (1 - math.cos(dlat))]
    np.testing.assert_allclose(north, expected, atol=2e-6)
    # 100 m east along the parallel (a circle of radius r = (N + h) cos(lat) about the axis): the
    # chord's component towards the axis splits into north (+sin lat) and up (-cos lat).
    r = prime * math.cos(math.radians(lat0))
    dlon = s / r
    east = geodetic_to_enu(lat0, lon0 + math.degrees(dlon), alt0, lat0, lon0, alt0)
    inward = r * (1 - math.cos(dlon))
    expected = [
        r * math.sin(dlon),
        inward * math.sin(math.radians(lat0)),
        -inward * math.cos(math.radians(lat0)),
    ]
    np.testing.assert_allclose(east, expected, atol=1e-6)
    up = geodetic_to_enu(lat0, lon0, alt0 + 100.0, lat0, lon0, alt0)
    np.testing.assert_allclose(up, [0.0, 0.0, 100.0], atol=1e-6)


def test_ecef_to_enu_matches_geodetic_to_enu():
    lat0, lon0, alt0 = 37.721, -122.4723, 31.6
    lat = lat0 + np.array([0.0, 0.001, -0.003])
    lon = lon0 + np.array([0.0, 0.002, 0.004])
    alt = alt0 + np.array([0.0, 5.0, -3.0])
    direct = geodetic_to_enu(lat, lon, alt, lat0, lon0, alt0)
    via_ecef = ecef_to_enu(geodetic_to_ecef(lat, lon, alt), geodetic_to_ecef(lat0, lon0, alt0))
    np.testing.assert_allclose(via_ecef, direct, atol=1e-6)
    np.testing.assert_allclose(direct[0], 0.0, atol=1e-9)


# --------------------------------------------------------------------------- both drives


def _common_checks(track):
    assert track.frame_id == "odom"
    assert track.stamp_ns.dtype == np.int64
    assert np.all(track.stamp_ns > 0)
    assert np.all(track.stamp_ns < (2**31 - 1) * 1_000_000_000)
    assert np.all(np.diff(track.stamp_ns) > 0)
    for name in ("x_m", "y_m", "yaw_rad", "speed_mps", "yaw_rate_radps"):
        assert np.all(np.isfinite(getattr(track, name))), name
    assert np.all(track.speed_mps >= MIN_SPEED_MPS)
    assert np.all(np.abs(track.yaw_rad) <= math.pi)
    assert track.x_m[0] == pytest.approx(0.0, abs=1.0)  # ENU about the first position
    assert track.y_m[0] == pytest.approx(0.0, abs=1.0)
    kappa = track.yaw_rate_radps / track.speed_mps
    assert np.max(np.abs(kappa)) < MAX_KAPPA


def _speed_of_positions(track):
    t = (track.stamp_ns - track.stamp_ns[0]) / 1e9
    return np.hypot(np.gradient(track.x_m, t), np.gradient(track.y_m, t))


def test_udacity_track(udacity):
    _common_checks(udacity)
    assert len(udacity) == 4401  # every CSV row, at the recorded 20 Hz
    summary = summarize(udacity)
    assert summary.duration_s == pytest.approx(220.0, abs=0.5)
    assert summary.length_m == pytest.approx(5300.0, rel=0.02)
    assert 70.5 * KMH < summary.speed_min_mps < 71.5 * KMH
    assert 108.5 * KMH < summary.speed_max_mps < 109.5 * KMH
    np.testing.assert_allclose(np.diff(udacity.stamp_ns) / 1e9, 0.05, atol=0.008)
    # CAN speed and the speed of the track agree (same time base, scale within 2 %).
    ratio = np.median(_speed_of_positions(udacity) / udacity.speed_mps)
    assert ratio == pytest.approx(1.0, abs=0.02)


def test_udacity_stamps_are_the_csv_timestamps(data_dir, udacity):
    with (data_dir / UDACITY_CSV).open(newline="") as stream:
        stamps = [int(r["timestamp_ns"]) for r in csv.DictReader(stream)]
    np.testing.assert_array_equal(udacity.stamp_ns, np.array(stamps, dtype=np.int64))


def test_udacity_yaw_follows_the_raw_gnss_course(udacity, udacity_raw_enu):
    east, north = udacity_raw_enu
    # The smoothed track stays on the fixes.
    gap = np.hypot(udacity.x_m - east, udacity.y_m - north)
    assert np.sqrt(np.mean(gap**2)) < 0.5
    # Course over consecutive rows: the fixes step by 0.5-0.8 m, so single differences are
    # noisy (about 10 deg), but their mean agrees with the yaw.
    consecutive = course_difference(udacity, 0.0, east, north)
    assert abs(math.degrees(np.angle(np.mean(np.exp(1j * consecutive))))) < 2.0
    # Over a 1 s chord (about 25 m) the course is precise.
    chord = course_difference(udacity, 1.0, east, north)
    assert math.degrees(np.sqrt(np.mean(chord**2))) < 2.0
    assert abs(math.degrees(np.mean(chord))) < 0.5


def test_comma_track(comma):
    _common_checks(comma)
    assert len(comma) == 1200
    summary = summarize(comma)
    assert summary.duration_s == pytest.approx(60.0, abs=0.2)
    assert summary.length_m == pytest.approx(1000.0, rel=0.03)
    assert 28.5 * KMH < summary.speed_min_mps < 29.5 * KMH
    assert 71.0 * KMH < summary.speed_max_mps < 72.5 * KMH
    ratio = np.median(_speed_of_positions(comma) / comma.speed_mps)
    assert ratio == pytest.approx(1.0, abs=0.02)


def test_comma_stamps_are_boot_time_plus_the_fixed_offset(data_dir, comma):
    times = np.load(data_dir / COMMA_DIR / "frame_times.npy")
    offset_s = (comma.stamp_ns - COMMA2K19_EPOCH_OFFSET_NS) / 1e9
    np.testing.assert_allclose(offset_s, times, atol=1e-6)
    np.testing.assert_array_equal(comma.stamp_ns[0] - COMMA2K19_EPOCH_OFFSET_NS, 46408547498000)


def test_comma_yaw_follows_the_course(comma):
    summary = summarize(comma)
    assert summary.course_rms_deg < 1.0
    consecutive = course_difference(comma, 0.0)
    assert math.degrees(np.sqrt(np.mean(consecutive**2))) < 1.0


def test_comma_forward_axis_is_the_direction_of_motion(data_dir):
    """The quaternion convention: scalar first, matrix columns = camera axes in ECEF."""
    folder = data_dir / COMMA_DIR
    quaternions = np.load(folder / "frame_orientations.npy")
    velocity = np.load(folder / "frame_velocities.npy")
    direction = velocity / np.linalg.norm(velocity, axis=1, keepdims=True)
    forward = Rotation.from_quat(quaternions, scalar_first=True).as_matrix()[:, :, 0]
    cosine = np.sum(forward * direction, axis=1)
    assert np.min(cosine) > math.cos(math.radians(6.0))  # camera pitch 3.2 deg, yaw 0.9 deg
    # The other readings of the same numbers do not point along the motion.
    for other in (
        Rotation.from_quat(quaternions, scalar_first=True).as_matrix()[:, 0, :],
        Rotation.from_quat(quaternions).as_matrix()[:, :, 0],
    ):
        assert np.mean(np.sum(other * direction, axis=1)) < 0.9


def test_comma_mount_yaw_correction(data_dir, comma):
    raw = comma2k19_example1(data_dir / COMMA_DIR, correct_mount_yaw=False)
    offset = np.angle(np.exp(1j * (raw.yaw_rad - comma.yaw_rad)))
    assert np.ptp(offset) < 1e-9  # one constant
    assert 0.5 < math.degrees(offset[0]) < 1.5  # the camera looks slightly left
    np.testing.assert_allclose(raw.yaw_rate_radps, comma.yaw_rate_radps, atol=1e-12)
    np.testing.assert_array_equal(raw.x_m, comma.x_m)


def test_comma_yaw_rate_agrees_with_the_gyro(data_dir, comma):
    folder = data_dir / COMMA_DIR
    times = np.load(folder / "frame_times.npy")
    gyro_t = np.load(folder / "IMU_gyro_t.npy")
    gyro = np.load(folder / "IMU_gyro_value.npy")
    positions = np.load(folder / "frame_positions.npy")
    orientation = Rotation.from_quat(np.load(folder / "frame_orientations.npy"), scalar_first=True)
    inside = (gyro_t >= times[0]) & (gyro_t <= times[-1])
    lat0, lon0, _ = ecef_to_geodetic(positions[0])
    up = enu_rotation(float(lat0), float(lon0))[2]
    # Device-frame rates into ECEF with the orientation at each gyro sample, then about up.
    rate_up = Slerp(times, orientation)(gyro_t[inside]).apply(gyro[inside]) @ up
    # Average the ~104 Hz gyro over each frame interval (a box of 50 ms).
    edges = np.concatenate([[times[0]], 0.5 * (times[1:] + times[:-1]), [times[-1]]])
    bins = np.clip(np.searchsorted(edges, gyro_t[inside]) - 1, 0, len(times) - 1)
    counts = np.bincount(bins, minlength=len(times))
    sums = np.bincount(bins, weights=rate_up, minlength=len(times))
    ok = counts > 0
    gyro_rate = sums[ok] / counts[ok]
    ours = comma.yaw_rate_radps[ok]
    assert abs(np.mean(gyro_rate - ours)) < 0.002  # the gyro's bias, about 0.6 mrad/s
    assert np.sqrt(np.mean((gyro_rate - ours) ** 2)) < 0.003  # measured 1.9 mrad/s
    assert np.corrcoef(gyro_rate, ours)[0, 1] > 0.85  # measured 0.9


@pytest.mark.parametrize("drive", ["udacity", "comma"])
def test_tracks_pass_the_raw_bag_contract(drive, request, tmp_path):
    track = request.getfixturevalue(drive)
    lane = LaneModel(int(track.stamp_ns[0]), [[0.0, 0.0], [10.0, 0.0]], [0.0, 0.0])
    bag = write_raw_bag(tmp_path / "bag", (track, [lane]))
    back = read_raw_bag(bag).odometry
    np.testing.assert_array_equal(back.stamp_ns, track.stamp_ns)
    np.testing.assert_allclose(back.yaw_rad, track.yaw_rad, atol=1e-9)
    np.testing.assert_array_equal(back.speed_mps, track.speed_mps)


# --------------------------------------------------------------------------- CSV checks


def _write_csv(path: Path, rows: list[list[str]]) -> Path:
    header = "timestamp_ns,steering_wheel_angle_rad,torque,speed_mps,lat_deg,lon_deg,alt_m"
    path.write_text("\n".join([header, *(",".join(r) for r in rows)]) + "\n")
    return path


def _synthetic_rows(count: int = 40, speed: str = "20.0") -> list[list[str]]:
    rows = []
    for i in range(count):
        stamp = 1_479_424_215_000_000_000 + i * 50_000_000
        lat = 37.5 + i * 1e-5  # about 1.1 m per row, due north
        rows.append([str(stamp), "0.0", "0.0", speed, f"{lat:.9f}", "-122.3", "10.0"])
    return rows


def test_csv_exact_duplicate_rows_are_dropped_with_a_warning(tmp_path):
    rows = _synthetic_rows()
    rows.insert(10, list(rows[9]))
    with pytest.warns(UserWarning, match="dropped 1 exact duplicate"):
        track = udacity_hmb1(_write_csv(tmp_path / "dup.csv", rows))
    assert len(track) == 40
    assert np.all(np.diff(track.stamp_ns) > 0)
    np.testing.assert_allclose(track.yaw_rad, math.pi / 2, atol=1e-3)  # heading north


def test_csv_same_stamp_with_different_values_raises(tmp_path):
    rows = _synthetic_rows()
    twin = list(rows[9])
    twin[3] = "21.0"
    rows.insert(10, twin)
    with pytest.raises(RealDriveError, match="share timestamp"):
        udacity_hmb1(_write_csv(tmp_path / "clash.csv", rows))


def test_csv_decreasing_stamp_raises(tmp_path):
    rows = _synthetic_rows()
    rows[5], rows[6] = rows[6], rows[5]
    with pytest.raises(RealDriveError, match="earlier than the previous"):
        udacity_hmb1(_write_csv(tmp_path / "back.csv", rows))


def test_csv_missing_column_and_bad_value_raise(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("timestamp_ns,speed_mps\n1,2\n")
    with pytest.raises(RealDriveError, match="missing column"):
        udacity_hmb1(path)
    rows = _synthetic_rows()
    rows[3][4] = "nan"
    with pytest.raises(RealDriveError, match="non-finite"):
        udacity_hmb1(_write_csv(tmp_path / "nan.csv", rows))


def test_standstill_speed_is_clipped_to_the_minimum(tmp_path):
    rows = _synthetic_rows()
    rows[0][3] = "0.0"
    rows[1][3] = "-0.2"
    with pytest.warns(UserWarning, match="2 of 40 speeds"):
        track = udacity_hmb1(_write_csv(tmp_path / "stop.csv", rows))
    assert track.speed_mps[0] == MIN_SPEED_MPS
    assert track.speed_mps[1] == MIN_SPEED_MPS
    assert track.speed_mps[2] == 20.0


def test_missing_comma_folder_raises(tmp_path):
    with pytest.raises(RealDriveError, match="frame_times"):
        comma2k19_example1(tmp_path)
