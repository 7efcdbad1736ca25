"""``lat_sim make_dataset``: the paper-size dataset, deterministically.

Seeded synthetic drives (roads of straights, clothoids and arcs within road
design radii; lane estimates from the camera lane model of
:mod:`lat_sim.data.perception`) are written as raw bags and prepared through
``prepare --split`` until the sections add up to at least the paper's 927 s;
drive lengths vary so that sections span 6-60 s. The paper's drives were on
"various types of roads" at 40-100 km/h: here a share ``RURAL_SHARE`` of the
drives are on rural roads at 40-70 km/h (curves down to the design radius of
their speed, about 70-210 m), the others at 40-100 km/h. Prints the dataset
statistics and the preparation time.

``--heading-std`` and ``--curvature-std`` replace the lane estimate's heading and
curvature error levels (1 sigma, normal view; default the calibrated 6.6e-3 rad and
5.5e-5 1/m of :class:`~lat_sim.data.perception.PerceptionErrorModel`) for studies
of how the result depends on them; everything else, the seeds of the error
processes included, stays as it is, so datasets of one seed differ only in those
amplitudes (the errors scale, the roads and drives are the same).

Example::

    make_dataset -o .cache/dataset --seed 2025
    make_dataset -o out/dataset_curvature_x4 --seed 2026 --curvature-std 2.2e-4
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lat_sim.cli import prepare as prepare_cli
from lat_sim.cli.arguments import OneLineArgumentParser, fail, finite_float, seed_argument
from lat_sim.closed_loop.section import load_sections
from lat_sim.data.bag_types import RawDrive
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import (
    CALIBRATED_ODOMETRY_NOISE,
    DEFAULT_PERCEPTION,
    OdometryNoiseModel,
    SyntheticDriveOptions,
    synthetic_drive,
)
from lat_sim.data.perception import PerceptionErrorModel
from lat_sim.errors import SimError

PROG = "lat_sim make_dataset"
PAPER_DURATION_S = 927.0
# Each drive loses about the horizon (3 s) at its end and a step at its start.
LOST_PER_DRIVE_S = 3.2
# Share of the drives on rural roads, and their speed band (km/h).
RURAL_SHARE = 0.4
RURAL_SPEED_KMH = (40.0, 70.0)


def dataset_drives(
    seed: int,
    duration_s: float,
    perception: PerceptionErrorModel = DEFAULT_PERCEPTION,
    odometry_noise: OdometryNoiseModel | None = CALIBRATED_ODOMETRY_NOISE,
) -> list[RawDrive]:
    """The dataset's seeded drives, until their sections add up to ``duration_s``."""
    rng = np.random.default_rng(seed)
    drives: list[RawDrive] = []
    planned = 0.0
    while planned < duration_s:
        # Mostly one or two long sections per drive, some short ones.
        duration = float(
            rng.choice([rng.uniform(10.0, 30.0), rng.uniform(40.0, 125.0)], p=[0.35, 0.65])
        )
        rural = bool(rng.random() < RURAL_SHARE)
        options = SyntheticDriveOptions(
            duration_s=duration,
            speed_kmh=RURAL_SPEED_KMH if rural else (40.0, 100.0),
            odometry_noise=odometry_noise,
        )
        drive, _ = synthetic_drive(int(rng.integers(2**31)), options, perception)
        drives.append(drive)
        planned += duration - LOST_PER_DRIVE_S
    return drives


def _make(
    seed: int,
    duration_s: float,
    perception: PerceptionErrorModel,
    bags_dir: Path,
    prepared_dir: Path,
) -> tuple[int, list[Path], float, float]:
    """Write the drives as bags and prepare them: (prepare's status, bags, seconds each)."""
    bags: list[Path] = []
    start = time.perf_counter()
    try:
        for drive in dataset_drives(seed, duration_s, perception):
            bags.append(write_raw_bag(bags_dir / f"drive_{len(bags):03d}", drive))
    except SimError as err:
        shutil.rmtree(bags_dir, ignore_errors=True)
        fail(PROG, str(err))
    made = time.perf_counter() - start
    start = time.perf_counter()
    try:
        status = prepare_cli.main(
            [*map(str, bags), "-o", str(prepared_dir), "--split", "--seed", str(seed)]
        )
    except SystemExit:  # prepare said why on stderr (e.g. interrupted); its output is as was
        shutil.rmtree(bags_dir, ignore_errors=True)
        raise
    return status, bags, made, time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="DIR")
    parser.add_argument("--seed", type=seed_argument, default=2025)
    parser.add_argument(
        "--duration",
        type=finite_float,
        default=PAPER_DURATION_S,
        metavar="S",
        help="total section duration to reach (default 927 s, as the paper)",
    )
    parser.add_argument(
        "--heading-std",
        type=finite_float,
        default=DEFAULT_PERCEPTION.heading_std_rad,
        metavar="RAD",
        help="lane estimate's heading error, 1 sigma in normal view "
        f"(default {DEFAULT_PERCEPTION.heading_std_rad:g} rad, the calibrated level)",
    )
    parser.add_argument(
        "--curvature-std",
        type=finite_float,
        default=DEFAULT_PERCEPTION.curvature_std_1pm,
        metavar="1/M",
        help="lane estimate's curvature error, 1 sigma in normal view "
        f"(default {DEFAULT_PERCEPTION.curvature_std_1pm:g} 1/m, the calibrated level)",
    )
    args = parser.parse_args(argv)
    if not args.duration > 0.0:
        parser.error(f"--duration must be > 0 s, got {args.duration}")
    for option, value in (
        ("--heading-std", args.heading_std),
        ("--curvature-std", args.curvature_std),
    ):
        if value < 0.0:
            parser.error(f"{option} must be >= 0, got {value}")
    perception = dataclasses.replace(
        DEFAULT_PERCEPTION, heading_std_rad=args.heading_std, curvature_std_1pm=args.curvature_std
    )
    bags_dir, prepared_dir = args.output / "bags", args.output / "prepared"
    try:
        if bags_dir.exists() or prepared_dir.exists():
            fail(PROG, f"{args.output} already holds a dataset; remove it first")
    except OSError as err:
        fail(PROG, f"cannot use {args.output}: {err.strerror or err}")
    try:
        status, bags, made, prepared = _make(
            args.seed, args.duration, perception, bags_dir, prepared_dir
        )
    except KeyboardInterrupt:
        # A dataset is made whole or not at all: the bags of an interrupted run go.
        shutil.rmtree(bags_dir, ignore_errors=True)
        fail(PROG, f"interrupted; nothing kept in {args.output}", 130)
    if status != 0:
        shutil.rmtree(bags_dir, ignore_errors=True)
        return status
    sections = load_sections([prepared_dir / "train", prepared_dir / "test"])
    durations = np.array([(s.steps - 1) * s.ts for s in sections])
    speed = np.concatenate([s.v_sim for s in sections]) * 3.6
    kappa = np.concatenate([s.ref_true[:, 1] for s in sections])
    stats = {
        "drives": len(bags),
        "sections": len(sections),
        "duration_s": float(durations.sum()),
        "section_duration_s": [float(durations.min()), float(durations.max())],
        "speed_kmh": [float(speed.min()), float(speed.max())],
        "curvature_1pm": [float(kappa.min()), float(kappa.max())],
        "bag_generation_s": made,
        "preparation_s": prepared,
        "lane_error": {
            "heading_std_rad": perception.heading_std_rad,
            "curvature_std_1pm": perception.curvature_std_1pm,
        },
    }
    (args.output / "dataset.json").write_text(json.dumps(stats, indent=2) + "\n")
    print(
        f"{stats['drives']} drives, {stats['sections']} sections, "
        f"{stats['duration_s']:.1f} s of sections ({durations.min():.1f}-{durations.max():.1f} s)"
    )
    print(
        f"speed {speed.min():.1f}-{speed.max():.1f} km/h, "
        f"curvature {kappa.min():.5f}..{kappa.max():.5f} 1/m"
    )
    print(f"bags made in {made:.1f} s, prepared in {prepared:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
