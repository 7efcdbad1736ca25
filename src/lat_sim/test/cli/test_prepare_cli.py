"""``lat_sim prepare`` (lat_sim.cli.prepare): raw bags to prepared sections,
optionally split into train/ and test/ with the KS statistics; a bad bag is one
line and nothing is written (``--skip-bad``: the good ones are, the bad ones listed);
no silent overwrite; the output is written
whole or not at all, never through a link, by one prepare at a time."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from lat_planner.stamps_and_frames import stamp_text
from lat_sim.cli import prepare as prepare_cli
from lat_sim.closed_loop.section import load_sections, save_section
from lat_sim.data.bag_types import BagTopics, LaneModel, OdometryTrack, RawDrive
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.perception import PerceptionErrorModel
from lat_sim.output_files import folder_lock


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("bags")
    paths = []
    for seed in range(4):
        drive, _ = synthetic_drive(seed, SyntheticDriveOptions(duration_s=14.0 + 3 * seed))
        paths.append(write_raw_bag(folder / f"drive{seed}", drive))
    return paths


@pytest.mark.slow
def test_split_writes_train_and_test_and_prints_ks(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "prepared"
    assert (
        prepare_cli.main([*map(str, bags), "-o", str(out), "--split", "--max-section", "15"]) == 0
    )
    printed = capsys.readouterr().out
    for state in ("speed_mps", "curvature_1pm", "curvature_rate_1pms", "delta_d_m"):
        assert state in printed
    train, test = load_sections(out / "train"), load_sections(out / "test")
    assert train and test
    assert not {s.name for s in train} & {s.name for s in test}
    summary = json.loads((out / "prepare.json").read_text())
    assert summary["split"]["test_duration_s"] == pytest.approx(
        sum((s.steps - 1) * s.ts for s in test)
    )
    assert len(summary["split"]["ks"]) == 4


def _short_bag(folder: Path) -> Path:
    """A bag too short to give a section."""
    drive, _ = synthetic_drive(9, SyntheticDriveOptions(duration_s=20.0))
    odo = drive.odometry
    short = OdometryTrack(
        stamp_ns=odo.stamp_ns[:20],
        x_m=odo.x_m[:20],
        y_m=odo.y_m[:20],
        yaw_rad=odo.yaw_rad[:20],
        speed_mps=odo.speed_mps[:20],
        yaw_rate_radps=odo.yaw_rate_radps[:20],
    )
    return write_raw_bag(folder / "short", RawDrive(short, drive.lanes[:3], [], None))


def _nan_odometry_bag(folder: Path) -> tuple[Path, str]:
    """A bag with a NaN speed in one odometry message (the reader names it)."""
    drive, _ = synthetic_drive(9, SyntheticDriveOptions(duration_s=20.0))
    odo = drive.odometry
    speed = odo.speed_mps.copy()
    speed[50] = np.nan
    nan = OdometryTrack(
        stamp_ns=odo.stamp_ns,
        x_m=odo.x_m,
        y_m=odo.y_m,
        yaw_rad=odo.yaw_rad,
        speed_mps=speed,
        yaw_rate_radps=odo.yaw_rate_radps,
    )
    from lat_sim.data import bag_writer

    with pytest.MonkeyPatch.context() as patch:  # the writer refuses NaN: let it through
        patch.setattr(bag_writer, "_check_drive", lambda *args: None)
        path = write_raw_bag(folder / "nan_odom", RawDrive(nan, drive.lanes, [], None))
    return path, f"{int(odo.stamp_ns[50]) / 1e9:.3f} s"


def test_a_bad_bag_fails_the_batch_and_changes_nothing(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "prepared"
    assert prepare_cli.main([str(bags[0]), "-o", str(out)]) == 0
    before = _tree(out)
    capsys.readouterr()
    bad, stamp = _nan_odometry_bag(tmp_path)
    for extra in ([], ["--split"]):
        with pytest.raises(SystemExit) as info:
            prepare_cli.main([str(bags[1]), str(bad), "-o", str(out), "--overwrite", *extra])
        err = capsys.readouterr().err
        assert info.value.code == 1 and err.count("\n") == 1, err
        assert f"bag {bad}: topic /vehicle/odom at " in err and stamp in err
        assert "twist.twist.linear.x is nan" in err
        assert "nothing written, the output is as it was (--skip-bad" in err
        assert _tree(out) == before and _beside(out) == []
    new = tmp_path / "new"
    with pytest.raises(SystemExit):
        prepare_cli.main([str(bags[1]), str(bad), "-o", str(new)])
    assert not new.exists() and sorted(p.name for p in tmp_path.iterdir()) == [
        "nan_odom",
        "prepared",
    ]


def test_skip_bad_writes_the_rest_and_lists_the_skipped_with_reasons(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    short = _short_bag(tmp_path)
    out = tmp_path / "prepared"
    status = prepare_cli.main([str(bags[0]), str(short), "-o", str(out), "--skip-bad"])
    captured = capsys.readouterr()
    assert status == 0
    assert captured.err.count("\n") == 1
    assert f"warning: skipped bag {short}: " in captured.err and "odometry spans" in captured.err
    assert load_sections(out)  # the good bag's sections are written
    (skipped,) = json.loads((out / "prepare.json").read_text())["skipped_bags"]
    assert skipped["bag"] == str(short) and "odometry spans" in skipped["reason"]
    assert "skipped 1 bags" in captured.out
    with pytest.raises(SystemExit) as info:  # nothing usable: still an error
        prepare_cli.main([str(short), "-o", str(tmp_path / "none"), "--skip-bad"])
    assert info.value.code == 1 and "no bag gave a section" in capsys.readouterr().err


def test_a_full_disk_is_one_line_before_any_bag(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture, full_disk: object
) -> None:
    full_disk.fill(tmp_path)  # type: ignore[attr-defined]  # the full_disk fixture is typed object
    with pytest.raises(SystemExit) as info:
        prepare_cli.main([str(bags[0]), "-o", str(tmp_path / "p"), "--split"])
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1
    assert f"cannot write to {tmp_path / 'p'}: No space left on device" in err
    assert list(tmp_path.iterdir()) == []


def test_a_disk_full_while_writing_names_the_output_and_is_never_a_skipped_bag(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture, full_disk: object
) -> None:
    out = tmp_path / "p"
    real = prepare_cli.save_section

    def fill_then_save(section: object, path: Path) -> Path:
        full_disk.fill(tmp_path)  # type: ignore[attr-defined]  # the full_disk fixture is typed object
        return real(section, path)  # type: ignore[arg-type]  # a test double passed where the real type is declared

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(prepare_cli, "save_section", fill_then_save)
        with pytest.raises(SystemExit) as info:
            prepare_cli.main([str(bags[0]), str(bags[1]), "-o", str(out), "--skip-bad"])
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1, err
    assert f"cannot write {out}/drive0_000.npz: No space left on device" in err
    assert "skipped" not in err and "staging" not in err
    assert list(tmp_path.iterdir()) == []


def test_missing_bag_and_existing_output(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as info:
        prepare_cli.main([str(tmp_path / "nope"), "-o", str(tmp_path / "out")])
    assert info.value.code == 1
    assert "nope" in capsys.readouterr().err
    out = tmp_path / "again"
    assert prepare_cli.main([str(bags[1]), "-o", str(out)]) == 0
    with pytest.raises(SystemExit):
        prepare_cli.main([str(bags[1]), "-o", str(out)])
    assert "already holds prepared sections (drive1_000.npz); pass --overwrite" in (
        capsys.readouterr().err
    )
    assert prepare_cli.main([str(bags[1]), "-o", str(out), "--overwrite"]) == 0


# -- names, atomic output, links, lock, interrupts, truncated and bad bags -------------


_PREPARED: dict[tuple[str, str], object] = {}


@pytest.fixture
def cached_prepare(monkeypatch: pytest.MonkeyPatch) -> None:
    """prepare_drive remembered per bag and name: these tests are about writing the output,
    and preparing the same bags again costs seconds."""
    prepare = prepare_cli.prepare_drive

    def remembered(drive, name, options, *, on_section=None, **kwargs):
        key = (str(drive.source), name)
        if key not in _PREPARED:
            _PREPARED[key] = prepare(drive, name, options, **kwargs)
        prepared = _PREPARED[key]
        if on_section is None:
            return prepared
        for section in prepared.sections:  # as prepare_drive hands them over
            on_section(section)
        return prepared._replace(sections=[])

    monkeypatch.setattr(prepare_cli, "prepare_drive", remembered)


def _exit_status(argv: list[str]) -> int | str:
    """prepare's exit status; an interrupt that escapes it is a failure, not the end of
    the test session."""
    try:
        return prepare_cli.main(argv)
    except SystemExit as stop:
        return stop.code
    except KeyboardInterrupt:
        return "KeyboardInterrupt escaped"


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file under folder (links not followed) -> its bytes."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def _beside(out: Path) -> list[str]:
    """What prepare left beside its output: a staging folder, a lock file."""
    return sorted(p.name for p in out.parent.glob(f".{out.name}.*"))


def test_bags_with_the_same_name_get_all_their_sections(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """va/drive and vb/drive: before, '2 sections' were printed and one was written."""
    for folder, bag in (("va", bags[0]), ("vb", bags[1])):
        shutil.copytree(bag, tmp_path / folder / "drive")
    out = tmp_path / "prepared"
    assert (
        prepare_cli.main(
            [str(tmp_path / "va" / "drive"), str(tmp_path / "vb" / "drive"), "-o", str(out)]
        )
        == 0
    )
    printed = int(capsys.readouterr().out.split()[0])
    names = sorted(p.name for p in out.glob("*.npz"))
    assert len(names) == printed == 2
    assert names == ["va_drive_000.npz", "vb_drive_000.npz"]
    summary = json.loads((out / "prepare.json").read_text())
    assert [b["sections"] for b in summary["bags"]] == [["va_drive_000"], ["vb_drive_000"]]


def test_a_bag_given_twice_is_refused(bags: list[Path], tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        prepare_cli.main([str(bags[0]), str(bags[0]) + "/", "-o", str(tmp_path / "out")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is given twice" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("split", [False, True])
@pytest.mark.usefixtures("cached_prepare")
def test_a_failed_overwrite_keeps_the_old_output(
    bags: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys, split: bool
) -> None:
    """Before, --overwrite deleted the old sections first: a failed write left nothing
    (and the old prepare.json)."""
    out = tmp_path / "prepared"
    extra = ["--split"] if split else []
    assert prepare_cli.main([str(bags[0]), str(bags[1]), "-o", str(out), *extra]) == 0
    before = _tree(out)
    written: list[Path] = []

    def fail_on_the_second(section, path):
        if written:
            raise OSError(28, "No space left on device")
        written.append(save_section(section, path))

    monkeypatch.setattr(prepare_cli, "save_section", fail_on_the_second)
    with pytest.raises(SystemExit) as info:
        prepare_cli.main([*map(str, bags[1:]), "-o", str(out), "--overwrite", *extra])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert _tree(out) == before
    assert _beside(out) == []  # the staging folder is gone


@pytest.mark.usefixtures("cached_prepare")
def test_an_interrupt_while_writing_keeps_the_old_output(
    bags: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    out = tmp_path / "prepared"
    assert prepare_cli.main([str(bags[0]), "-o", str(out)]) == 0
    before = _tree(out)

    def interrupted(section, path):
        raise KeyboardInterrupt

    monkeypatch.setattr(prepare_cli, "save_section", interrupted)
    assert _exit_status([str(bags[1]), "-o", str(out), "--overwrite"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err
    assert _tree(out) == before and _beside(out) == []


def test_an_interrupt_while_the_bags_load_writes_nothing(
    bags: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(prepare_cli, "read_raw_bag", interrupted)
    out = tmp_path / "prepared"
    assert _exit_status([str(bags[0]), "-o", str(out)]) == 130
    assert (
        capsys.readouterr().err == "lat_sim prepare: error: interrupted; the output is as it was\n"
    )
    assert not out.exists() and _beside(out) == []


@pytest.mark.usefixtures("cached_prepare")
def test_overwrite_replaces_the_whole_output(bags: list[Path], tmp_path: Path) -> None:
    """A split output overwritten by an unsplit one: no stale train/ is left beside it."""
    out = tmp_path / "prepared"
    assert prepare_cli.main([str(bags[0]), str(bags[1]), "-o", str(out), "--split"]) == 0
    assert prepare_cli.main([str(bags[2]), "-o", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["drive2_000.npz", "prepare.json"]
    assert _beside(out) == []


def test_a_symlinked_train_folder_is_neither_written_through_nor_emptied(
    bags: list[Path], tmp_path: Path, capsys
) -> None:
    """Before, --overwrite deleted the .npz files in the link's target, and a link to an
    empty folder was written through."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    keep = elsewhere / "precious.npz"
    keep.write_bytes(b"not prepare's")
    out = tmp_path / "prepared"
    out.mkdir()
    (out / "train").symlink_to(elsewhere, target_is_directory=True)
    for extra in ([], ["--overwrite"]):
        with pytest.raises(SystemExit) as info:
            prepare_cli.main([str(bags[0]), str(bags[1]), "-o", str(out), "--split", *extra])
        assert info.value.code == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "train is a symbolic link" in err
        assert sorted(p.name for p in elsewhere.iterdir()) == ["precious.npz"]
        assert keep.read_bytes() == b"not prepare's"


def test_an_output_holding_other_files_is_refused(bags: list[Path], tmp_path: Path, capsys) -> None:
    out = tmp_path / "prepared"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for extra in ([], ["--overwrite"]):
        with pytest.raises(SystemExit) as info:
            prepare_cli.main([str(bags[0]), "-o", str(out), *extra])
        assert info.value.code == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "holds notes.txt, which prepare does not write" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


@pytest.mark.usefixtures("cached_prepare")
def test_an_output_link_is_followed_to_its_folder(bags: list[Path], tmp_path: Path) -> None:
    real = tmp_path / "disk" / "prepared"
    real.mkdir(parents=True)
    link = tmp_path / "prepared"
    link.symlink_to(real, target_is_directory=True)
    assert prepare_cli.main([str(bags[0]), "-o", str(link)]) == 0
    assert prepare_cli.main([str(bags[1]), "-o", str(link), "--overwrite"]) == 0
    assert link.is_symlink()
    assert sorted(p.name for p in real.iterdir()) == ["drive1_000.npz", "prepare.json"]


def test_a_second_prepare_into_the_same_output_names_the_first(
    bags: list[Path], tmp_path: Path, capsys
) -> None:
    out = tmp_path / "prepared"
    with folder_lock(out.resolve(), "lat_sim prepare"):
        with pytest.raises(SystemExit) as info:
            prepare_cli.main([str(bags[0]), "-o", str(out)])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"is being written by lat_sim prepare (pid {os.getpid()} on " in err
    assert not out.exists()
    assert prepare_cli.main([str(bags[0]), "-o", str(out)]) == 0  # released


def _cut(bag: Path, fraction: float, folder: Path) -> Path:
    """A copy of bag with its storage file cut to fraction of its bytes."""
    cut = shutil.copytree(bag, folder / f"{bag.name}_cut")
    (mcap,) = cut.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * fraction)])
    return cut


@pytest.mark.slow
@pytest.mark.parametrize("fraction", [0.05, 0.1])
def test_a_truncated_bag_says_so_in_its_error(
    tmp_path: Path, capsys: pytest.CaptureFixture, fraction: float
) -> None:
    """Before: 'no section of at least 6 s' (or 'odometry spans ...'), not a word of the
    file being cut; the salvage's warning is now part of the error."""
    drive, _ = synthetic_drive(3, SyntheticDriveOptions(duration_s=60.0))
    cut = _cut(write_raw_bag(tmp_path / "drive", drive), fraction, tmp_path)
    with pytest.raises(SystemExit) as info:
        prepare_cli.main([str(cut), "-o", str(tmp_path / "out")])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"bag {cut}: " in err
    assert "no section of at least 6.0 s" in err or "odometry spans" in err
    assert "is truncated or corrupt" in err and "nothing written" in err
    assert not (tmp_path / "out").exists()


def _lane_drive(change: str) -> RawDrive:
    drive, _ = synthetic_drive(6, SyntheticDriveOptions(duration_s=15.0))
    lanes = list(drive.lanes)
    bad = lanes[20]
    points = (
        bad.points_xy[::-1].copy()
        if change == "reversed"
        else np.repeat(bad.points_xy[:1], len(bad.points_xy), axis=0)
    )
    lanes[20] = LaneModel(bad.stamp_ns, points, bad.headings_rad)
    return RawDrive(drive.odometry, lanes, [], None)


@pytest.mark.parametrize(
    ("change", "reason", "problem"),
    [
        ("reversed", "out_of_order", "does not lie ahead of point"),
        ("coincident", "too_few_points", "1 distinct point"),
    ],
)
def test_a_bad_lane_model_is_dropped_and_counted_naming_bag_topic_and_stamp(
    tmp_path: Path, capsys: pytest.CaptureFixture, change: str, reason: str, problem: str
) -> None:
    """Before issue 21 one bad lane model failed the bag; now prepare.json and the printed
    summary count it, and its example names bag, topic and stamp."""
    drive = _lane_drive(change)
    topics = BagTopics(lane_model="/camera/lane")
    bag = write_raw_bag(tmp_path / change, drive, topics=topics)
    out = tmp_path / "out"
    assert prepare_cli.main([str(bag), "-o", str(out), "--lane-topic", "/camera/lane"]) == 0
    printed = capsys.readouterr().out
    assert f"lane models dropped: 1 ({reason} 1); time lost 0.0 s" in printed
    summary = json.loads((out / "prepare.json").read_text())
    assert summary["dropped_lane_models"] == {reason: 1}
    assert summary["lane_time_lost_s"] == 0.0
    (report,) = summary["bags"]
    assert report["dropped_lane_models"] == {reason: 1}
    stamp = stamp_text(drive.lanes[20].stamp_ns)
    example = report["dropped_lane_examples"][reason]
    assert example.startswith(f"bag {bag}: topic /camera/lane at stamp {stamp}: lane model of ")
    assert problem in example


def test_prepare_json_gives_the_share_of_horizon_points_beyond_the_view(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    # A camera that sees 40 m: horizons of 3 s at 40-100 km/h reach beyond it.
    camera = PerceptionErrorModel(view_range_m=40.0, degraded_view_range_m=30.0)
    drive, _ = synthetic_drive(1, SyntheticDriveOptions(duration_s=17.0), camera)
    bag = write_raw_bag(tmp_path / "short_view", drive)
    out = tmp_path / "out"
    assert prepare_cli.main([str(bag), "-o", str(out)]) == 0
    summary = json.loads((out / "prepare.json").read_text())
    view = summary["extrapolation"]
    sections = load_sections(out)
    outside = np.concatenate([s.horizon_outside_m.ravel() for s in sections])
    assert view["horizon_points"] == outside.size
    assert view["beyond_view_points"] == np.count_nonzero(outside > 0) > 0
    assert view["beyond_view_share"] == pytest.approx(np.mean(outside > 0), abs=0)
    assert view["max_beyond_view_m"] == outside.max()
    assert [s["name"] for s in view["sections"]] == [s.name for s in sections]
    assert summary["bags"][0]["extrapolation"] == view  # one bag: its figures are all
    printed = capsys.readouterr().out
    assert f"horizon points beyond the lane view: {view['beyond_view_share']:.1%}" in printed


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--ts", "nan"], "--ts: must be a finite number"),
        (["--ts", "0"], "--ts must be in ["),
        (["--ts", "abc"], "--ts: not a number: 'abc'"),
        (["--max-section", "inf"], "--max-section: must be a finite number"),
        (["--horizon", "0"], "--horizon must be in [1, "),
        (["--min-section", "7", "--max-section", "6"], "need 0 < min section"),
        (["--split", "--test-fraction", "1.5"], "--test-fraction must be in (0, 1)"),
        (["--u-min", "1", "--u-max", "0"], "need u_min < u_max"),
    ],
)
def test_bad_numbers_are_one_line_and_exit_2(
    bags: list[Path], tmp_path: Path, capsys, args: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as info:
        prepare_cli.main([str(bags[0]), "-o", str(tmp_path / "out"), *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()
