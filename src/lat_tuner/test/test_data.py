"""Tuning data: given splits, splits made here, bags, and the data fingerprint; the
salvaged-bag warning from bags and from folders prepared from them."""

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from lat_sim.closed_loop.section import save_section
from lat_sim.data.split import PAPER_TEST_FRACTION
from lat_tuner.data import fingerprint, load_tuning_data
from lat_tuner.errors import TunerError

BAGS = Path(__file__).resolve().parents[3] / "bags"


@pytest.fixture
def flat(tmp_path: Path, small_data: tuple) -> Path:
    """All six sections in one folder: the split is made when loading."""
    for section in small_data[0] + small_data[1]:
        save_section(section, tmp_path / "flat" / f"{section.name}.npz")
    return tmp_path / "flat"


def _duration(sections: list) -> float:
    return sum((s.steps - 1) * s.ts for s in sections)


def test_a_prepared_split_is_used_as_given(prepared: Path, small_data: tuple) -> None:
    data = load_tuning_data([prepared])
    assert data.split == "given" and data.source == str(prepared)
    assert [s.name for s in data.train] == [s.name for s in small_data[0]]
    assert [s.name for s in data.test] == [s.name for s in small_data[1]]
    np.testing.assert_array_equal(data.train[0].delta_d, small_data[0][0].delta_d)


@pytest.mark.slow
def test_a_folder_of_sections_is_split_by_whole_sections(flat: Path, small_data: tuple) -> None:
    data = load_tuning_data([flat], seed=3)
    assert data.split == "made"
    names = sorted(s.name for s in data.train + data.test)
    assert names == sorted(s.name for s in small_data[0] + small_data[1])
    assert data.train and data.test
    again = load_tuning_data([flat], seed=3)
    assert [s.name for s in again.test] == [s.name for s in data.test]


@pytest.mark.slow
def test_the_test_fraction_sets_the_test_share(flat: Path) -> None:
    small = load_tuning_data([flat], test_fraction=0.2, seed=1)
    large = load_tuning_data([flat], test_fraction=0.7, seed=1)
    share = [_duration(d.test) / _duration(d.train + d.test) for d in (small, large)]
    assert share[0] < 0.45 < share[1]


@pytest.mark.parametrize("fraction", [1.0, -0.1, 1.5])
def test_a_test_fraction_outside_0_1_is_refused(flat: Path, fraction: float) -> None:
    with pytest.raises(
        TunerError,
        match=re.escape(f"test fraction must be 0 (no test set) or in (0, 1), got {fraction}"),
    ):
        load_tuning_data([flat], test_fraction=fraction)


def test_test_fraction_0_is_all_data_for_training(flat: Path) -> None:
    data = load_tuning_data([flat], test_fraction=0.0)
    assert data.test == [] and data.split == "none (no test set)"
    half = load_tuning_data([flat], test_fraction=0.5)
    assert len(data.train) == len(half.train) + len(half.test)


def test_the_data_records_the_test_share_asked_for(flat: Path, prepared: Path) -> None:
    """What report.json's small_split warning compares the split's share to."""
    assert load_tuning_data([flat]).test_fraction == PAPER_TEST_FRACTION
    assert load_tuning_data([flat], test_fraction=0.5).test_fraction == 0.5
    assert load_tuning_data([flat], test_fraction=0.0).test_fraction == 0.0
    assert load_tuning_data([prepared]).test_fraction is None  # given: none was asked


def test_a_test_fraction_for_a_given_split_is_refused(prepared: Path) -> None:
    with pytest.raises(TunerError, match=re.escape(f"{prepared} is already split into train/")):
        load_tuning_data([prepared], test_fraction=0.3)


def test_missing_and_empty_inputs_are_named(tmp_path: Path) -> None:
    with pytest.raises(TunerError, match=re.escape(f"{tmp_path / 'nope'}: no such file")):
        load_tuning_data([tmp_path / "nope"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(
        TunerError, match=re.escape("holds neither bags nor prepared .npz sections")
    ):
        load_tuning_data([tmp_path / "empty"])


@pytest.mark.slow
def test_a_raw_bag_is_prepared_and_split() -> None:
    bag = BAGS / "synthetic_highway"
    data = load_tuning_data([bag])
    assert data.split == "made" and data.train and data.test
    assert all(s.name.startswith("synthetic_highway") for s in data.train + data.test)


@pytest.mark.slow
def test_bags_with_the_same_name_all_reach_the_tuner(tmp_path: Path) -> None:
    import shutil

    for folder in ("va", "vb"):
        shutil.copytree(BAGS / "comma2k19_example1", tmp_path / folder / "drive")
    data = load_tuning_data([tmp_path / "va" / "drive", tmp_path / "vb" / "drive"], 0.0)
    names = [s.name for s in data.train]
    assert len(names) == len(set(names)) == 2, names
    assert names[0].startswith("va_drive") and names[1].startswith("vb_drive")


def test_the_fingerprint_follows_names_values_and_order(small_data: tuple) -> None:
    train, _ = small_data
    digest = fingerprint(train)
    assert re.fullmatch(r"[0-9a-f]{64}", digest)
    assert fingerprint(list(train)) == digest
    assert fingerprint(train[::-1]) != digest
    assert fingerprint(train[:-1]) != digest
    changed = train[0].__class__(**{**train[0].__dict__, "delta_d": train[0].delta_d + 1e-12})
    assert fingerprint([changed, *train[1:]]) != digest


@pytest.mark.parametrize(
    ("change", "what"),
    [
        (lambda s: s.with_horizon(20), "horizon N (30 and 20)"),
        (lambda s: dataclasses.replace(s, ts=0.05, t=s.t / 2), "sample time Ts (0.1 and 0.05)"),
        (lambda s: dataclasses.replace(s, u_max=0.5), "bound u_max (inf and 0.5)"),
    ],
)
def test_sections_one_planner_cannot_run_are_refused_naming_two(
    tmp_path: Path, small_data: tuple, change: object, what: str
) -> None:
    sections = list(small_data[0] + small_data[1])
    sections[3] = change(sections[3])  # type: ignore[operator]  # the wrapped callable is typed object in the test
    for section in sections:
        save_section(section, tmp_path / "mixed" / f"{section.name}.npz")
    first, other = sorted(s.name for s in sections)[0], sections[3].name
    first, other = (tmp_path / "mixed" / f"{name}.npz" for name in (first, other))  # by file
    with pytest.raises(TunerError, match=re.escape(f"{first} and {other} differ in their {what}")):
        load_tuning_data([tmp_path / "mixed"])


def test_a_folder_with_only_train_says_what_is_missing(prepared: Path) -> None:
    import shutil

    shutil.rmtree(prepared / "test")
    with pytest.raises(TunerError, match=r"holds train/ but no test/: give a folder with both"):
        load_tuning_data([prepared])


def _truncated_bag(folder: Path, keep_metadata: bool) -> Path:
    """A 40 s bag cut at 60 % of its file, as a killed writer or a cut copy leaves it."""
    from lat_sim.data.bag_writer import write_raw_bag
    from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive

    drive, _ = synthetic_drive(3, SyntheticDriveOptions(duration_s=40.0))
    bag = write_raw_bag(folder / ("cut" if keep_metadata else "killed"), drive)
    (file,) = bag.glob("*.mcap")
    with file.open("r+b") as stream:
        stream.truncate(int(file.stat().st_size * 0.6))
    if not keep_metadata:
        (bag / "metadata.yaml").unlink()
    return bag


@pytest.mark.parametrize("keep_metadata", [True, False])
def test_a_salvaged_bag_is_a_warning_with_the_time_lost(
    tmp_path: Path, keep_metadata: bool
) -> None:
    bag = _truncated_bag(tmp_path, keep_metadata)
    data = load_tuning_data([bag], test_fraction=0.0)
    assert data.train  # what was read is used ...
    ((warning),) = data.warnings  # ... and said
    assert warning["kind"] == "salvaged_bag"
    assert f"bag {bag} is truncated (salvaged): " in warning["message"]
    if keep_metadata:
        read, whole, lost = (
            float(x)
            for x in re.findall(
                r"read ([\d.]+) s of its ([\d.]+) s: ([\d.]+) s", warning["message"]
            )[0]
        )
        assert whole == pytest.approx(40.0, abs=0.1) and lost == pytest.approx(whole - read)
        assert 10.0 < lost < 30.0
    else:
        assert "how long it was is not recorded: no metadata.yaml" in warning["message"]
    whole = load_tuning_data([BAGS / "synthetic_highway"], test_fraction=0.0)
    assert whole.warnings == ()


def _prepare(bags: list[Path], out: Path, *flags: str) -> Path:
    from lat_sim.cli.prepare import main as prepare

    assert prepare([*map(str, bags), "-o", str(out), *flags]) == 0
    return out


@pytest.mark.parametrize("keep_metadata", [True, False])
def test_a_folder_prepared_from_a_salvaged_bag_carries_its_warning(
    tmp_path: Path, keep_metadata: bool, capsys: pytest.CaptureFixture
) -> None:
    """tune --data FOLDER (and experiment) on a folder prepare made from a truncated bag
    warn as if they had read the bag: prepare.json records what was lost per bag."""
    bag = _truncated_bag(tmp_path, keep_metadata)
    from_bag = load_tuning_data([bag], test_fraction=0.0).warnings
    flat = _prepare([bag], tmp_path / "flat")
    (entry,) = json.loads((flat / "prepare.json").read_text())["bags"]
    assert entry["salvaged"]["read_s"] > 10.0
    assert (entry["salvaged"]["lost_s"] is None) is not keep_metadata
    assert load_tuning_data([flat], test_fraction=0.0).warnings == from_bag
    split = _prepare([bag, BAGS / "synthetic_highway"], tmp_path / "split", "--split")
    given = load_tuning_data([split])
    assert given.split == "given" and given.warnings == from_bag
    (warning,) = given.warnings
    assert warning["kind"] == "salvaged_bag"
    told = "of its 40.0 s: " if keep_metadata else "no metadata.yaml"  # the time lost
    assert told in warning["message"]


def test_a_folder_prepared_from_whole_bags_has_no_salvage_warning(tmp_path: Path) -> None:
    split = _prepare([BAGS / "synthetic_highway"], tmp_path / "split", "--split")
    (entry,) = json.loads((split / "prepare.json").read_text())["bags"]
    assert entry["salvaged"] is None
    assert load_tuning_data([split]).warnings == ()
    (split / "prepare.json").write_text("{not json")
    with pytest.raises(TunerError, match=r"prepare\.json: not a prepare summary"):
        load_tuning_data([split])
