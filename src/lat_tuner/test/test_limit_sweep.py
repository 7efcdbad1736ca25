"""Tests of lat_tuner.limit_sweep's files: the plot written whole or not at all (the
sweep itself is tested through ``experiment --limit-sweep`` in cli/test_cli_experiment),
and its three files put in place together."""

from __future__ import annotations

import errno
from pathlib import Path
from typing import BinaryIO

import pytest
from lat_sim.output_files import OutputFolderError
from lat_tuner.limit_sweep import SweepPoint, plot_sweep, write_sweep
from matplotlib.figure import Figure

POINTS = [
    SweepPoint(None, 1.0, 1.2, 0.08, None),
    SweepPoint(0.05, 1.5, 1.7, 0.05, True),
    SweepPoint(0.02, 9.0, 9.5, 0.03, False),
]


def test_the_sweep_plot_is_a_png(tmp_path: Path) -> None:
    plot_sweep(tmp_path / "limit_sweep.png", "lateral_jerk_rms", POINTS)
    assert (tmp_path / "limit_sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_failing_savefig_leaves_the_previous_plot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A savefig that fails half-way (a full disk) leaves the plot before byte for byte,
    and no temporary beside it."""
    path = tmp_path / "limit_sweep.png"
    path.write_bytes(b"the plot before")

    def half_written(self: Figure, stream: BinaryIO, **_: object) -> None:
        stream.write(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", half_written)
    with pytest.raises(OutputFolderError, match=r"limit_sweep\.png: No space left on device"):
        plot_sweep(path, "lateral_jerk_rms", POINTS)
    assert path.read_bytes() == b"the plot before"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["limit_sweep.png"]


def test_the_sweep_files_are_one_set_a_failing_plot_leaves_the_sweep_before(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_sweep(tmp_path, "A", "lateral_jerk_rms", POINTS)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert sorted(before) == ["limit_sweep.json", "limit_sweep.md", "limit_sweep.png"]

    def full_disk(self: Figure, stream: BinaryIO, **_: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full_disk)
    with pytest.raises(OutputFolderError, match=rf"{tmp_path}/limit_sweep\.png: No space"):
        write_sweep(tmp_path, "A", "lateral_jerk_rms", POINTS[:2])
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
