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
