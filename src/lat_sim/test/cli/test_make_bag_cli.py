"""``lat_sim make_bag`` (lat_sim.cli.make_bag): deterministic raw bags that read
back as what was asked; bad options in one line and nothing written. (The
committed sample bags are remade byte for byte in test/test_bags.py.)"""

from __future__ import annotations

from pathlib import Path

import pytest
from lat_sim.cli import make_bag as make_bag_cli
from lat_sim.data.bag_reader import read_raw_bag


def test_make_bag_is_deterministic_and_reads_back(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    for name in ("a", "b"):
        args = ["synthetic", "-o", str(tmp_path / name / "bag"), "--seed", "5", "--duration", "12"]
        assert make_bag_cli.main(args) == 0
    assert capsys.readouterr().out.split() == [str(tmp_path / n / "bag") for n in ("a", "b")]
    (a,) = (tmp_path / "a" / "bag").glob("*.mcap")
    (b,) = (tmp_path / "b" / "bag").glob("*.mcap")
    assert a.read_bytes() == b.read_bytes()
    drive = read_raw_bag(tmp_path / "a" / "bag")
    span_s = (drive.odometry.stamp_ns[-1] - drive.odometry.stamp_ns[0]) / 1e9
    assert span_s == pytest.approx(12.0)
    assert len(drive.lanes) == 121  # 10 lane models per s, both ends included


def test_lane_rate_and_sqlite3_storage(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    args = ["synthetic", "-o", str(out), "--duration", "6", "--lane-rate", "5"]
    assert make_bag_cli.main([*args, "--storage", "sqlite3"]) == 0
    assert list(out.glob("*.db3"))
    assert len(read_raw_bag(out).lanes) == 31


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["synthetic", "--duration", "2"], "--duration must be > 5 s, got 2.0"),
        (["synthetic", "--lane-rate", "0"], "--lane-rate must be > 0, got 0.0"),
        (["lidar"], "invalid choice: 'lidar'"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture, args: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as info:
        make_bag_cli.main([*args, "-o", str(tmp_path / "x")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "x").exists()


def test_missing_source_exits_1_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as info:
        make_bag_cli.main(
            ["udacity", "-o", str(tmp_path / "u"), "--source", str(tmp_path / "no.csv")]
        )
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no.csv" in err
    assert not (tmp_path / "u").exists()


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_an_existing_bag_is_refused_unless_overwrite_and_replaced_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "bag"
    base = ["synthetic", "-o", str(out), "--duration", "6"]
    assert make_bag_cli.main([*base, "--seed", "1"]) == 0
    before = _files(out)
    with pytest.raises(SystemExit) as info:
        make_bag_cli.main([*base, "--seed", "2"])
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1
    assert "already holds a bag (bag.mcap); pass --overwrite" in err
    assert _files(out) == before
    assert make_bag_cli.main([*base, "--seed", "2", "--overwrite"]) == 0
    assert _files(out) != before and sorted(_files(out)) == sorted(before)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # nothing left beside
    (out / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit):
        make_bag_cli.main([*base, "--overwrite"])
    assert "holds notes.txt, which is not part of a bag" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"


def test_an_interrupted_bag_leaves_the_old_one_and_a_killed_ones_leftovers_go(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "bag"
    base = ["synthetic", "-o", str(out), "--duration", "6"]
    assert make_bag_cli.main(base) == 0
    before = _files(out)
    real = make_bag_cli.write_raw_bag

    def half_then_ctrl_c(path: Path, *args: object, **kwargs: object) -> Path:
        real(path, *args, **kwargs)  # type: ignore[arg-type]  # a test double passed where the real type is declared
        with open(next(path.glob("*.mcap")), "r+b") as stream:
            stream.truncate(1000)  # what a kill leaves
        raise KeyboardInterrupt

    monkeypatch.setattr(make_bag_cli, "write_raw_bag", half_then_ctrl_c)
    with pytest.raises(SystemExit) as info:
        make_bag_cli.main([*base, "--seed", "3", "--overwrite"])
    err = capsys.readouterr().err
    assert info.value.code == 130 and err.count("\n") == 1 and "is as it was" in err
    assert _files(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    # A SIGKILLed writer's staging (its pid gone) is hidden, never read as the bag, and
    # the next run removes it.
    stale = tmp_path / ".bag.staging-999999999-x" / "bag"
    stale.mkdir(parents=True)
    (stale / "bag.mcap").write_bytes(b"\x89MCAP0\r\n")
    monkeypatch.setattr(make_bag_cli, "write_raw_bag", real)
    assert make_bag_cli.main([*base, "--seed", "3", "--overwrite"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_duration_of_a_real_drive_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as info:
        make_bag_cli.main(["comma", "-o", str(tmp_path / "c"), "--duration", "10"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert "--duration is for synthetic drives: a comma bag is as long as its recording" in err
    assert not (tmp_path / "c").exists()


def test_a_full_disk_is_one_line_naming_the_bag_not_its_staging(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from lat_sim.data import bag_writer

    def disk_full(file: Path) -> None:  # the last write of a bag: its chunk CRCs
        raise OSError(errno.ENOSPC, "No space left on device", str(file))

    monkeypatch.setattr(bag_writer, "write_chunk_crcs", disk_full)
    out = tmp_path / "bag"
    with pytest.raises(SystemExit) as exit_info:
        make_bag_cli.main(["synthetic", "--duration", "12", "-o", str(out)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 1 and err.count("\n") == 1
    assert f"cannot write bag {out}: No space left on device" in err, err
    assert "staging" not in err and "Errno" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []
