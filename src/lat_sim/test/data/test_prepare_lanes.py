"""prepare keeps every usable second (issue 21): unreadable lane models are dropped with
their reason, rows plan with the newest readable one within ``max_lane_age_s`` or are
cut alone, a lane turning back is read in part, and drives with on-ramps, stops, tight
turns and broken lane messages (bags written by rosbags' own writer) are prepared."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from lat_planner.lane_geometry import LaneGeometryError, LanePath, LaneReaderOptions
from lat_planner.stamps_and_frames import NS_PER_S
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import RawDrive
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.perception import PerceptionErrorModel
from lat_sim.data.prepare import PrepareError, PrepareOptions, prepare_drive

from .. import hard_drives
from ..drive_records import write_drive

N = PrepareOptions().horizon_steps
TS = PrepareOptions().sample_time_s
BROKEN_REASON = {"nan": "not_finite", "too_few_points": "too_few_points"}
BROKEN_REASON["out_of_order"] = "out_of_order"


def rows_by_stamp(sections: list[PreparedSection]) -> dict[int, tuple[np.ndarray, ...]]:
    """Every row of the sections by its stamp: what a row plans with."""
    rows = {}
    for s in sections:
        assert s.geometry is not None
        for k, stamp in enumerate(s.geometry.row_stamps.tolist()):
            rows[stamp] = (s.ref_plan[k], s.delta_d[k], s.v_plan[k], s.ref_true[k])
    return rows


def lane_stamp_of_rows(sections: list[PreparedSection]) -> dict[int, int]:
    out = {}
    for s in sections:
        assert s.geometry is not None
        lanes = s.geometry.lane_stamps[s.geometry.lane_of_row]
        out.update(zip(s.geometry.row_stamps.tolist(), lanes.tolist(), strict=True))
    return out


@pytest.fixture(scope="module")
def clean() -> RawDrive:
    drive, _ = synthetic_drive(4, SyntheticDriveOptions(duration_s=40.0))
    return drive


def break_lanes(drive: RawDrive, which: dict[int, str]) -> RawDrive:
    lanes = list(drive.lanes)
    for i, how in which.items():
        lanes[i] = hard_drives.broken(lanes[i], how)
    return RawDrive(drive.odometry, lanes, [], None)


BROKEN = {100: "nan", 200: "too_few_points", 300: "out_of_order"}


def test_a_few_unreadable_lane_messages_lose_only_their_rows(clean: RawDrive) -> None:
    """With lanes at the row rate and a lane age of half a step, each row needs its own
    lane model: a dropped one cuts its row, and only that row."""
    options = PrepareOptions(max_lane_age_s=0.05)
    whole = prepare_drive(clean, "d", options)
    cut = prepare_drive(break_lanes(clean, BROKEN), "d", options)
    assert cut.dropped_lane_models == {"not_finite": 1, "too_few_points": 1, "out_of_order": 1}
    assert cut.invalid_rows["no_usable_lane_model"] == 3
    # Each lost row costs the step into it and the step out of it.
    assert cut.lane_time_lost_s == pytest.approx(whole.duration_s - cut.duration_s)
    assert cut.lane_time_lost_s == pytest.approx(3 * 2 * TS)
    before, after = rows_by_stamp(whole.sections), rows_by_stamp(cut.sections)
    lost = {clean.lanes[i].stamp_ns for i in BROKEN}
    assert lost <= set(before)
    assert set(before) - set(after) == lost
    assert len(cut.sections) == len(whole.sections) + 3  # split at each lost row
    for stamp, row in after.items():  # every other row plans as it did, to the bit
        for got, want in zip(row, before[stamp], strict=True):
            np.testing.assert_array_equal(got, want)


def test_the_time_lost_counts_a_piece_left_too_short(clean: RawDrive) -> None:
    """A row lost 3 s into the drive leaves 3 s before it, less than a section (6 s)."""
    options = PrepareOptions(max_lane_age_s=0.05)
    whole = prepare_drive(clean, "d", options)
    cut = prepare_drive(break_lanes(clean, {30: "nan"}), "d", options)
    assert cut.lane_time_lost_s == pytest.approx(whole.duration_s - cut.duration_s)
    assert cut.lane_time_lost_s == pytest.approx(31 * TS)  # 29 steps before, 2 at the row


def test_a_dropped_lane_message_costs_no_row_where_the_one_before_is_fresh(
    clean: RawDrive,
) -> None:
    """The default lane age (0.5 s): the rows of a dropped lane model plan with the one
    before it (0.1 s older); the sections are the same, the other rows bit for bit."""
    whole = prepare_drive(clean, "d")
    kept = prepare_drive(break_lanes(clean, BROKEN), "d")
    assert kept.dropped_lane_models == {"not_finite": 1, "too_few_points": 1, "out_of_order": 1}
    assert kept.lane_time_lost_s == 0.0
    assert [s.steps for s in kept.sections] == [s.steps for s in whole.sections]
    before, after = rows_by_stamp(whole.sections), rows_by_stamp(kept.sections)
    used = lane_stamp_of_rows(kept.sections)
    for i in BROKEN:
        stamp = clean.lanes[i].stamp_ns
        assert used[stamp] == clean.lanes[i - 1].stamp_ns
        assert not np.array_equal(after[stamp][0], before[stamp][0])
    dropped = {clean.lanes[i].stamp_ns for i in BROKEN}
    for stamp, row in after.items():
        if stamp not in dropped:
            for got, want in zip(row, before[stamp], strict=True):
                np.testing.assert_array_equal(got, want)


def test_a_lane_that_fails_at_a_later_row_cuts_that_row_and_stays(
    clean: RawDrive, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A lane model already planned with is not dropped when a later row's foot is not
    found on it (the planner node skips such a cycle): that row is cut."""
    options = PrepareOptions(max_lane_age_s=0.25)
    thinned = RawDrive(clean.odometry, list(clean.lanes)[::2], [], None)  # 5 Hz: 2 rows each
    whole = prepare_drive(thinned, "d", options)
    second = thinned.lanes[100].stamp_ns + round(TS * NS_PER_S)  # its second row
    rows = rows_by_stamp(whole.sections)
    assert second in rows
    t0 = int(thinned.odometry.stamp_ns[0])
    k = round((second - t0) / NS_PER_S / TS)
    foot = LanePath.foot
    calls = {"n": 0}

    def failing_foot(self: LanePath, point_xy: np.ndarray) -> object:
        calls["n"] += 1
        if calls["n"] == k + 1:  # rows 0..k each ask for one foot
            raise LaneGeometryError("no foot (injected)", "no_foot")
        return foot(self, point_xy)

    monkeypatch.setattr(LanePath, "foot", failing_foot)
    cut = prepare_drive(thinned, "d", options)
    assert cut.invalid_rows["lane_unreadable_at_row"] == 1
    assert cut.dropped_lane_models == {}
    assert set(rows) - set(rows_by_stamp(cut.sections)) == {second}
    assert cut.lane_time_lost_s == pytest.approx(whole.duration_s - cut.duration_s)
    assert cut.lane_time_lost_s == pytest.approx(2 * TS)


def test_a_drive_fails_only_when_nothing_usable_is_left_naming_the_reasons(
    clean: RawDrive,
) -> None:
    every = {i: "nan" for i in range(len(clean.lanes))}
    with pytest.raises(PrepareError) as caught:
        prepare_drive(break_lanes(clean, every), "broken", lane_topic="/lanes")
    message = str(caught.value)
    assert "broken: no section of at least 6.0 s" in message
    assert "'no_usable_lane_model': " in message
    assert "lane models dropped: {'not_finite': " in message
    assert "first not_finite: broken: topic /lanes at stamp " in message
    assert "\n" not in message


# -- drives prepare once refused ----------------------------------------------------------


def needed_reasons(drive: RawDrive, ways: dict[int, str]) -> dict[str, int]:
    """The reasons of the broken lane models that a moving row needs (prepare reads a lane
    model only for a row that plans with it: not at a standstill, nor in the last N rows)."""
    track = drive.odometry
    end_ns = int(track.stamp_ns[-1]) - round(N * TS * NS_PER_S)
    counts: dict[str, int] = {}
    for i, how in ways.items():
        stamp = drive.lanes[i].stamp_ns
        speed = float(np.interp(stamp, track.stamp_ns, track.speed_mps))
        if speed >= 1.0 and stamp < end_ns:
            counts[BROKEN_REASON[how]] = counts.get(BROKEN_REASON[how], 0) + 1
    return counts


def heading_turn_rad(drive: RawDrive) -> float:
    """The largest turn of a lane model's points from its first chord to its last."""
    turns = []
    for lane in drive.lanes:
        (a, b), (c, d) = np.diff(lane.points_xy[[0, 1, -2, -1]], axis=0)[[0, 2]]
        turns.append(abs(math.atan2(a * d - b * c, a * c + b * d)))
    return max(turns)


# road, duration (s), top speed (m/s), stops, view (m): the on-ramp's 90 m view turns by
# 103 degrees on its loop.
HARD = {
    "on_ramp": (hard_drives.ON_RAMP, 60.0, 25.0, (), 90.0),
    "urban": (hard_drives.URBAN, 110.0, 13.9, hard_drives.URBAN_STOPS_M[:2], 80.0),
}


@pytest.fixture(scope="module")
def hard_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, RawDrive, dict]]:
    """The two drives with 1 % of their lane messages broken, as bags written by rosbags'
    own writer (the project's writer refuses such lanes)."""
    folder = tmp_path_factory.mktemp("hard")
    out = {}
    for name, (road, duration, v_max, stops, view) in HARD.items():
        drive = hard_drives.road_drive(road, duration, v_max, stops, view)
        broken, ways = hard_drives.with_broken_lanes(drive, every=100)
        out[name] = (write_drive(folder / name, broken), drive, ways)
    return out


@pytest.mark.parametrize("name", list(HARD))
def test_drives_with_on_ramps_stops_tight_turns_and_broken_lanes_are_prepared(
    hard_bags: dict[str, tuple[Path, RawDrive, dict]], name: str
) -> None:
    bag, drive, ways = hard_bags[name]
    raw = read_raw_bag(bag)
    assert len(raw.lanes) == len(drive.lanes)  # the broken messages are read, as recorded
    # What makes the drive hard: lanes turning back within the view, and for the urban
    # drive stops and 15 m turns.
    assert heading_turn_rad(drive) > math.pi / 2
    prepared = prepare_drive(raw, name)
    moving = hard_drives.moving_time_s(drive)
    assert prepared.duration_s >= 0.7 * moving
    assert prepared.dropped_lane_models == needed_reasons(drive, ways)
    assert sum(prepared.dropped_lane_models.values()) >= 3
    assert prepared.lane_models_read_in_part > 0
    assert prepared.lane_time_lost_s == 0.0
    if name == "urban":
        assert prepared.invalid_rows["standstill"] >= 2 * hard_drives.STOP_S / TS
        kappa = np.concatenate([s.ref_true[:, 1] for s in prepared.sections])
        assert np.max(np.abs(kappa)) > 0.8 / 15.0
    for section in prepared.sections:
        assert section.horizon_outside_m is not None


@pytest.mark.slow
def test_tune_and_evaluate_run_on_the_hard_drives(
    hard_bags: dict[str, tuple[Path, RawDrive, dict]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
) -> None:
    from lat_sim.cli import evaluate as evaluate_cli
    from lat_sim.cli import prepare as prepare_cli
    from lat_tuner.cli import tune as tune_cli

    bags = [str(bag) for bag, _, _ in hard_bags.values()]
    prepared = tmp_path / "prepared"
    assert prepare_cli.main([*bags, "-o", str(prepared)]) == 0
    summary = json.loads((prepared / "prepare.json").read_text())
    assert sum(summary["dropped_lane_models"].values()) >= 6
    assert summary["lane_models_read_in_part"] == sum(
        b["lane_models_read_in_part"] for b in summary["bags"]
    )
    printed = capsys.readouterr().out
    assert (
        f"read in part (up to where they turn back): {summary['lane_models_read_in_part']}"
        in printed
    )
    weights = ["--cfp", "1,1,1,1,1,1", "--dcfp", "1,1,1,1,1"]
    assert evaluate_cli.main(["--prepared", str(prepared), *weights, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["sections"]) == len(list(prepared.glob("*.npz")))
    assert math.isfinite(result["total_cost"]) and result["total_cost"] > 0
    out = tmp_path / "tune"
    args = ["--data", str(prepared), "--dcfp", "A", "--seed", "1", "--out", str(out)]
    assert tune_cli.main([*args, "--maxiter", "1", "--popsize", "1", "--no-plots", "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert math.isfinite(report["costs"]["train"]["tuned_planner"])


# -- no silent extrapolation --------------------------------------------------------------


@pytest.fixture(scope="module")
def short_view() -> RawDrive:
    """A camera that sees 40 m (30 m degraded): 3 s horizons at 40-100 km/h reach beyond."""
    camera = PerceptionErrorModel(view_range_m=40.0, degraded_view_range_m=30.0)
    drive, _ = synthetic_drive(2, SyntheticDriveOptions(duration_s=30.0), camera)
    return drive


def test_sections_keep_how_far_each_horizon_point_lies_beyond_the_view(
    short_view: RawDrive,
) -> None:
    prepared = prepare_drive(short_view, "short")
    outside = [s.horizon_outside_m for s in prepared.sections]
    assert all(o is not None for o in outside)
    rows = np.concatenate([o for o in outside if o is not None])
    assert np.count_nonzero(rows[:, -1] > 0) == prepared.continued_rows["beyond_last_point"] > 0
    assert np.count_nonzero(rows[:, 0] < 0) == prepared.continued_rows["before_first_point"]
    # Along a row the planned positions move on: beyond the view, farther each point.
    beyond = rows[rows[:, -1] > 0]
    assert np.all(np.diff(beyond, axis=1) >= 0)
    assert rows.max() <= PrepareOptions().lane.max_continuation_m
    assert [v.name for v in prepared.extrapolation] == prepared.section_names
    assert sum(v.beyond_view_points for v in prepared.extrapolation) == np.count_nonzero(rows > 0)


def test_the_continuation_limit_cuts_the_rows_that_would_extrapolate_farther(
    short_view: RawDrive,
) -> None:
    """Every row of this drive reads about 10 m beyond its view: a limit of 0.9 times the
    farthest cuts most of them, and with no section left the drive is refused, naming
    why."""
    free = prepare_drive(short_view, "short")
    farthest = max(v.max_beyond_view_m for v in free.extrapolation)
    assert free.invalid_rows["lane_too_short"] == 0
    options = PrepareOptions(lane=LaneReaderOptions(max_continuation_m=0.9 * farthest))
    with pytest.raises(PrepareError, match=r"'lane_too_short': \d{3}"):
        prepare_drive(short_view, "short", options)
    enough = PrepareOptions(lane=LaneReaderOptions(max_continuation_m=farthest))
    assert prepare_drive(short_view, "short", enough).section_names == free.section_names


# -- lanes readable before read as before -------------------------------------------------

BAGS = Path(__file__).resolve().parents[4] / "bags"
# Of each sample bag's sections, prepared before issue 21 (commit 3cb7adb): rows,
# sum |ref_plan|, sum |delta_d|, sum |ref_true|. The code of this commit gives every
# array of every section bit for bit (sha256 compared when it was written); the test
# holds them to 1e-12, which leaves room for a BLAS of another CPU and none for a change.
BEFORE_ISSUE_21 = {
    "comma2k19_example1_000": (570, 26994.90104980722, 20.60977008439464, 871.3196523322126),
    "synthetic_highway_000": (436, 42871.197905149136, 13.334308593972896, 1371.940604085385),
    "synthetic_highway_001": (435, 44805.43033440822, 19.701053591906568, 1444.201282097496),
    "udacity_hmb1_000": (543, 29805.36004250761, 24.17745616569955, 972.9778582070263),
    "udacity_hmb1_001": (543, 30402.316911431408, 14.841405791426888, 979.7619209342108),
    "udacity_hmb1_002": (542, 23914.66114262886, 20.64005899279949, 764.3500357725613),
    "udacity_hmb1_003": (543, 46126.95641891671, 14.946353097486664, 1463.1667590501838),
}


@pytest.mark.slow
@pytest.mark.parametrize("bag", ["comma2k19_example1", "synthetic_highway", "udacity_hmb1"])
def test_the_sample_bags_prepare_as_before(bag: str) -> None:
    prepared = prepare_drive(read_raw_bag(BAGS / bag), bag)
    assert prepared.dropped_lane_models == {} and prepared.lane_models_read_in_part == 0
    want = {name: v for name, v in BEFORE_ISSUE_21.items() if name.startswith(bag)}
    assert prepared.section_names == list(want)
    for section in prepared.sections:
        rows, *sums = want[section.name]
        assert section.steps == rows
        got = [np.abs(getattr(section, a)).sum() for a in ("ref_plan", "delta_d", "ref_true")]
        np.testing.assert_allclose(got, sums, rtol=1e-12, atol=0)
