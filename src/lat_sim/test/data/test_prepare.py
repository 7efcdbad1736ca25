import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from lat_planner.stamps_and_frames import NS_PER_S, stamp_text
from lat_sim.closed_loop.reference_switch import reference_switch_offset
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import LaneModel, OdometryTrack, RawDrive
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import SyntheticDriveOptions, SyntheticTruth, synthetic_drive
from lat_sim.data.perception import PerceptionErrorModel
from lat_sim.data.prepare import PrepareError, PrepareOptions, prepare_drive, section_names
from lat_sim.data.synthetic import Road, SpeedProfile, road_positions
from lat_sim.data.true_reference import CentreLine
from numpy.polynomial import Polynomial
from scipy.integrate import quad
from scipy.optimize import brentq

EXACT = PerceptionErrorModel().exact()
ROAD = Road.from_segments(
    [
        (150.0, 0.0, 0.0),
        (120.0, 0.0, 1 / 400),
        (400.0, 1 / 400, 1 / 400),
        (150.0, 1 / 400, -1 / 600),
        (600.0, -1 / 600, -1 / 600),
        (2000.0, -1 / 600, 0.0),
    ],
    heading0=2.9,  # the heading wraps past +pi on the first curve
)


def truth_at(truth: SyntheticTruth, section: PreparedSection) -> dict[str, np.ndarray]:
    t = section.t - truth.start_ns / 1e9
    fine = np.linspace(0.0, t[-1], 40001)
    speed = truth.speed(fine)
    s_fine = np.concatenate(([0.0], np.cumsum((speed[1:] + speed[:-1]) / 2 * np.diff(fine))))
    s = np.interp(t, fine, s_fine)
    return {
        "s": s,
        "theta": truth.road.heading(s),
        "kappa": truth.road.curvature(s),
        "kappa_dot": truth.road.curvature_slope(s) * truth.speed(t),
        "speed": truth.speed(t),
    }


def rms(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2)))


@pytest.fixture(scope="module")
def noisy_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SyntheticTruth]:
    drive, truth = synthetic_drive(
        7, SyntheticDriveOptions(duration_s=50.0), road=ROAD, speed=SpeedProfile(24.0, 2.0, 40.0)
    )
    path = write_raw_bag(tmp_path_factory.mktemp("bags") / "noisy", drive)
    return path, truth


def test_prepare_recovers_known_truth_from_a_bag(noisy_bag: tuple[Path, SyntheticTruth]) -> None:
    """Measured here: RMS errors 1e-4 rad (theta), 2e-5 1/m (kappa), 1e-4 1/(m s)
    (kappa_dot, KF + RTS), delta_d within 1 cm of the exact projection."""
    path, truth = noisy_bag
    prepared = prepare_drive(read_raw_bag(path), "noisy")
    assert prepared.sections
    s_grid, xy, heading = road_positions(truth.road, 2000.0)
    centre = CentreLine(s_grid, xy, heading)
    drive = read_raw_bag(path)
    lane_stamps = np.array([lane.stamp_ns for lane in drive.lanes])
    for section in prepared.sections:
        exact = truth_at(truth, section)
        assert rms(section.ref_true[:, 0] - exact["theta"]) < 5e-4
        assert rms(section.ref_true[:, 1] - exact["kappa"]) <= 2e-4
        assert rms(section.ref_true[:, 2] - exact["kappa_dot"]) < 3e-4
        np.testing.assert_allclose(section.v_sim, exact["speed"], rtol=1e-6)
        # delta_d against the exact road point projected onto the lane estimate.
        rows_ns = np.round(section.t * 1e9).astype(np.int64)
        lane_index = np.searchsorted(lane_stamps, rows_ns, side="right") - 1
        true_offsets = [
            reference_switch_offset(centre.at(s)[0], drive.lanes[i].points_xy)
            for s, i in zip(exact["s"], lane_index, strict=True)
        ]
        assert np.max(np.abs(section.delta_d - true_offsets)) <= 0.05
        assert np.std(section.delta_d) > 0.03  # the estimate is noisy, not the truth


def test_exact_lane_estimate_gives_no_offset_and_the_true_reference(tmp_path: Path) -> None:
    drive, truth = synthetic_drive(
        2, SyntheticDriveOptions(duration_s=30.0), EXACT, road=ROAD, speed=SpeedProfile(20.0)
    )
    prepared = prepare_drive(read_raw_bag(write_raw_bag(tmp_path / "exact", drive)), "exact")
    for section in prepared.sections:
        assert np.max(np.abs(section.delta_d)) <= 0.05
        exact = truth_at(truth, section)
        assert rms(section.ref_plan[:, 0, 1] - exact["kappa"]) <= 2e-4
        # The planned positions follow the recorded future: the estimated
        # curvature along the horizon is the road's curvature there.
        s_plan = exact["s"][:, None] + np.concatenate(
            (np.zeros((section.steps, 1)), np.cumsum(section.v_plan * 0.1, axis=1)), axis=1
        )
        assert rms(section.ref_plan[:, :, 1] - truth.road.curvature(s_plan)) <= 2e-4


def test_sections_split_at_gaps_and_standstill_and_respect_lengths() -> None:
    drive, _ = synthetic_drive(3, SyntheticDriveOptions(duration_s=150.0), speed=SpeedProfile(25.0))
    odo = drive.odometry
    t = (odo.stamp_ns - odo.stamp_ns[0]) / 1e9
    keep = (t < 40.0) | (t > 42.0)  # a 2 s odometry gap
    slow = (t > 90.0) & (t < 95.0)  # standstill (crawling) for 5 s
    speed = np.where(slow, 0.3, odo.speed_mps)
    track = OdometryTrack(
        stamp_ns=odo.stamp_ns[keep],
        x_m=odo.x_m[keep],
        y_m=odo.y_m[keep],
        yaw_rad=odo.yaw_rad[keep],
        speed_mps=speed[keep],
        yaw_rate_radps=odo.yaw_rate_radps[keep],
    )
    prepared = prepare_drive(RawDrive(track, drive.lanes, [], None), "gaps")
    t0 = odo.stamp_ns[0] / 1e9
    for section in prepared.sections:
        start, end = section.t[0] - t0, section.t[-1] - t0
        assert 6.0 - 1e-9 <= end - start <= 60.0 + 1e-9
        # No section's rows or horizons reach into the gap or the standstill.
        assert not (start < 42.0 and end + 3.0 > 40.0)
        assert not (start < 95.0 and end + 3.0 > 90.0)
    assert prepared.invalid_rows["odometry_gap"] > 0
    assert prepared.invalid_rows["standstill"] > 0
    # Degraded (45 m) views at 90 km/h are continued, not cut: one section
    # before the gap, one between gap and standstill, one after it.
    assert prepared.invalid_rows["lane_too_short"] == 0
    assert len(prepared.sections) == 3


def test_degraded_views_at_highway_speed_are_continued_short_ones_cut() -> None:
    """A 45 m view at 90 km/h (the horizon reaches 80 m from the lane's first point)
    is continued as its fitted cubic (at most 50 m); a 20 m view would need 55 m."""
    speed = SpeedProfile(25.0)
    options = SyntheticDriveOptions(duration_s=30.0)
    degraded = replace(PerceptionErrorModel(), view_range_m=45.0, degraded_view_range_m=45.0)
    drive, _ = synthetic_drive(4, options, degraded, road=ROAD, speed=speed)
    prepared = prepare_drive(drive, "degraded")
    assert prepared.invalid_rows["lane_too_short"] == 0
    assert prepared.continued_rows["beyond_last_point"] == sum(s.steps for s in prepared.sections)
    short = replace(degraded, view_range_m=20.0, degraded_view_range_m=20.0)
    drive, _ = synthetic_drive(4, options, short, road=ROAD, speed=speed)
    with pytest.raises(PrepareError, match=r"short: no section .*'lane_too_short': \d+"):
        prepare_drive(drive, "short")


# A vehicle driving straight (its smoothed path is its odometry) sees camera
# lanes: cubics c0 + c1 x + c2 x^2 + c3 x^3 in its frame at each lane stamp.
CAMERA_SPEED_MPS = 25.0
CAMERA_YAW_RAD = 2.4


def camera_coefficients(t: float) -> np.ndarray:
    return np.array(
        [
            0.4 * math.sin(0.3 * t),
            0.02 * math.cos(0.2 * t),
            math.sin(0.15 * t) / 600,
            1e-5 * math.cos(0.1 * t),
        ]
    )


def camera_drive(duration_s: float, start_m: float, view_m: float) -> RawDrive:
    """Odometry at 50 Hz, lanes at 10 Hz sampled every 1.5 m from start_m to view_m."""
    t = np.arange(0.0, duration_s + 1e-9, 0.02)
    stamps = 1_700_000_000 * NS_PER_S + np.round(t * NS_PER_S).astype(np.int64)
    direction = np.array([math.cos(CAMERA_YAW_RAD), math.sin(CAMERA_YAW_RAD)])
    xy = np.array([120.0, -40.0]) + CAMERA_SPEED_MPS * t[:, None] * direction
    odometry = OdometryTrack(
        stamp_ns=stamps,
        x_m=xy[:, 0],
        y_m=xy[:, 1],
        yaw_rad=np.full(t.size, CAMERA_YAW_RAD),
        speed_mps=np.full(t.size, CAMERA_SPEED_MPS),
        yaw_rate_radps=np.zeros(t.size),
    )
    c, s = math.cos(CAMERA_YAW_RAD), math.sin(CAMERA_YAW_RAD)
    lanes = []
    for k in range(0, t.size, 5):
        x = np.arange(start_m, view_m + 1e-9, 1.5)
        y = Polynomial(camera_coefficients(t[k]))(x)
        points = xy[k] + np.column_stack([c * x - s * y, s * x + c * y])
        lanes.append(LaneModel(int(stamps[k]), points, np.zeros(x.size)))
    return RawDrive(odometry, lanes, [], None)


def exact_camera_reading(t: float, ahead_m: np.ndarray) -> tuple[float, np.ndarray]:
    """delta_d of the vehicle (the frame's origin) and [theta, kappa, dkappa/ds] at
    ``ahead_m`` from its foot on the cubic seen at t."""
    y = Polynomial(camera_coefficients(t))
    y1, y2, y3 = (y.deriv(m) for m in (1, 2, 3))
    xf = brentq(lambda x: x + y(x) * y1(x), -5.0, 5.0, xtol=1e-14)
    offset = float(-np.array([xf, y(xf)]) @ np.array([-y1(xf), 1.0]) / math.hypot(1, y1(xf)))

    def arc(x: float) -> float:
        return quad(lambda u: math.hypot(1.0, y1(u)), xf, x, epsabs=1e-13, epsrel=1e-13)[0]

    reference = []
    for a in ahead_m:
        x = brentq(lambda x, a=a: arc(x) - a, xf - 1.0, xf + a + 1.0, xtol=1e-13)
        g = 1.0 + y1(x) ** 2
        slope = (y3(x) / g**1.5 - 3 * y1(x) * y2(x) ** 2 / g**2.5) / math.sqrt(g)
        reference.append([CAMERA_YAW_RAD + math.atan(y1(x)), y2(x) / g**1.5, slope])
    return offset, np.array(reference)


@pytest.mark.parametrize(("start_m", "view_m"), [(-5.0, 100.0), (0.0, 60.0), (5.0, 45.0)])
def test_camera_cubic_lanes_give_their_exact_reference(start_m: float, view_m: float) -> None:
    """ref_plan and delta_d of lanes that are known cubics in the vehicle frame, starting
    behind, at and ahead of the vehicle (45 m: continued beyond the view). Measured:
    3e-9 rad, 5e-11 1/m, 2e-11 1/(m s) and 1e-8 m, whatever the lane's start and view."""
    prepared = prepare_drive(camera_drive(12.0, start_m, view_m), "camera")
    (section,) = prepared.sections
    ahead = np.concatenate(([0.0], np.cumsum(section.v_plan[0] * section.ts)))
    rows = range(0, section.steps, 7)
    exact = [exact_camera_reading(section.t[k] - section.t[0], ahead) for k in rows]
    to_rate = np.array([1.0, 1.0, CAMERA_SPEED_MPS])
    got = section.ref_plan[list(rows)]
    want = np.array([reference for _, reference in exact]) * to_rate
    got[:, :, 0] -= 2 * np.pi * np.round((got[:, :, 0] - want[:, :, 0]) / (2 * np.pi))
    np.testing.assert_allclose(got[:, :, 0], want[:, :, 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(got[:, :, 1], want[:, :, 1], rtol=0, atol=1e-10)
    np.testing.assert_allclose(got[:, :, 2], want[:, :, 2], rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        section.delta_d[list(rows)], [d for d, _ in exact], rtol=0, atol=5e-8
    )
    # Starting at the vehicle, the foot falls before the first point where c0 c1 > 0.
    before = {-5.0: 0, 5.0: section.steps}.get(
        start_m, prepared.continued_rows["before_first_point"]
    )
    assert prepared.continued_rows["before_first_point"] == before


def test_lanes_starting_farther_ahead_than_continued_are_cut() -> None:
    """15 m ahead of the vehicle: more than the 10 m a lane is continued backwards."""
    with pytest.raises(PrepareError, match=r"'lane_starts_ahead': \d+"):
        prepare_drive(camera_drive(12.0, 15.0, 100.0), "ahead")


def test_an_unreadable_lane_is_dropped_naming_drive_topic_and_stamp() -> None:
    """Before issue 21 a reversed lane model failed the drive; now it is dropped, counted
    and named, and its rows plan with the lane model before it (0.1 s older)."""
    drive = camera_drive(12.0, 0.0, 60.0)
    bad = drive.lanes[3]
    lanes = list(drive.lanes)
    lanes[3] = LaneModel(bad.stamp_ns, bad.points_xy[::-1].copy(), bad.headings_rad)
    prepared = prepare_drive(
        RawDrive(drive.odometry, lanes, [], None), "reversed", lane_topic="/lanes"
    )
    assert prepared.dropped_lane_models == {"out_of_order": 1}
    example = prepared.dropped_lane_examples["out_of_order"]
    assert example.startswith(f"reversed: topic /lanes at stamp {stamp_text(bad.stamp_ns)}: ")
    assert "reversed" in example
    assert prepared.lane_time_lost_s == 0.0
    whole = prepare_drive(drive, "reversed")
    assert [s.steps for s in prepared.sections] == [s.steps for s in whole.sections]


def test_preparation_is_deterministic(noisy_bag: tuple[Path, SyntheticTruth]) -> None:
    path, _ = noisy_bag
    first = prepare_drive(read_raw_bag(path), "a").sections
    again = prepare_drive(read_raw_bag(path), "a").sections
    for x, y in zip(first, again, strict=True):
        for name, value in x.arrays().items():
            np.testing.assert_array_equal(value, y.arrays()[name], err_msg=name)


def test_bad_options_are_rejected() -> None:
    with pytest.raises(PrepareError, match="min section"):
        PrepareOptions(min_section_s=70.0)
    with pytest.raises(PrepareError, match=r"u_min < u_max"):
        PrepareOptions(u_min=1.0, u_max=1.0)


def test_too_short_drive_names_the_drive() -> None:
    drive, _ = synthetic_drive(5, SyntheticDriveOptions(duration_s=6.0))
    with pytest.raises(PrepareError, match=r"tiny: no section of at least 6\.0 s"):
        prepare_drive(drive, "tiny")


def test_section_names_tell_bags_of_the_same_name_apart(tmp_path: Path) -> None:
    for folder in ("a/va", "b/va", "vb"):
        (tmp_path / folder / "drive").mkdir(parents=True)
    (tmp_path / "x.mcap").write_bytes(b"")
    bags = [tmp_path / f / "drive" for f in ("a/va", "b/va", "vb")] + [tmp_path / "x.mcap"]
    assert section_names(bags) == ["a_va_drive", "b_va_drive", "vb_drive", "x"]
    assert section_names([tmp_path / "vb" / "drive"]) == ["drive"]
    with pytest.raises(PrepareError, match="is given twice"):
        section_names([tmp_path / "vb" / "drive", tmp_path / "vb" / ".." / "vb" / "drive"])
    (tmp_path / "vb" / "drive.mcap").write_bytes(b"")
    with pytest.raises(PrepareError, match="would both give sections drive_NNN"):
        section_names([tmp_path / "vb" / "drive", tmp_path / "vb" / "drive.mcap"])


def test_an_error_about_a_drive_cut_short_says_it_was_cut() -> None:
    drive = camera_drive(12.0, 0.0, 60.0)
    odometry = drive.odometry
    short = OdometryTrack(
        *(
            getattr(odometry, f)[:20]
            for f in ("stamp_ns", "x_m", "y_m", "yaw_rad", "speed_mps", "yaw_rate_radps")
        )
    )
    note = "bag b: b.mcap is truncated or corrupt (chunk at byte 43 is cut); read its 20"
    with pytest.raises(
        PrepareError, match=r"odometry spans .*; reading the bag: bag b: b\.mcap is"
    ):
        prepare_drive(RawDrive(short, drive.lanes, [note], None), "cut")
