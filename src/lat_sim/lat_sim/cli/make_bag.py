"""``lat_sim make_bag``: raw bags from synthetic roads or the real recorded drives.

Lane estimates come from the camera lane model (:mod:`lat_sim.data.perception`);
a synthetic drive's yaw rate carries the calibrated odometry errors of the
paper-size dataset (:data:`lat_sim.data.drives.CALIBRATED_ODOMETRY_NOISE`)
unless ``--exact-odometry`` is given.

Examples::

    make_bag synthetic -o bags/synthetic_highway --seed 1 --duration 90
    make_bag udacity -o bags/udacity_hmb1 --source data/real/udacity_hmb1_center.csv
    make_bag comma -o bags/comma2k19_example1 --source data/real/comma2k19_example1
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from lat_sim.cli.arguments import OneLineArgumentParser, fail, finite_float, seed_argument
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import (
    CALIBRATED_ODOMETRY_NOISE,
    SyntheticDriveOptions,
    drive_with_perceived_lanes,
    synthetic_drive,
)
from lat_sim.errors import SimError

PROG = "lat_sim make_bag"
DATA = Path("data") / "real"  # the bundled real drives, relative to the workspace


def build_parser() -> OneLineArgumentParser:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("kind", choices=("synthetic", "udacity", "comma"))
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="BAG")
    parser.add_argument("--seed", type=seed_argument, default=0)
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--duration", type=finite_float, default=120.0, help="synthetic only, s")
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.duration <= 5.0:
        fail(PROG, f"--duration must be > 5 s, got {args.duration}", 2)
    if args.lane_rate <= 0.0:
        fail(PROG, f"--lane-rate must be > 0, got {args.lane_rate}", 2)
    try:
        if args.kind == "synthetic":
            drive, _ = synthetic_drive(
                args.seed,
                SyntheticDriveOptions(
                    duration_s=args.duration,
                    lane_rate_hz=args.lane_rate,
                    odometry_noise=None if args.exact_odometry else CALIBRATED_ODOMETRY_NOISE,
                ),
            )
        else:
            from lat_sim.data import real_drives

            if args.kind == "udacity":
                source = args.source or DATA / "udacity_hmb1_center.csv"
                odometry = real_drives.udacity_hmb1(source)
            else:
                source = args.source or DATA / "comma2k19_example1"
                odometry = real_drives.comma2k19_example1(source)
            drive = drive_with_perceived_lanes(odometry, args.seed, lane_rate_hz=args.lane_rate)
        path = write_raw_bag(
            args.output,
            drive,
            storage=args.storage,
            compress=args.storage == "mcap" and not args.no_compress,
        )
    except SimError as err:
        fail(PROG, str(err))
    except KeyboardInterrupt:
        # write_raw_bag removes the partial bag before the interrupt reaches here.
        fail(PROG, f"interrupted; {args.output} was not written", 130)
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
