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

The dataset folder (``bags/``, ``prepared/``, ``dataset.json``) is made whole or not
at all: everything goes into a staging folder beside it (:mod:`lat_sim.output_files`)
that takes its place at the end, under a lock. An interrupted, failed or killed run
keeps nothing (a killed one's hidden staging is removed by the next run), and a
folder that holds anything already is refused.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lat_planner.process_signals import TerminatedError, stop_status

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
from lat_sim.output_files import atomic_write_text, folder_lock, probe_output, staged_folder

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
    for drive in dataset_drives(seed, duration_s, perception):
        bags.append(write_raw_bag(bags_dir / f"drive_{len(bags):03d}", drive))
    made = time.perf_counter() - start
    start = time.perf_counter()
    status = prepare_cli.prepare(
        [*map(str, bags), "-o", str(prepared_dir), "--split", "--seed", str(seed)]
    )
    return status, bags, made, time.perf_counter() - start


def _statistics(prepared_dir: Path, drives: int, made: float, prepared: float) -> dict:
    sections = load_sections([prepared_dir / "train", prepared_dir / "test"])
    durations = np.array([(s.steps - 1) * s.ts for s in sections])
    speed = np.concatenate([s.v_sim for s in sections]) * 3.6
    kappa = np.concatenate([s.ref_true[:, 1] for s in sections])
    return {
        "drives": drives,
        "sections": len(sections),
        "duration_s": float(durations.sum()),
        "section_duration_s": [float(durations.min()), float(durations.max())],
        "speed_kmh": [float(speed.min()), float(speed.max())],
        "curvature_1pm": [float(kappa.min()), float(kappa.max())],
        "bag_generation_s": made,
        "preparation_s": prepared,
    }


def _relocate(prepare_json: Path, staging: Path, output: Path) -> None:
    """prepare.json names the bags and the output where they were made (the staging
    folder): name them where they will be."""
    text = prepare_json.read_text().replace(json.dumps(str(staging))[1:-1], str(output))
    atomic_write_text(prepare_json, text)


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
    output: Path = args.output
    try:
        probe_output(output)
        with folder_lock(output, PROG):
            if output.is_dir() and any(output.iterdir()):
                fail(PROG, f"{output} already holds a dataset; remove it first")
            with staged_folder(output) as staging:
                status, bags, made, prepared = _make(
                    args.seed,
                    args.duration,
                    perception,
                    staging.path / "bags",
                    staging.path / "prepared",
                )
                if status != 0:
                    return status
                stats = _statistics(staging.path / "prepared", len(bags), made, prepared)
                stats["lane_error"] = {
                    "heading_std_rad": perception.heading_std_rad,
                    "curvature_std_1pm": perception.curvature_std_1pm,
                }
                _relocate(staging.path / "prepared" / "prepare.json", staging.path, output)
                atomic_write_text(staging.path / "dataset.json", json.dumps(stats, indent=2) + "\n")
                staging.commit()
    except SimError as err:
        fail(PROG, f"{err}; nothing kept in {output}")
    except OSError as err:
        fail(PROG, f"cannot write to {output}: {err.strerror or err}; nothing kept")
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word}; nothing kept in {output}", status)
    low, high = stats["section_duration_s"]
    print(
        f"{stats['drives']} drives, {stats['sections']} sections, "
        f"{stats['duration_s']:.1f} s of sections ({low:.1f}-{high:.1f} s)"
    )
    speed, kappa = stats["speed_kmh"], stats["curvature_1pm"]
    print(f"speed {speed[0]:.1f}-{speed[1]:.1f} km/h, curvature {kappa[0]:.5f}..{kappa[1]:.5f} 1/m")
    print(f"bags made in {made:.1f} s, prepared in {prepared:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
