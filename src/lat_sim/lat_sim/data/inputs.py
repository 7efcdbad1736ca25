"""Sections from what a user points at: raw bags (prepared in memory) or prepared ``.npz``."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from lat_sim.closed_loop.section import PreparedSection, load_sections
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.prepare import prepare_drive, section_names
from lat_sim.data.salvaged_bag import salvaged_bag


def _is_prepared(path: Path) -> bool:
    return path.suffix == ".npz" or (path.is_dir() and any(path.glob("*.npz")))


def load_drive_sections(
    paths: Sequence[str | Path], warn: Callable[[str], object] | None = None
) -> list[PreparedSection]:
    """Sections of raw bags (prepared in memory) or of prepared ``.npz`` files, in order;
    ``warn`` is told of each truncated (salvaged) bag, with the time lost.

    Bags that share a name get sections named after their parent folders too, as
    ``lat_sim prepare`` names them (:func:`~lat_sim.data.prepare.section_names`).
    """
    given = [Path(path) for path in paths]
    bags = [path for path in given if not _is_prepared(path)]
    stems = dict(zip(bags, section_names(bags), strict=True))
    sections: list[PreparedSection] = []
    for path in given:
        if path in stems:
            drive = read_raw_bag(path)
            salvaged = salvaged_bag(drive)
            if salvaged is not None and warn is not None:
                warn(salvaged.message())
            sections += prepare_drive(drive, stems[path]).sections
        else:
            sections += load_sections(path)
    return sections
