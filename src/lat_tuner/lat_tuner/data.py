"""Tuning data: train and test sections from prepared folders or raw bags."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from lat_sim.closed_loop.section import PreparedSection, check_one_planner, load_sections
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import RawDrive
from lat_sim.data.prepare import PrepareOptions, prepare_drive, section_names
from lat_sim.data.salvaged_bag import SalvagedBag, salvaged_bag
from lat_sim.data.split import PAPER_TEST_FRACTION, split_sections
from lat_sim.errors import SimError

from lat_tuner.errors import TunerError


class TuningData(NamedTuple):
    train: list[PreparedSection]
    test: list[PreparedSection]
    source: str
    split: str  # "given" (train/ and test/ folders) or "made" (split here)
    # The test share of the duration asked for: None when the split was given, 0 for
    # no test set (report.json's small_split warning compares the split's share to it).
    test_fraction: float | None = None
    # What the user must hear about the data, {"kind", "message"} each (report.json
    # ``warnings``): ``salvaged_bag``, a bag read only in part, with the time lost
    # (read here, or recorded in the prepare.json of a folder prepared from it).
    warnings: tuple[dict[str, str], ...] = ()


def salvage_warning(drive: RawDrive) -> dict[str, str] | None:
    """A ``salvaged_bag`` warning for a bag read only in part (truncated), with the time
    lost where the bag's metadata.yaml says how long it was; None for a whole bag."""
    salvaged = salvaged_bag(drive)
    return None if salvaged is None else _warning(salvaged)


def _warning(salvaged: SalvagedBag) -> dict[str, str]:
    return {"kind": "salvaged_bag", "message": salvaged.message()}


def prepared_salvage_warnings(folder: Path) -> list[dict[str, str]]:
    """The ``salvaged_bag`` warnings of a folder ``lat_sim prepare`` wrote: one per bag
    its ``prepare.json`` records as truncated (``bags[].salvaged``), as if the bag were
    read here. None without a prepare.json (sections saved otherwise), nor from a
    prepare that did not record it (before ``salvaged``).

    Raises:
        TunerError: prepare.json cannot be read or is not what prepare writes.
    """
    path = folder / "prepare.json"
    if not path.is_file():
        return []
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
        bags = summary.get("bags", []) if isinstance(summary, dict) else None
        if not isinstance(bags, list):
            raise ValueError("bags is not a list")
        return [
            _warning(SalvagedBag.from_json(str(bag["bag"]), bag["salvaged"]))
            for bag in bags
            if isinstance(bag, dict) and bag.get("salvaged") is not None
        ]
    except OSError as err:
        raise TunerError(f"cannot read {path}: {err.strerror or err}") from err
    except (ValueError, KeyError) as err:  # JSONDecodeError is a ValueError
        raise TunerError(f"cannot read {path}: not a prepare summary ({err})") from err


def _is_bag(path: Path) -> bool:
    return (
        (path / "metadata.yaml").is_file()
        or path.suffix in (".mcap", ".db3")
        or (path.is_dir() and any(path.glob("*.mcap")))
    )


def check_test_fraction(test_fraction: float) -> None:
    """0 (no test set: tune on all data, judged on it only) or a share in (0, 1)."""
    if not 0.0 <= test_fraction < 1.0:
        raise TunerError(f"test fraction must be 0 (no test set) or in (0, 1), got {test_fraction}")


def load_tuning_data(
    paths: Sequence[str | Path],
    test_fraction: float | None = None,
    seed: int = 0,
    options: PrepareOptions | None = None,
) -> TuningData:
    """Train and test sections.

    A folder with ``train/`` and ``test/`` (what ``prepare --split`` writes) is
    used as given (a ``test_fraction`` is then refused: it would not be used).
    Bags (or a folder of bags) are prepared in memory; a folder of ``.npz``
    sections is loaded; both are then split by whole sections with matching
    state distributions (:func:`lat_sim.data.split.split_sections`), the test
    share ``test_fraction`` of the duration (default: the paper's 132/927),
    the assignment drawn with ``seed``.
    """
    given = [Path(p) for p in paths]
    if test_fraction is not None:
        check_test_fraction(test_fraction)
    try:
        if len(given) == 1:
            halves = [(given[0] / half).is_dir() for half in ("train", "test")]
            if halves[0] != halves[1]:
                there, missing = ("train", "test") if halves[0] else ("test", "train")
                raise TunerError(
                    f"{given[0]} holds {there}/ but no {missing}/: give a folder with both "
                    f"(prepare --split), or the {there}/ folder itself to split it here"
                )
        if len(given) == 1 and (given[0] / "train").is_dir() and (given[0] / "test").is_dir():
            if test_fraction is not None:
                raise TunerError(
                    f"{given[0]} is already split into train/ and test/: a test fraction "
                    "applies only to data split here"
                )
            split_given = TuningData(
                load_sections(given[0] / "train"),
                load_sections(given[0] / "test"),
                str(given[0]),
                "given",
                warnings=tuple(prepared_salvage_warnings(given[0])),
            )
            # One tuned parameter file serves every section: one N, Ts and bounds.
            check_one_planner([*split_given.train, *split_given.test])
            return split_given
        bags: list[Path] = []
        prepared: list[Path] = []
        for path in given:
            if not path.exists():
                raise TunerError(f"{path}: no such file or directory")
            if _is_bag(path):
                bags.append(path)
            elif path.is_dir() and not any(path.glob("*.npz")):
                bags.extend(sorted(p for p in path.iterdir() if _is_bag(p)))
                if not bags:
                    raise TunerError(f"{path}: holds neither bags nor prepared .npz sections")
            else:
                prepared.append(path)
        sections = load_sections(prepared) if prepared else []
        warnings = [w for p in prepared if p.is_dir() for w in prepared_salvage_warnings(p)]
        # Names as `lat_sim prepare` gives them: same-named bags (va/drive, vb/drive)
        # are told apart by their folders, so none replaces another's sections.
        for bag, stem in zip(bags, section_names(bags), strict=True):
            drive = read_raw_bag(bag)
            salvaged = salvage_warning(drive)
            if salvaged is not None:
                warnings.append(salvaged)
            sections.extend(prepare_drive(drive, stem, options or PrepareOptions()).sections)
        check_one_planner(sections)  # one tuned parameter file serves them all
        fraction = PAPER_TEST_FRACTION if test_fraction is None else test_fraction
        source = ", ".join(map(str, given))
        if fraction == 0.0:  # no test set: a single section can be tuned too
            return TuningData(sections, [], source, "none (no test set)", 0.0, tuple(warnings))
        split = split_sections(sections, fraction, seed)
    except SimError as err:
        raise TunerError(str(err)) from err
    return TuningData(split.train, split.test, source, "made", fraction, tuple(warnings))


def raw_bags(paths: Sequence[str | Path]) -> list[Path]:
    """The raw bags that ``paths`` name: bags, or folders of bags (as ``--data`` takes
    them); TunerError for anything else (a study that prepares the bags itself cannot
    use prepared sections)."""
    bags: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise TunerError(f"{path}: no such file or directory")
        if _is_bag(path):
            bags.append(path)
            continue
        inner = sorted(p for p in path.iterdir() if _is_bag(p)) if path.is_dir() else []
        if not inner:
            raise TunerError(f"{path}: is neither a raw bag nor a folder of raw bags")
        bags.extend(inner)
    return bags


def fingerprint(sections: Sequence[PreparedSection]) -> str:
    """SHA-256 over the names and arrays of the sections, in order."""
    digest = hashlib.sha256()
    for section in sections:
        digest.update(section.name.encode())
        for name, array in section.arrays().items():
            digest.update(name.encode())
            digest.update(array.tobytes())
    return digest.hexdigest()
