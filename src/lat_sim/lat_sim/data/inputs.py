"""Sections from what a user points at: raw bags (prepared in memory) or prepared ``.npz``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from lat_sim.closed_loop.section import PreparedSection, load_sections
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.prepare import prepare_drive, section_names


def _is_prepared(path: Path) -> bool:
    return path.suffix == ".npz" or (path.is_dir() and any(path.glob("*.npz")))


def load_drive_sections(paths: Sequence[str | Path]) -> list[PreparedSection]:
    """Sections of raw bags (prepared in memory) or of prepared ``.npz`` files, in order.

    Bags that share a name get sections named after their parent folders too, as
    ``lat_sim prepare`` names them (:func:`~lat_sim.data.prepare.section_names`).
    """
    given = [Path(path) for path in paths]
    bags = [path for path in given if not _is_prepared(path)]
    stems = dict(zip(bags, section_names(bags), strict=True))
    sections: list[PreparedSection] = []
    for path in given:
        if path in stems:
            sections += prepare_drive(read_raw_bag(path), stems[path]).sections
        else:
            sections += load_sections(path)
    return sections
