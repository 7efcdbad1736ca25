"""Real recorded drives (``data/real/`` of the workspace) as odometry tracks in a local ENU frame.

Two real recordings, neither with lane estimates (design section 3), become
:class:`~lat_sim.data.bag_types.OdometryTrack` rows in frame ``odom``: a local east-north-up frame
whose origin is the drive's first position (x east, y north, yaw counter-clockwise from
east, as REP 103 has it; the up coordinate is dropped):

* :func:`udacity_hmb1`: Udacity challenge 2, drive HMB_1, 20 Hz, consumer GNSS (coarse and
  noisy) and CAN speed, no heading or gyro. Position, heading and yaw rate come from a
  smoothing spline of the ENU track.
* :func:`comma2k19_example1`: comma2k19 ``Example_1``, 20 Hz fused INS/GNSS/vision pose of
  the camera, CAN speed, gyro. Heading from the fused orientation, yaw rate its derivative.

The geodesy is the standard WGS-84 one: geodetic -> ECEF (prime-vertical radius of
curvature), ECEF -> ENU by the rotation at the origin's geodetic latitude and longitude.

:func:`summarize` gives the figures a drive is checked by (duration, length, speeds,
curvatures, heading against the direction of motion). This module imports no ROS.
"""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lat_planner.stamps_and_frames import NS_PER_S
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import make_smoothing_spline
from scipy.spatial.transform import Rotation

from lat_sim.data.bag_types import OdometryTrack
from lat_sim.errors import SimError

__all__ = [
    "COMMA2K19_EPOCH_OFFSET_NS",
    "MIN_SPEED_MPS",
    "UDACITY_SMOOTHING_LAM",
    "WGS84_A_M",
    "WGS84_E2",
    "WGS84_F",
    "DriveSummary",
    "RealDriveError",
    "comma2k19_example1",
    "course_difference",
    "ecef_to_enu",
    "ecef_to_geodetic",
    "enu_rotation",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "summarize",
    "udacity_hmb1",
]

# WGS-84 ellipsoid: semi-major axis, flattening, first eccentricity squared.
WGS84_A_M = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

#: Speeds below this (standstill, or a negative reading) are raised to it: the raw-bag
#: contract (``bag_checks``) needs ``twist.linear.x > 0`` on every row. Downstream splits a
#: drive at standstill, so a clipped row is never driven through; 1 cm/s is far below any
#: driving speed and cannot be mistaken for one.
MIN_SPEED_MPS = 0.01

#: Smoothing parameter of the Udacity track's splines (``make_smoothing_spline`` ``lam``,
#: time in s, so s^3). The spline acts like a low-pass filter of cut-off
#: ``(lam * dt)**-0.25`` rad/s for samples ``dt`` apart: 2.1 rad/s (0.34 Hz) at 20 Hz, which
#: keeps lane changes (4-6 s) and removes the GNSS steps (0.5-0.8 m every sample).
UDACITY_SMOOTHING_LAM = 1.0

#: comma2k19 times are boot times (s since the device started), not epoch times. Stamps are
#: boot time + this fixed offset, 2018-08-02T00:00:00Z (midnight UTC of the route's date,
#: 1 533 168 000 s), so they are positive int64 ns within a header's int32 seconds and keep
#: the recorded intervals exactly. They are not the true wall-clock time of the recording.
COMMA2K19_EPOCH_OFFSET_NS = 1_533_168_000 * NS_PER_S

_UDACITY_COLUMNS = (
    "timestamp_ns",
    "steering_wheel_angle_rad",
    "torque",
    "speed_mps",
    "lat_deg",
    "lon_deg",
    "alt_m",
)
# The comma forward axis must agree with the fused velocity's direction to within this on
# average, or the quaternion convention is not the one read here (measured: 0.9 deg).
_MAX_MOUNT_YAW_RAD = math.radians(10.0)
# Rows slower than this do not say which way the car points (course of a near-zero velocity).
_COURSE_MIN_SPEED_MPS = 1.0


class RealDriveError(SimError, ValueError):
    """A real recorded drive is missing, malformed or inconsistent."""


# --------------------------------------------------------------------------- geodesy


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike) -> NDArray:
    """WGS-84 geodetic latitude, longitude (deg) and ellipsoidal height (m) -> ECEF (m).

    ``X = (N + h) cos(lat) cos(lon)``, ``Y = (N + h) cos(lat) sin(lon)``,
    ``Z = (N (1 - e^2) + h) sin(lat)`` with ``N = a / sqrt(1 - e^2 sin^2(lat))``.

    Returns:
        ECEF coordinates, shape ``broadcast(lat, lon, alt).shape + (3,)``.
    """
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    alt = np.asarray(alt_m, dtype=np.float64)
    sin_lat = np.sin(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    x = (n + alt) * np.cos(lat) * np.cos(lon)
    y = (n + alt) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt) * sin_lat
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """ECEF (m, shape (..., 3)) -> WGS-84 latitude, longitude (deg) and height (m).

    Fixed-point iteration on the latitude, ``tan(lat) = Z / (p (1 - e^2 N / (N + h)))``
    with ``p = hypot(X, Y)``; converges to below 1e-12 rad in a few steps away from the
    poles (every point of a drive). Not for points within metres of the Earth's axis.
    """
    xyz = np.asarray(ecef, dtype=np.float64)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    alt = np.zeros_like(p)
    for _ in range(20):
        n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        alt = p / np.cos(lat) - n
        new_lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
        done = np.all(np.abs(new_lat - lat) < 1e-14)
        lat = new_lat
        if done:
            break
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    alt = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), alt


def enu_rotation(lat0_deg: float, lon0_deg: float) -> NDArray:
    """Rotation matrix ECEF -> ENU at geodetic (lat0, lon0); rows are e, n, u in ECEF.

    ``e = (-sin lon, cos lon, 0)``, ``n = (-sin lat cos lon, -sin lat sin lon, cos lat)``,
    ``u = (cos lat cos lon, cos lat sin lon, sin lat)``.
    """
    lat, lon = math.radians(lat0_deg), math.radians(lon0_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array(
        [
            [-so, co, 0.0],
            [-sl * co, -sl * so, cl],
            [cl * co, cl * so, sl],
        ]
    )


def ecef_to_enu(ecef: ArrayLike, origin_ecef: ArrayLike) -> NDArray:
    """ECEF points (m, (..., 3)) -> ENU about the ECEF point origin_ecef (m, (..., 3))."""
    origin = np.asarray(origin_ecef, dtype=np.float64).reshape(3)
    lat0, lon0, _ = ecef_to_geodetic(origin)
    rotation = enu_rotation(float(lat0), float(lon0))
    return (np.asarray(ecef, dtype=np.float64) - origin) @ rotation.T


def geodetic_to_enu(
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    alt_m: ArrayLike,
    lat0_deg: float,
    lon0_deg: float,
    alt0_m: float,
) -> NDArray:
    """WGS-84 geodetic points -> ENU (m, (..., 3)) about the geodetic origin (lat0, lon0, alt0)."""
    origin = geodetic_to_ecef(lat0_deg, lon0_deg, alt0_m)
    rotation = enu_rotation(lat0_deg, lon0_deg)
    return (geodetic_to_ecef(lat_deg, lon_deg, alt_m) - origin) @ rotation.T


# --------------------------------------------------------------------------- shared checks


def _positive_speed(speed_mps: NDArray, label: str) -> NDArray:
    """Speed with every value below MIN_SPEED_MPS raised to it (warns how many)."""
    slow = speed_mps < MIN_SPEED_MPS
    if np.any(slow):
        warnings.warn(
            f"{label}: {int(slow.sum())} of {slow.size} speeds below {MIN_SPEED_MPS} m/s "
            f"(standstill) raised to {MIN_SPEED_MPS} m/s for the raw-bag contract",
            stacklevel=3,
        )
    return np.maximum(speed_mps, MIN_SPEED_MPS)


def _build_track(label: str, stamp_ns: NDArray[np.int64], **fields: NDArray) -> OdometryTrack:
    for name, values in fields.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise RealDriveError(f"{label}: {name} is {values[bad[0]]} at row {bad[0]}")
    if np.any(np.diff(stamp_ns) <= 0):
        raise RealDriveError(f"{label}: stamps are not strictly increasing")
    return OdometryTrack(stamp_ns, frame_id="odom", **fields)


# --------------------------------------------------------------------------- Udacity HMB_1


def _read_udacity_csv(path: Path) -> tuple[NDArray[np.int64], NDArray]:
    """Timestamps (int64 ns) and the float columns (K, 6) of the CSV, in file order."""
    label = f"Udacity CSV {path}"
    try:
        with path.open(newline="") as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            if header is None:
                raise RealDriveError(f"{label} is empty")
            header = [name.strip() for name in header]
            missing = [name for name in _UDACITY_COLUMNS if name not in header]
            if missing:
                raise RealDriveError(f"{label}: missing column(s) {', '.join(missing)}")
            index = [header.index(name) for name in _UDACITY_COLUMNS]
            stamps: list[int] = []
            values: list[list[float]] = []
            for line, row in enumerate(reader, start=2):
                if not row:
                    continue
                try:
                    stamps.append(int(row[index[0]]))
                    values.append([float(row[i]) for i in index[1:]])
                except (ValueError, IndexError) as err:
                    raise RealDriveError(f"{label}: line {line} is malformed: {err}") from err
    except OSError as err:
        raise RealDriveError(f"cannot read {label}: {err}") from err
    if len(stamps) < 4:
        raise RealDriveError(f"{label}: {len(stamps)} data rows, need at least 4 for the spline")
    return np.array(stamps, dtype=np.int64), np.array(values, dtype=np.float64)


def _drop_duplicate_stamps(
    label: str, stamps: NDArray[np.int64], values: NDArray
) -> tuple[NDArray[np.int64], NDArray]:
    """Drop rows that repeat the previous row exactly; raise on any other non-increase."""
    steps = np.diff(stamps)
    repeated = np.flatnonzero(steps == 0) + 1
    same = np.all(values[repeated] == values[repeated - 1], axis=1)
    if not np.all(same):
        i = int(repeated[~same][0])
        raise RealDriveError(
            f"{label}: rows {i} and {i + 1} (data rows, from 1) share timestamp "
            f"{stamps[i]} ns but differ; cannot tell which is right"
        )
    backwards = np.flatnonzero(steps < 0)
    if backwards.size:
        i = int(backwards[0]) + 1
        raise RealDriveError(
            f"{label}: timestamp {stamps[i]} ns of data row {i + 1} is earlier than the "
            f"previous one ({stamps[i - 1]} ns); timestamps must increase"
        )
    if repeated.size:
        warnings.warn(
            f"{label}: dropped {repeated.size} exact duplicate row(s) (same timestamp and "
            f"values as the row before), first at data row {int(repeated[0]) + 1}",
            stacklevel=3,
        )
        keep = np.ones(stamps.size, dtype=bool)
        keep[repeated] = False
        stamps, values = stamps[keep], values[keep]
    return stamps, values


def udacity_hmb1(csv_path: str | Path, lam: float = UDACITY_SMOOTHING_LAM) -> OdometryTrack:
    """Udacity HMB_1 (``udacity_hmb1_center.csv``) as an odometry track in local ENU.

    One row per CSV row, at the recorded rate (20 Hz); stamps = the CSV's ``timestamp_ns``
    (epoch ns, the bag time). Positions: the GNSS fixes in ENU about the first fix, through
    smoothing splines ``x(t)``, ``y(t)`` (``make_smoothing_spline``, smoothing ``lam``);
    the fixes step by 0.5-0.8 m (coarse receiver, interpolated to the camera's rows), so a
    single step's direction is off by about 10 degrees. Heading = ``atan2(y', x')``; yaw
    rate = heading derivative ``(x' y'' - y' x'') / (x'^2 + y'^2)``; speed = CAN
    ``speed_mps`` (wheel speed; it reads 0.6 % below the spline's speed on this drive).
    Speeds below :data:`MIN_SPEED_MPS` are raised to it (warning); the heading of a car at
    standstill is not defined by its track, and this drive has none.

    Rows whose timestamp repeats the previous row's with identical values are dropped with
    a warning; any other repeated or decreasing timestamp raises.

    Raises:
        RealDriveError: unreadable file, missing column, malformed or non-finite value,
            timestamps that repeat with different values or go backwards.
    """
    path = Path(csv_path)
    label = f"Udacity CSV {path}"
    stamps, values = _read_udacity_csv(path)
    stamps, values = _drop_duplicate_stamps(label, stamps, values)
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if bad.size:
        raise RealDriveError(f"{label}: non-finite value in data row {int(bad[0]) + 1}")
    speed, lat, lon, alt = values[:, 2], values[:, 3], values[:, 4], values[:, 5]
    enu = geodetic_to_enu(lat, lon, alt, lat[0], lon[0], alt[0])
    t_s = (stamps - stamps[0]) / NS_PER_S
    spline_x = make_smoothing_spline(t_s, enu[:, 0], lam=lam)
    spline_y = make_smoothing_spline(t_s, enu[:, 1], lam=lam)
    dx, dy = spline_x(t_s, 1), spline_y(t_s, 1)
    ddx, ddy = spline_x(t_s, 2), spline_y(t_s, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        yaw_rate = (dx * ddy - dy * ddx) / (dx * dx + dy * dy)
    return _build_track(
        label,
        stamps,
        x_m=spline_x(t_s),
        y_m=spline_y(t_s),
        yaw_rad=np.arctan2(dy, dx),
        speed_mps=_positive_speed(speed, label),
        yaw_rate_radps=yaw_rate,
    )


# --------------------------------------------------------------------------- comma2k19


def _load(folder: Path, name: str, label: str) -> NDArray:
    try:
        return np.asarray(np.load(folder / f"{name}.npy"), dtype=np.float64)
    except (OSError, ValueError) as err:
        raise RealDriveError(f"{label}: cannot read {name}.npy: {err}") from err


def _increasing(label: str, name: str, times: NDArray) -> None:
    if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
        raise RealDriveError(f"{label}: {name} must be a strictly increasing 1-D array")


def comma2k19_example1(folder: str | Path, correct_mount_yaw: bool = True) -> OdometryTrack:
    """comma2k19 ``Example_1`` (the folder of ``*.npy``) as an odometry track in local ENU.

    One row per frame (20 Hz). Stamps = ``frame_times`` (boot time, s) in ns plus
    :data:`COMMA2K19_EPOCH_OFFSET_NS`. Positions: ``frame_positions`` (ECEF) in ENU about the
    first position.

    Heading: ``frame_orientations`` are scalar-first Hamilton quaternions ``(w, x, y, z)``
    whose rotation matrix has the camera axes [forward, right, down] in ECEF as its columns
    (it maps camera coordinates to ECEF: the README's "rotates from ECEF to the camera
    frame" in the frame-rotation sense). Checked on the data: its first column agrees with
    the fused velocity's direction (cos = 0.998; the camera looks 3.2 deg down). Yaw =
    ``atan2`` of the forward axis projected into ENU. The camera is mounted 0.9 deg
    (constant to 0.1 deg) to the left of the direction of motion; with ``correct_mount_yaw``
    that offset (the mean of yaw minus the fused velocity's course over rows faster than
    1 m/s, taking the car's mean sideslip as zero, as on a highway drive) is removed, so
    yaw is the car's heading, not the camera's (openpilot's calibration, which is not in
    the data set, does the same).

    Yaw rate: the time derivative of the fused yaw (``np.gradient``, central differences).
    Chosen over the gyro because it is consistent with the yaw it is stored with (it
    integrates to it) and carries no gyro bias: the gyro (``IMU_gyro``, device frame =
    camera frame, rotated into ENU with the orientation and averaged over each 50 ms frame)
    agrees with it (correlation 0.9, RMS difference 1.9 mrad/s) but reads 0.6 mrad/s high
    and is noisier (frame-to-frame steps 2.1 against 1.6 mrad/s).

    Speed: ``CAN_speed`` (wheel speed) linearly interpolated to the frame times, the end
    values held for the frame before the first CAN sample (40 ms); it reads 0.8 % below the
    fused velocity's magnitude. Speeds below :data:`MIN_SPEED_MPS` are raised to it.

    Raises:
        RealDriveError: a file missing or of the wrong shape, times not increasing, a
            non-unit quaternion, or a forward axis that does not point along the motion.
    """
    folder = Path(folder)
    label = f"comma2k19 drive {folder}"
    times = _load(folder, "frame_times", label)
    positions = _load(folder, "frame_positions", label)
    velocities = _load(folder, "frame_velocities", label)
    quaternions = _load(folder, "frame_orientations", label)
    can_t = _load(folder, "CAN_speed_t", label)
    can_v = _load(folder, "CAN_speed_value", label).reshape(-1)
    count = times.shape[0]
    for name, array, shape in (
        ("frame_positions", positions, (count, 3)),
        ("frame_velocities", velocities, (count, 3)),
        ("frame_orientations", quaternions, (count, 4)),
        ("CAN_speed_value", can_v, can_t.shape),
    ):
        if array.shape != shape:
            raise RealDriveError(f"{label}: {name} has shape {array.shape}, expected {shape}")
    _increasing(label, "frame_times", times)
    _increasing(label, "CAN_speed_t", can_t)
    for name, array in (
        ("frame_times", times),
        ("frame_positions", positions),
        ("frame_velocities", velocities),
        ("frame_orientations", quaternions),
        ("CAN_speed_t", can_t),
        ("CAN_speed_value", can_v),
    ):
        if not np.all(np.isfinite(array)):
            raise RealDriveError(f"{label}: {name} has non-finite values")
    norms = np.linalg.norm(quaternions, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise RealDriveError(f"{label}: frame_orientations are not unit quaternions")

    lat0, lon0, _ = ecef_to_geodetic(positions[0])
    rotation = enu_rotation(float(lat0), float(lon0))
    enu = (positions - positions[0]) @ rotation.T
    velocity_enu = velocities @ rotation.T
    camera_to_ecef = Rotation.from_quat(quaternions, scalar_first=True).as_matrix()
    forward_enu = camera_to_ecef[:, :, 0] @ rotation.T
    yaw = np.arctan2(forward_enu[:, 1], forward_enu[:, 0])

    moving = np.hypot(velocity_enu[:, 0], velocity_enu[:, 1]) > _COURSE_MIN_SPEED_MPS
    if not np.any(moving):
        raise RealDriveError(f"{label}: never faster than {_COURSE_MIN_SPEED_MPS} m/s")
    course = np.arctan2(velocity_enu[:, 1], velocity_enu[:, 0])
    mount_yaw = float(np.angle(np.mean(np.exp(1j * (yaw[moving] - course[moving])))))
    if abs(mount_yaw) > _MAX_MOUNT_YAW_RAD:
        raise RealDriveError(
            f"{label}: the camera's forward axis is {math.degrees(mount_yaw):.1f} deg off the "
            "direction of motion on average; frame_orientations are not the expected "
            "scalar-first ECEF->camera [forward, right, down] quaternions"
        )
    if correct_mount_yaw:
        yaw = np.angle(np.exp(1j * (yaw - mount_yaw)))
    yaw_rate = np.gradient(np.unwrap(yaw), times)

    stamps = np.round(times * NS_PER_S).astype(np.int64) + COMMA2K19_EPOCH_OFFSET_NS
    speed = np.interp(times, can_t, can_v)
    return _build_track(
        label,
        stamps,
        x_m=enu[:, 0],
        y_m=enu[:, 1],
        yaw_rad=yaw,
        speed_mps=_positive_speed(speed, label),
        yaw_rate_radps=yaw_rate,
    )


# --------------------------------------------------------------------------- summary


@dataclass(frozen=True)
class DriveSummary:
    """Figures of an odometry track.

    Attributes:
        duration_s: last stamp minus first.
        length_m: length of the polyline through the positions.
        speed_min_mps, speed_max_mps: speed range.
        kappa_min_pm, kappa_max_pm: range of yaw rate / speed, 1/m.
        course_rms_deg: RMS of yaw minus the course of the positions over
            ``course_baseline_s`` (chord from row i - m to i + m), deg.
        course_mean_deg: mean of the same difference, deg.
    """

    duration_s: float
    length_m: float
    speed_min_mps: float
    speed_max_mps: float
    kappa_min_pm: float
    kappa_max_pm: float
    course_rms_deg: float
    course_mean_deg: float


def course_difference(
    track: OdometryTrack,
    baseline_s: float = 1.0,
    x_m: ArrayLike | None = None,
    y_m: ArrayLike | None = None,
) -> NDArray:
    """Yaw minus the course of positions, rad in (-pi, pi], at rows m..K-m-1.

    The course at row i is the direction of the chord from row i - m to row i + m, with
    ``2 m`` rows spanning about baseline_s (m >= 1; m = 1 is the step from row i - 1 to
    i + 1). A chord over a second averages out the position steps a single row shows.

    Args:
        track: the track whose yaw is compared.
        baseline_s: time the chord spans.
        x_m, y_m: positions (K,) to take the course of, e.g. the raw fixes before any
            smoothing; default the track's own.
    """
    x = track.x_m if x_m is None else np.asarray(x_m, dtype=np.float64)
    y = track.y_m if y_m is None else np.asarray(y_m, dtype=np.float64)
    if x.shape != track.x_m.shape or y.shape != track.y_m.shape:
        raise RealDriveError(f"positions must have shape {track.x_m.shape}")
    dt = float(np.median(np.diff(track.stamp_ns))) / NS_PER_S
    m = max(1, round(0.5 * baseline_s / dt))
    if len(track) <= 2 * m:
        raise RealDriveError(f"track of {len(track)} rows is shorter than the course baseline")
    course = np.arctan2(y[2 * m :] - y[: -2 * m], x[2 * m :] - x[: -2 * m])
    return np.angle(np.exp(1j * (track.yaw_rad[m:-m] - course)))


def summarize(
    track: OdometryTrack,
    course_baseline_s: float = 1.0,
    x_m: ArrayLike | None = None,
    y_m: ArrayLike | None = None,
) -> DriveSummary:
    """Duration, length, speed and curvature ranges and heading-vs-course of a track.

    Length is that of the track's own positions; the course is that of x_m, y_m if given
    (see :func:`course_difference`).
    """
    kappa = track.yaw_rate_radps / track.speed_mps
    diff = course_difference(track, course_baseline_s, x_m, y_m)
    return DriveSummary(
        duration_s=float(track.stamp_ns[-1] - track.stamp_ns[0]) / NS_PER_S,
        length_m=float(np.sum(np.hypot(np.diff(track.x_m), np.diff(track.y_m)))),
        speed_min_mps=float(track.speed_mps.min()),
        speed_max_mps=float(track.speed_mps.max()),
        kappa_min_pm=float(kappa.min()),
        kappa_max_pm=float(kappa.max()),
        course_rms_deg=math.degrees(float(np.sqrt(np.mean(diff**2)))),
        course_mean_deg=math.degrees(float(np.mean(diff))),
    )
