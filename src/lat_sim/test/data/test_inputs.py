"""Sections from what a user points at (lat_sim.data.inputs): prepared ``.npz``
files and folders as stored, raw bags prepared in memory, in the given order."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from lat_sim.closed_loop.section import PreparedSection, save_section
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.inputs import load_drive_sections
from lat_sim.data.prepare import prepare_drive
from lat_sim.data.synthetic import random_sections
from lat_sim.errors import SimError


def same(a: PreparedSection, b: PreparedSection) -> bool:
    other = b.arrays()  # the geometry arrays too, where the sections have them
    return (
        a.name == b.name
        and a.arrays().keys() == other.keys()
        and all(np.array_equal(v, other[k]) for k, v in a.arrays().items())
    )


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    drive, _ = synthetic_drive(4, SyntheticDriveOptions(duration_s=15.0))
    return write_raw_bag(tmp_path_factory.mktemp("raw") / "drive4", drive)


def test_files_folders_and_bags_in_the_given_order(tmp_path: Path, bag: Path) -> None:
    first, second, third = random_sections(111, 3, duration_s=(6.0, 6.0))
    single = save_section(first, tmp_path / "single" / "z_first.npz")
    save_section(second, tmp_path / "folder" / "b.npz")
    save_section(third, tmp_path / "folder" / "a.npz")
    loaded = load_drive_sections([tmp_path / "folder", bag, single])
    from_bag = prepare_drive(read_raw_bag(bag), "drive4").sections
    assert from_bag
    assert [s.name for s in loaded] == ["a", "b", *(s.name for s in from_bag), "z_first"]
    assert all(s.name.startswith("drive4") for s in from_bag)
    for got, want in zip(loaded[2:-1], from_bag, strict=True):
        assert same(got, want)
    assert np.array_equal(loaded[0].v_sim, third.v_sim)


def test_a_missing_path_is_an_error_naming_it(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="nowhere"):
        load_drive_sections([tmp_path / "nowhere"])


def test_bags_with_the_same_name_get_names_of_their_folders_too(tmp_path: Path, bag: Path) -> None:
    """Before, va/drive and vb/drive both gave drive_000: one hid the other wherever
    sections are keyed by name (a prepared folder, a report)."""
    for folder in ("va", "vb"):
        shutil.copytree(bag, tmp_path / folder / "drive")
    loaded = load_drive_sections([tmp_path / "va" / "drive", tmp_path / "vb" / "drive", bag])
    names = [s.name for s in loaded]
    assert len(set(names)) == len(names)
    assert {n.rsplit("_", 1)[0] for n in names} == {"va_drive", "vb_drive", "drive4"}


def test_a_truncated_bag_is_told_with_the_time_lost(tmp_path: Path, bag: Path) -> None:
    """replay and play say so on stderr through ``warn``; a whole bag says nothing."""
    from ..bag_samples import truncate

    told: list[str] = []
    load_drive_sections([bag], told.append)
    assert told == []
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    (mcap,) = cut.glob("*.mcap")
    truncate(mcap, 0.7)
    sections = load_drive_sections([cut], told.append)
    assert sections and len(told) == 1
    assert told[0].startswith(f"bag {cut} is truncated (salvaged): read ") and "lost" in told[0]
