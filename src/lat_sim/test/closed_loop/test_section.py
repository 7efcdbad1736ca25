import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from lat_sim.closed_loop.section import (
    ARRAY_NAMES,
    PreparedSection,
    load_section,
    load_sections,
    save_section,
)
from lat_sim.data.synthetic import LaneEstimateNoise, Road, SpeedProfile, synthetic_section
from lat_sim.errors import SectionFormatError


def good_arrays() -> dict[str, np.ndarray]:
    road = Road.from_segments([(2000.0, 0.0, 0.0)])
    section = synthetic_section("s", road, SpeedProfile(20.0), 12, horizon_steps=5)
    return section.arrays()


def write(tmp_path: Path, arrays: dict[str, np.ndarray], name: str = "bad.npz") -> Path:
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


def test_round_trip_keeps_every_array(tmp_path: Path) -> None:
    road = Road.from_segments([(500.0, 0.0, 0.002), (2000.0, 0.002, 0.002)])
    section = synthetic_section(
        "round", road, SpeedProfile(22.0, 1.0), 40, noise=LaneEstimateNoise(), seed=3
    )
    loaded = load_section(save_section(section, tmp_path / "round.npz"))
    assert loaded.name == "round"
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(section, name))
    with np.load(tmp_path / "round.npz") as data:
        assert set(data.files) == set(ARRAY_NAMES)


def test_directory_is_loaded_sorted_by_name(tmp_path: Path) -> None:
    arrays = good_arrays()
    for name in ("b.npz", "a.npz", "c.npz"):
        write(tmp_path, arrays, name)
    assert [s.name for s in load_sections(tmp_path)] == ["a", "b", "c"]


def corrupt(name: str, value: object) -> dict[str, object]:
    arrays: dict[str, object] = dict(good_arrays())
    arrays[name] = value
    return arrays


def with_entry(name: str, index: tuple[int, ...], value: float) -> dict[str, object]:
    arrays = dict(good_arrays())
    array = arrays[name].copy()
    array[index] = value
    arrays[name] = array
    return arrays


@pytest.mark.parametrize(
    ("arrays", "match"),
    [
        ({k: v for k, v in good_arrays().items() if k != "delta_d"}, "array 'delta_d' is missing"),
        (corrupt("t", np.zeros((3, 2))), r"array 't' must have shape \(M,\)"),
        (corrupt("t", np.zeros(1)), "array 't' must have at least 2 rows"),
        (corrupt("v_plan", np.ones((12,))), r"array 'v_plan' must have shape \(M=12, N\)"),
        (
            corrupt("ref_plan", np.zeros((12, 5, 3))),
            r"array 'ref_plan' must have shape \(12, 6, 3\)",
        ),
        (corrupt("x0", np.zeros(3)), r"array 'x0' must have shape \(4,\)"),
        (corrupt("ts", np.array([0.1])), r"array 'ts' must have shape \(\)"),
        (
            with_entry("ref_true", (7, 1), np.nan),
            r"array 'ref_true' is not finite .* at index \(7, 1\)",
        ),
        (with_entry("delta_d", (4,), np.inf), "array 'delta_d' is not finite .* at index 4"),
        (with_entry("v_plan", (3, 2), 0.0), r"array 'v_plan' must be > 0 .* at index \(3, 2\)"),
        (with_entry("v_sim", (5,), -1.0), "array 'v_sim' must be > 0 .*is -1.0 at index 5"),
        (corrupt("ts", np.array(0.0)), "array 'ts' must be > 0"),
        (corrupt("ts", np.array(np.nan)), "array 'ts' is not finite"),
        ({**good_arrays(), "u_min": np.array(1.0), "u_max": np.array(1.0)}, "'u_min' < 'u_max'"),
        (corrupt("u_max", np.array(np.nan)), "array 'u_max' is NaN"),
        (with_entry("t", (6,), 0.0), "array 't' must be strictly increasing, is not at index 6"),
        (corrupt("x0", np.array(["a", "b", "c", "d"])), "array 'x0' must be real numbers"),
        (corrupt("ts", np.array(0.2)), r"array 't' must be spaced by ts=0.2 s, steps by 0.1"),
    ],
)
def test_invalid_section_names_file_array_and_index(
    tmp_path: Path, arrays: dict[str, np.ndarray], match: str
) -> None:
    path = write(tmp_path, arrays)
    with pytest.raises(SectionFormatError, match=match) as info:
        load_section(path)
    assert str(path) in str(info.value)


def test_infinite_bounds_mean_no_bound(tmp_path: Path) -> None:
    arrays = corrupt("u_min", np.array(-np.inf))
    arrays["u_max"] = np.array(np.inf)
    assert load_section(write(tmp_path, arrays)).u_max == np.inf


def test_unreadable_and_missing_files(tmp_path: Path) -> None:
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not a zip file")
    with pytest.raises(SectionFormatError, match=r"broken.npz: not a readable .npz file"):
        load_section(broken)
    with pytest.raises(SectionFormatError, match=r"missing.npz: no such file"):
        load_sections(tmp_path / "missing.npz")
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as handle:
        np.save(handle, np.zeros(3))
    with pytest.raises(SectionFormatError, match=r"array.npz: not an .npz archive"):
        load_section(npy)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SectionFormatError, match=r"directory holds no \.npz prepared sections"):
        load_sections(empty)


def test_save_is_whole_or_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A write that fails half-way (a full disk, Ctrl-C) leaves the old file as it was and no
    temporary file; before, np.savez wrote into the file itself."""
    road = Road.from_segments([(2000.0, 0.0, 0.0)])
    old = synthetic_section("s", road, SpeedProfile(20.0), 12, horizon_steps=5)
    path = save_section(old, tmp_path / "s.npz")
    before = path.read_bytes()
    new = synthetic_section("s", road, SpeedProfile(25.0), 30, horizon_steps=5)

    def cut_short(file, **arrays):  # as np.savez, into a path or a stream, but cut short
        stream = open(file, "wb") if isinstance(file, str | os.PathLike) else file
        stream.write(b"PK\x03\x04 half a zip")
        stream.flush()
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", cut_short)
    with pytest.raises(KeyboardInterrupt):
        save_section(new, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz"]


def test_save_replaces_a_link_instead_of_writing_through_it(tmp_path: Path) -> None:
    victim = tmp_path / "victim.npz"
    victim.write_bytes(b"someone else's")
    link = tmp_path / "out" / "s.npz"
    link.parent.mkdir()
    link.symlink_to(victim)
    road = Road.from_segments([(2000.0, 0.0, 0.0)])
    save_section(synthetic_section("s", road, SpeedProfile(20.0), 12, horizon_steps=5), link)
    assert victim.read_bytes() == b"someone else's"
    assert not link.is_symlink() and load_section(link).steps == 12
    assert oct(link.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_save_into_a_file_is_an_os_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    road = Road.from_segments([(2000.0, 0.0, 0.0)])
    section = synthetic_section("s", road, SpeedProfile(20.0), 12, horizon_steps=5)
    with pytest.raises(OSError, match=r"file/s\.npz"):
        save_section(section, tmp_path / "file" / "s.npz")


def with_outside(horizon_steps: int = 5, rows: int = 12) -> PreparedSection:
    road = Road.from_segments([(2000.0, 0.0, 0.0)])
    section = synthetic_section("v", road, SpeedProfile(20.0), rows, horizon_steps=horizon_steps)
    outside = np.arange(rows * (horizon_steps + 1), dtype=np.float64).reshape(rows, -1) - 7.0
    return replace(section, horizon_outside_m=outside)


def test_horizon_outside_is_kept_by_a_round_trip_and_optional_on_load(tmp_path: Path) -> None:
    section = with_outside()
    loaded = load_section(save_section(section, tmp_path / "v.npz"))
    assert loaded.horizon_outside_m is not None
    np.testing.assert_array_equal(loaded.horizon_outside_m, section.horizon_outside_m)
    old = load_section(write(tmp_path, good_arrays(), "old.npz"))  # written before it was
    assert old.horizon_outside_m is None


def test_horizon_outside_follows_rows_and_horizon_cuts() -> None:
    section = with_outside()
    outside = section.horizon_outside_m
    assert outside is not None
    for cut, want in (
        (section.rows(3, 9), outside[3:9]),
        (section.first_rows(4), outside[:4]),
        (section.with_horizon(2), outside[:, :3]),
    ):
        assert cut.horizon_outside_m is not None
        np.testing.assert_array_equal(cut.horizon_outside_m, want)


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        (np.zeros((12, 5)), r"'horizon_outside_m' must have shape \(12, 6\), has \(12, 5\)"),
        (np.full((12, 6), np.nan), "'horizon_outside_m' must be finite real numbers"),
    ],
)
def test_a_bad_horizon_outside_is_refused_naming_it(
    tmp_path: Path, value: np.ndarray, problem: str
) -> None:
    path = write(tmp_path, good_arrays() | {"horizon_outside_m": value})
    with pytest.raises(SectionFormatError, match=problem):
        load_section(path)
