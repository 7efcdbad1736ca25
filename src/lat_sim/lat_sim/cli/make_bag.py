"""``lat_sim make_bag``: raw bags from synthetic roads or the real recorded drives.

Lane estimates come from the camera lane model (:mod:`lat_sim.data.perception`);
a synthetic drive's yaw rate carries the calibrated odometry errors of the
paper-size dataset (:data:`lat_sim.data.drives.CALIBRATED_ODOMETRY_NOISE`)
unless ``--exact-odometry`` is given.

The bag is written whole or not at all: into a staging folder beside ``-o`` that
takes its place once complete (:mod:`lat_sim.output_files`; a killed run leaves only
the hidden staging, removed by the next run). An existing ``-o`` is refused unless
``--overwrite`` (which replaces a bag, and nothing else). ``--duration`` is for
synthetic drives: a real drive's length is its recording's.

Examples::

    make_bag synthetic -o bags/synthetic_highway --seed 1 --duration 90
    make_bag udacity -o bags/udacity_hmb1 --source data/real/udacity_hmb1_center.csv
    make_bag comma -o bags/comma2k19_example1 --source data/real/comma2k19_example1
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from lat_planner.process_signals import TerminatedError, stop_status

from lat_sim.cli.arguments import OneLineArgumentParser, fail, finite_float, seed_argument
from lat_sim.data.bag_types import RawDrive
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import (
    CALIBRATED_ODOMETRY_NOISE,
    SyntheticDriveOptions,
    drive_with_perceived_lanes,
    synthetic_drive,
)
from lat_sim.errors import SimError
from lat_sim.output_files import check_replaceable, folder_lock, probe_output, staged_folder

PROG = "lat_sim make_bag"
DATA = Path("data") / "real"  # the bundled real drives, relative to the workspace


def build_parser() -> OneLineArgumentParser:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("kind", choices=("synthetic", "udacity", "comma"))
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="BAG")
    parser.add_argument("--seed", type=seed_argument, default=0)
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--duration", type=finite_float, help="synthetic only, s (default 120)")
    parser.add_argument("--lane-rate", type=finite_float, default=10.0, help="lane models per s")
    parser.add_argument("--source", type=Path, help="real drive file/folder (default: data/real)")
    parser.add_argument(
        "--exact-odometry",
        action="store_true",
        help="synthetic only: no yaw-rate errors in the odometry",
    )
    parser.add_argument(
        "--no-compress", action="store_true", help="MCAP chunks uncompressed (default zstd)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace the bag at BAG")
    return parser


def _is_bag_file(entry: Path) -> bool:
    """An entry of a rosbag2 folder (its metadata, its storage files)."""
    return entry.is_file() and (
        entry.name == "metadata.yaml" or entry.suffix in (".mcap", ".db3", ".db3-shm", ".db3-wal")
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.duration is not None and args.kind != "synthetic":
        fail(
            PROG,
            f"--duration is for synthetic drives: a {args.kind} bag is as long as its "
            "recording (leave --duration out)",
            2,
        )
    duration = 120.0 if args.duration is None else args.duration
    if duration <= 5.0:
        fail(PROG, f"--duration must be > 5 s, got {duration}", 2)
    if args.lane_rate <= 0.0:
        fail(PROG, f"--lane-rate must be > 0, got {args.lane_rate}", 2)
    output = args.output
    existed = False
    try:
        probe_output(output)  # a name too long, no permission, ...: one line
        existed = output.exists()
        with folder_lock(output, PROG):
            check_replaceable(output, args.overwrite, _is_bag_file, "a bag")
            drive = _drive(args, duration)
            with staged_folder(output, make=False) as staging:
                write_raw_bag(
                    staging.path,
                    drive,
                    storage=args.storage,
                    compress=args.storage == "mcap" and not args.no_compress,
                )
                staging.commit()
    except SimError as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word}; {output} {'is as it was' if existed else 'was not written'}", status)
    print(output)
    return 0


def _drive(args: argparse.Namespace, duration: float) -> RawDrive:
    """The drive the arguments ask for."""
    if args.kind == "synthetic":
        drive, _ = synthetic_drive(
            args.seed,
            SyntheticDriveOptions(
                duration_s=duration,
                lane_rate_hz=args.lane_rate,
                odometry_noise=None if args.exact_odometry else CALIBRATED_ODOMETRY_NOISE,
            ),
        )
        return drive
    from lat_sim.data import real_drives

    if args.kind == "udacity":
        odometry = real_drives.udacity_hmb1(args.source or DATA / "udacity_hmb1_center.csv")
    else:
        odometry = real_drives.comma2k19_example1(args.source or DATA / "comma2k19_example1")
    return drive_with_perceived_lanes(odometry, args.seed, lane_rate_hz=args.lane_rate)


if __name__ == "__main__":
    raise SystemExit(main())
