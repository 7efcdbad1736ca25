"""``lat_sim prepare``: raw bags to prepared sections (one ``.npz`` each).

Example::

    prepare bags/synthetic_highway bags/udacity_hmb1 -o out/prepared --split

The output folder is written whole or not at all: sections and ``prepare.json`` go
into a staging folder beside it, which takes its place once everything is written
(:mod:`lat_sim.output_files`); a failure, Ctrl-C (one line ``interrupted``, exit
130) or a kill leaves the old output as it was. One prepare at a time writes a folder
(a lock beside it; a second is refused naming the first). The folder must be new, empty
or a prepare output (replaced only with ``--overwrite``); prepare writes nothing through
a link in it, and removes nothing it did not write. Bags that share a name get sections
named after their parent folders too (``va/drive``, ``vb/drive``: ``va_drive_000``,
``vb_drive_000``).

A batch is all or nothing too: one bag that gives no section (unreadable, NaN in a
field, too short, ...) ends the run with one line naming it, and the output is as it
was. ``--skip-bad`` writes the other bags' sections instead and lists every skipped bag
with its reason in ``prepare.json`` (``skipped_bags``: ``[{"bag", "reason"}]``) and on
stderr (one ``warning: skipped bag ...`` line each).

``prepare.json`` holds, per bag and over all bags: ``dropped_lane_models`` (lane
models that could not be read, per reason), ``lane_time_lost_s`` (the time their loss
cost) and ``extrapolation`` (the share of horizon points beyond the lane estimates'
view, per section and overall, and the largest distance extrapolated,
:mod:`lat_sim.data.extrapolation`); the printed summary gives the same. Per bag,
``salvaged`` says how much of a truncated bag was read (``read_s``, ``recorded_s``,
``lost_s``; null for a whole bag): tune and experiment warn about it from the folder.

Exit status: 0 every bag prepared (or skipped with ``--skip-bad``); 1 a bag gave no
section (nothing written; with ``--skip-bad``: every bag) or nothing could be written;
2 a bad argument; 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

from lat_planner.planner_parameters import PARAMETER_SPECS
from lat_planner.process_signals import TerminatedError, stop_status
from lat_planner.topic_table import LANE_MODEL, ODOM

from lat_sim.cli.arguments import OneLineArgumentParser, fail, finite_float, seed_argument, warn
from lat_sim.closed_loop.section import PreparedSection, save_section
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.bag_types import BagTopics
from lat_sim.data.extrapolation import EXTRAPOLATED_SHARE, ExtrapolationSummary
from lat_sim.data.prepare import PreparedDrive, PrepareOptions, prepare_drive, section_names
from lat_sim.data.salvaged_bag import SalvagedBag, salvaged_bag
from lat_sim.data.split import (
    PAPER_TEST_FRACTION,
    SectionDigest,
    duration_s,
    split_sections,
)
from lat_sim.errors import SimError
from lat_sim.output_files import (
    OutputFolderError,
    atomic_write_text,
    folder_lock,
    probe_output,
    staged_folder,
)

PROG = "lat_sim prepare"


def build_parser() -> OneLineArgumentParser:
    parser = OneLineArgumentParser(prog=PROG, description="Raw bags to prepared sections.")
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="DIR")
    parser.add_argument("--split", action="store_true", help="write DIR/train and DIR/test")
    parser.add_argument(
        "--test-fraction",
        type=finite_float,
        default=PAPER_TEST_FRACTION,
        help=f"test share of the duration (default {PAPER_TEST_FRACTION:.4f}, the paper's 132/927)",
    )
    parser.add_argument("--seed", type=seed_argument, default=0, help="seed of the split search")
    parser.add_argument(
        "--ts", type=finite_float, default=0.1, help="sample time Ts, s (default 0.1)"
    )
    parser.add_argument("--horizon", type=int, default=30, help="planning horizon N (default 30)")
    parser.add_argument("--min-section", type=finite_float, default=6.0, metavar="S")
    parser.add_argument("--max-section", type=finite_float, default=60.0, metavar="S")
    parser.add_argument("--u-min", type=float, default=-math.inf, help="kappa_ddot lower bound")
    parser.add_argument("--u-max", type=float, default=math.inf, help="kappa_ddot upper bound")
    parser.add_argument("--odom-topic", default=ODOM.raw_bag_name)
    parser.add_argument("--lane-topic", default=LANE_MODEL.raw_bag_name)
    parser.add_argument("--frame", default="odom")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the prepared output already in DIR (whole, once the new one is written)",
    )
    parser.add_argument(
        "--skip-bad",
        action="store_true",
        help="a bag that gives no section is skipped (listed in prepare.json and on stderr) "
        "instead of failing the run",
    )
    return parser


def _check_arguments(parser: OneLineArgumentParser, args: argparse.Namespace) -> None:
    """Ranges argparse cannot say: the planner's own (a section it cannot run is no use)."""
    ranges = (("--ts", "sample_time", args.ts), ("--horizon", "horizon_steps", args.horizon))
    for option, name, value in ranges:
        spec = PARAMETER_SPECS[name]
        if not spec.low <= value <= spec.high:
            parser.error(f"{option} must be in [{spec.low}, {spec.high}], got {value}")
    if args.split and not 0.0 < args.test_fraction < 1.0:
        parser.error(f"--test-fraction must be in (0, 1), got {args.test_fraction}")


def _owned(entry: Path) -> bool:
    """Whether ``entry`` of an output folder is one that prepare writes."""
    if entry.name in ("train", "test"):
        return entry.is_dir()
    return entry.is_file() and (entry.name == "prepare.json" or entry.suffix == ".npz")


def _link_error(link: Path) -> OutputFolderError:
    return OutputFolderError(
        f"{link} is a symbolic link (to {os.readlink(link)}); prepare neither writes through "
        "nor removes a link in its output: remove the link or choose another -o"
    )


def _target(output: Path) -> Path:
    """The folder to write (a link given as -o is followed); refuse what cannot be one."""
    if output.is_symlink() and not output.exists():
        raise OutputFolderError(
            f"{output} is a link to {os.readlink(output)}, which does not exist"
        )
    target = output.resolve()
    if target.exists() and not target.is_dir():
        raise OutputFolderError(f"{output} exists and is not a folder")
    if target == target.parent:
        raise OutputFolderError(f"cannot write the root folder {output}")
    above = target.parent
    while not above.exists():
        above = above.parent
    if not above.is_dir():
        raise OutputFolderError(f"cannot write to {output}: {above} is not a folder")
    return target


def _check_output(output: Path, target: Path, overwrite: bool) -> None:
    """Refuse an output folder that prepare may not replace (call under its lock)."""
    if not target.is_dir():
        return
    ours: list[Path] = []
    for entry in sorted(target.iterdir()):
        shown = output / entry.name
        if entry.is_symlink():
            raise _link_error(shown)
        if not _owned(entry):
            raise OutputFolderError(
                f"{output} holds {entry.name}, which prepare does not write; prepare writes "
                "a new or empty folder, or replaces its own output (--overwrite): move "
                f"{entry.name} away or choose another -o"
            )
        if entry.is_dir():
            for inner in sorted(entry.iterdir()):
                if inner.is_symlink():
                    raise _link_error(shown / inner.name)
                if not (inner.is_file() and inner.suffix == ".npz"):
                    raise OutputFolderError(
                        f"{shown} holds {inner.name}, which prepare does not write: move it "
                        "away or choose another -o"
                    )
        ours.append(shown)
    if ours and not overwrite:
        raise OutputFolderError(
            f"{output} already holds prepared sections ({ours[0].name}); pass --overwrite to "
            "replace them"
        )


def _prepare_bags(
    args: argparse.Namespace,
    topics: BagTopics,
    options: PrepareOptions,
    stems: list[str],
    staging: Path,
) -> tuple[
    list[SectionDigest], list[dict[str, object]], list[dict[str, object]], list[PreparedDrive]
]:
    """Sections of every bag, each written to ``staging`` as soon as it is made (a long
    drive's sections are never all held). A bag that fails ends the run (one line; the
    staging goes, the output is as it was); with ``--skip-bad`` it is skipped (one
    warning line) and listed in the skipped bags. If no bag gives a section, the last
    failure is the (one-line) error that ends the run."""
    digests: list[SectionDigest] = []
    reports: list[dict[str, object]] = []
    skipped: list[dict[str, object]] = []
    drives: list[PreparedDrive] = []  # their sections were written, not kept

    def write(section: PreparedSection) -> None:
        save_section(section, staging / f"{section.name}.npz")
        digests.append(SectionDigest.of(section))

    for i, (bag, stem) in enumerate(zip(args.bags, stems, strict=True)):
        try:
            prepared, salvaged = _prepare_bag(bag, topics, stem, options, write)
        except OutputFolderError:  # a write failed: not the bag's fault, never skipped
            raise
        except SimError as err:
            reason = " ".join(str(err).split())
            if not args.skip_bad:
                fail(
                    PROG,
                    f"{reason}; nothing written, the output is as it was (--skip-bad writes "
                    "the other bags)",
                )
            if i == len(args.bags) - 1 and not digests:
                fail(PROG, f"{reason}; no bag gave a section, nothing written")
            warn(PROG, f"skipped bag {bag}: {reason}")
            skipped.append({"bag": str(bag), "reason": reason})
            continue
        for warning in prepared.warnings:
            warn(PROG, warning)
        reports.append(
            {
                "bag": str(bag),
                "sections": prepared.section_names,
                "duration_s": prepared.duration_s,
                "invalid_rows": prepared.invalid_rows,
                "warnings": prepared.warnings,
                "dropped_lane_models": prepared.dropped_lane_models,
                "dropped_lane_examples": prepared.dropped_lane_examples,
                "lane_models_read_in_part": prepared.lane_models_read_in_part,
                "lane_time_lost_s": prepared.lane_time_lost_s,
                "extrapolation": ExtrapolationSummary(prepared.extrapolation, []).as_dict(),
                # A truncated bag read in part: what tune and experiment warn about when
                # they load this folder (lat_sim.data.salvaged_bag); null for a whole bag.
                "salvaged": None if salvaged is None else salvaged.as_json(),
            }
        )
        drives.append(prepared)
    return digests, reports, skipped, drives


def _prepare_bag(
    bag: Path,
    topics: BagTopics,
    stem: str,
    options: PrepareOptions,
    write: Callable[[PreparedSection], None],
) -> tuple[PreparedDrive, SalvagedBag | None]:
    """One bag prepared (its sections to ``write``), and what was lost of it if it is
    truncated. The drive is local here: it is freed before the next bag is read."""
    drive = read_raw_bag(bag, topics)
    salvaged = salvaged_bag(drive)
    prepared = prepare_drive(drive, stem, options, lane_topic=topics.lane_model, on_section=write)
    return prepared, salvaged


class _LaneTotals(NamedTuple):
    """Over all bags: lane models dropped per reason, the time lost, the extrapolation."""

    dropped_lane_models: dict[str, int]
    lane_time_lost_s: float
    lane_models_read_in_part: int
    extrapolation: ExtrapolationSummary

    @classmethod
    def of(cls, drives: list[PreparedDrive]) -> _LaneTotals:
        dropped: dict[str, int] = {}
        for drive in drives:
            for reason, count in drive.dropped_lane_models.items():
                dropped[reason] = dropped.get(reason, 0) + count
        views = [view for drive in drives for view in drive.extrapolation]
        return cls(
            dict(sorted(dropped.items())),
            sum(drive.lane_time_lost_s for drive in drives),
            sum(drive.lane_models_read_in_part for drive in drives),
            ExtrapolationSummary(views, []),
        )

    def as_dict(self) -> dict[str, object]:
        return self._asdict() | {"extrapolation": self.extrapolation.as_dict()}

    def lines(self) -> list[str]:
        """The printed summary's lines."""
        lines = []
        if self.dropped_lane_models:
            counts = ", ".join(f"{r} {c}" for r, c in self.dropped_lane_models.items())
            lines.append(
                f"lane models dropped: {sum(self.dropped_lane_models.values())} ({counts}); "
                f"time lost {self.lane_time_lost_s:.1f} s"
            )
        if self.lane_models_read_in_part:
            lines.append(
                f"lane models read in part (up to where they turn back): "
                f"{self.lane_models_read_in_part}"
            )
        view = self.extrapolation
        if view.beyond_view_share is not None:
            lines.append(
                f"horizon points beyond the lane view: {view.beyond_view_share:.1%} "
                f"(at most {view.max_beyond_view_m:.1f} m beyond)"
            )
        over = [s for s in view.sections if s.beyond_view_share > EXTRAPOLATED_SHARE]
        if over:
            named = ", ".join(f"{s.name} ({s.beyond_view_share:.1%})" for s in over)
            lines.append(
                f"sections beyond the view for more than {EXTRAPOLATED_SHARE:.0%}: {named}"
            )
        return lines


def _group(staging: Path, groups: dict[str, list[SectionDigest]]) -> None:
    """Move the written sections into their group folders (train/, test/)."""
    for group, members in groups.items():
        (staging / group).mkdir()
        for section in members:
            name = f"{section.name}.npz"
            os.replace(staging / name, staging / group / name)


def _run(parser: OneLineArgumentParser, args: argparse.Namespace) -> int:
    _check_arguments(parser, args)
    try:
        options = PrepareOptions(
            sample_time_s=args.ts,
            horizon_steps=args.horizon,
            min_section_s=args.min_section,
            max_section_s=args.max_section,
            u_min=args.u_min,
            u_max=args.u_max,
        )
        topics = BagTopics(odometry=args.odom_topic, lane_model=args.lane_topic, frame=args.frame)
        stems = section_names(args.bags)
    except (SimError, ValueError) as err:
        fail(PROG, str(err), 2)
    output = args.output
    try:
        target = _target(output)
        probe_output(target)  # a full disk or no permission: one line before any bag
        with folder_lock(target, PROG):
            _check_output(output, target, args.overwrite)
            with staged_folder(target) as staging:
                sections, reports, skipped, drives = _prepare_bags(
                    args, topics, options, stems, staging.path
                )
                lanes = _LaneTotals.of(drives)
                summary: dict[str, object] = {
                    "bags": reports,
                    "skipped_bags": skipped,
                    **lanes.as_dict(),
                    "options": vars(args)
                    | {"bags": [str(b) for b in args.bags], "output": str(output)},
                }
                split = None
                if args.split:
                    split = split_sections(sections, args.test_fraction, args.seed)
                    _group(staging.path, {"train": split.train, "test": split.test})
                    summary["split"] = {
                        "train_duration_s": split.train_duration_s,
                        "test_duration_s": split.test_duration_s,
                        "train": [s.name for s in split.train],
                        "test": [s.name for s in split.test],
                        "ks": [stat._asdict() for stat in split.statistics],
                    }
                atomic_write_text(
                    staging.path / "prepare.json",
                    json.dumps(summary, indent=2, default=str) + "\n",
                )
                staging.commit()
    except SimError as err:
        fail(PROG, str(err))
    except OSError as err:
        fail(PROG, f"cannot write to {output}: {err}")
    total = sum(duration_s(s) for s in sections)
    print(f"{len(sections)} sections, {total:.1f} s, written to {output}")
    for line in lanes.lines():
        print(line)
    if split is not None:
        print(
            f"train {split.train_duration_s:.1f} s ({len(split.train)} sections), "
            f"test {split.test_duration_s:.1f} s ({len(split.test)} sections)"
        )
        print(f"{'state':<22} {'KS statistic':>12} {'p-value':>9}")
        for stat in split.statistics:
            print(f"{stat.state:<22} {stat.ks_statistic:>12.4f} {stat.p_value:>9.3g}")
    if skipped:
        print(f"skipped {len(skipped)} bags (prepare.json: skipped_bags)")
    return 0


def prepare(argv: Sequence[str]) -> int:
    """What ``main`` does, but a Ctrl-C is left to the caller (``make_dataset`` names
    itself in the line)."""
    parser = build_parser()
    return _run(parser, parser.parse_args(argv))


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _run(parser, args)
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word}; the output is as it was", status)


if __name__ == "__main__":
    raise SystemExit(main())
