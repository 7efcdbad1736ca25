"""Peak memory of ``lat_sim prepare`` against the length of the bag it prepares.

Writes seeded synthetic raw bags of the given lengths (``make_bag synthetic``, the
calibrated lane model) and runs the installed ``prepare`` executable on each, one
process per bag, reading that process's peak resident set (``ru_maxrss`` of the
child). The first figure is the baseline: a bag just long enough for one section, so
the difference is what the data cost, not the imports.

Example::

    python -m lat_sim.bench.prepare_memory --minutes 1,10,60 --json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive

BAG_SEED = 3


def _executable() -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("lat_sim")) / "lib" / "lat_sim" / "prepare"


def _peak_rss_mib(command: list[str]) -> tuple[float, float]:
    """(peak resident MiB, wall s) of one child process running ``command``.

    ``RUSAGE_CHILDREN`` is the largest of all children waited for so far, so each
    measurement runs in a fresh helper process of its own.
    """
    probe = (
        "import resource, subprocess, sys, time\n"
        "start = time.perf_counter()\n"
        "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)\n"
        "wall = time.perf_counter() - start\n"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, wall)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe, *command], check=True, capture_output=True, text=True
    ).stdout.split()
    return int(out[0]) / 1024.0, float(out[1])  # ru_maxrss is KiB on Linux


def measure(minutes: Sequence[float], folder: Path) -> list[dict[str, float]]:
    """Peak memory and time of prepare on a bag of each length (minutes of driving)."""
    rows = []
    for length in minutes:
        bag = folder / f"bag_{length:g}min"
        if not bag.exists():
            drive, _ = synthetic_drive(BAG_SEED, SyntheticDriveOptions(duration_s=60.0 * length))
            write_raw_bag(bag, drive, compress=True)
        out = folder / f"prepared_{length:g}min"
        peak, wall = _peak_rss_mib([str(_executable()), str(bag), "-o", str(out), "--overwrite"])
        rows.append({"minutes": float(length), "peak_rss_mib": peak, "wall_s": wall})
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lat_sim.bench.prepare_memory")
    parser.add_argument("--minutes", default="1,10,60", help="bag lengths, comma-separated")
    parser.add_argument("--keep", type=Path, default=None, help="folder for the bags (reused)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    minutes = [float(x) for x in args.minutes.split(",")]
    start = time.perf_counter()
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        rows = measure(minutes, args.keep)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            rows = measure(minutes, Path(tmp))
    base = rows[0]["peak_rss_mib"]
    for row in rows:
        row["above_first_mib"] = row["peak_rss_mib"] - base
    result = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}",
        "rows": rows,
        "bench_s": time.perf_counter() - start,
        "max_rss_self_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(result["machine"])
        print(f"{'bag (min)':>9} {'peak RSS (MiB)':>15} {'above first':>12} {'wall (s)':>9}")
        for row in rows:
            print(
                f"{row['minutes']:>9g} {row['peak_rss_mib']:>15.1f} "
                f"{row['above_first_mib']:>12.1f} {row['wall_s']:>9.1f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
