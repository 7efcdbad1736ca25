"""``lat_sim synthesize`` (lat_sim.cli.synthesize): seeded prepared sections,
the same as the library's random_sections; bad options in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lat_sim.cli import synthesize
from lat_sim.closed_loop.section import load_sections
from lat_sim.data.synthetic import random_sections


def test_writes_the_seeded_sections(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    args = ["-o", str(tmp_path), "--seed", "3", "--count", "2", "--max-duration", "7"]
    assert synthesize.main([*args, "--u-bound", "2e-3"]) == 0
    printed = capsys.readouterr().out.split()
    written = load_sections(tmp_path)
    expected = random_sections(3, 2, duration_s=(6.0, 7.0), u_bound=2e-3)
    assert printed == [str(tmp_path / f"{s.name}.npz") for s in expected]
    for got, want in zip(written, sorted(expected, key=lambda s: s.name), strict=True):
        for name, value in want.arrays().items():
            np.testing.assert_array_equal(getattr(got, name), value, err_msg=name)
    assert all(s.u_max == 2e-3 for s in written)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--count", "0"], "--count must be >= 1, got 0"),
        (["--min-duration", "9", "--max-duration", "7"], "--min-duration must be >= 0.2 s"),
        (["--u-bound", "0"], "--u-bound must be > 0, got 0.0"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture, args: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as info:
        synthesize.main(["-o", str(tmp_path / "x"), *args])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "x").exists()


def test_an_existing_output_is_refused_unless_overwrite_which_replaces_it_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "s"
    base = ["-o", str(out), "--count", "2", "--max-duration", "7"]
    assert synthesize.main([*base, "--u-bound", "2e-3"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        synthesize.main([*base, "--count", "3"])
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1 and "pass --overwrite" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert synthesize.main([*base, "--seed", "4", "--overwrite"]) == 0
    after = load_sections(out)  # replaced whole: no bounded section of the old run is left
    assert len(after) == 2 and all(s.u_max == np.inf for s in after)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


def test_a_full_disk_keeps_the_old_output(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "s"
    assert synthesize.main(["-o", str(out), "--count", "2", "--max-duration", "7"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    written: list[Path] = []
    real = synthesize.save_section

    def full_on_the_second(section: object, path: Path) -> Path:
        if written:
            raise OSError(28, "No space left on device")
        written.append(real(section, path))  # type: ignore[arg-type]  # a test double passed where the real type is declared
        return written[-1]

    monkeypatch.setattr(synthesize, "save_section", full_on_the_second)
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        synthesize.main(["-o", str(out), "--count", "3", "--overwrite"])
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1 and "No space left on device" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]
