"""A drive that stops and starts again (lat_sim.data.prepare, lat_sim.data.bag_reader):
a recorder logs speed 0.0 while the car stands; the bag is read, and the standstill splits
the drive into sections before and after it, each with a true reference as good as a
drive's that never stopped (README: standstill splits sections)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lat_sim.cli import prepare as prepare_cli
from lat_sim.closed_loop.section import load_sections
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import RawDrive
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.prepare import prepare_drive
from lat_sim.data.synthetic import Road

from ..drive_records import write_drive

STOP_S, GO_S = (20.0, 25.0)  # standing still from 20 s to 25 s
ROAD = Road.from_segments(
    [(150.0, 0.0, 0.0), (100.0, 0.0, 1 / 400), (2000.0, 1 / 400, 1 / 400)], heading0=0.5
)


class StopAndGo:
    """20 m/s, braking at 2 m/s^2 to a standstill (0.0 m/s exactly) at 20 s, standing for
    5 s, accelerating at 2 m/s^2 back to 20 m/s (a speed profile for synthetic_drive)."""

    mean_mps = 20.0
    amplitude_mps = 0.0

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        braking = np.clip(2.0 * (STOP_S - t), 0.0, 20.0)
        going = np.clip(2.0 * (t - GO_S), 0.0, 20.0)
        return np.where(t < GO_S, braking, going)


@pytest.fixture(scope="module")
def stop_and_go(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RawDrive]:
    """The drive as a recorder writes it (rosbags' own writer: the project's writer holds
    its own bags to speed > 0)."""
    options = SyntheticDriveOptions(duration_s=55.0, odometry_rate_hz=20.0)
    drive, _ = synthetic_drive(5, options, road=ROAD, speed=StopAndGo())
    assert drive.odometry.speed_mps.min() == 0.0
    return write_drive(tmp_path_factory.mktemp("stop") / "stop_and_go", drive), drive


def _true_heading(drive: RawDrive, t_bag_s: np.ndarray) -> np.ndarray:
    fine = np.linspace(0.0, 55.0, 55001)
    speed = StopAndGo()(fine)
    s = np.concatenate(([0.0], np.cumsum((speed[1:] + speed[:-1]) / 2 * np.diff(fine))))
    return ROAD.heading(np.interp(t_bag_s - drive.odometry.stamp_ns[0] / 1e9, fine, s))


def test_a_drive_that_stops_is_read_and_split_at_the_standstill(
    stop_and_go: tuple[Path, RawDrive], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    bag, drive = stop_and_go
    assert read_raw_bag(bag).odometry.speed_mps.min() == 0.0  # read, not rejected
    out = tmp_path / "prepared"
    assert prepare_cli.main([str(bag), "-o", str(out)]) == 0, capsys.readouterr().err
    sections = load_sections(out)
    t0 = drive.odometry.stamp_ns[0] / 1e9
    spans = [(s.t[0] - t0, s.t[-1] - t0) for s in sections]
    # Standing (< 1 m/s) from 19.5 s to 25.5 s; a section's horizon (3 s) ends before it.
    assert any(end + 3.0 <= 19.5 for _, end in spans), spans
    assert any(start >= 25.5 for start, _ in spans), spans
    for start, end in spans:
        assert end + 3.0 <= 19.5 or start >= 25.5, spans
    for section in sections:
        assert np.all(section.v_sim >= 1.0) and np.all(section.v_plan >= 1.0)


def test_each_stretch_between_standstills_has_its_own_true_reference(
    stop_and_go: tuple[Path, RawDrive],
) -> None:
    """Where the car stands the driven path has no direction; smoothed through it, the
    heading of the rows on either side was off by up to pi. Measured with the stretches
    smoothed apart: at most 3.2e-3 rad (in the first seconds after the start: the
    filter's speed-step model under 2 m/s^2), 1.5e-3 while braking, RMS 8e-4."""
    _, drive = stop_and_go
    prepared = prepare_drive(drive, "stop")
    assert prepared.invalid_rows["standstill"] > 0
    assert len(prepared.sections) >= 2
    for section in prepared.sections:
        error = section.ref_true[:, 0] - _true_heading(drive, section.t)
        error = (error + np.pi) % (2 * np.pi) - np.pi
        assert np.max(np.abs(error)) < 1e-2, section.name
        assert np.sqrt(np.mean(error**2)) < 3e-3, section.name
