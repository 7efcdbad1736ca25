"""``lat_sim synthesize``: seeded synthetic prepared sections (roads of straights,
arcs and clothoids, noisy lane estimates) written as ``.npz``.

Example::

    synthesize -o out/synthetic --seed 1 --count 8

The folder is written whole or not at all (:mod:`lat_sim.output_files`: a staging
folder beside it takes its place once every section is written), by one writer at a
time; a folder that holds files already is refused unless ``--overwrite`` (which
replaces a folder of ``.npz`` sections whole, never adds to it).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lat_planner.process_signals import TerminatedError, stop_status

from lat_sim.cli.arguments import OneLineArgumentParser, fail, finite_float, seed_argument
from lat_sim.closed_loop.section import save_section
from lat_sim.data.synthetic import random_sections
from lat_sim.errors import SimError
from lat_sim.output_files import check_replaceable, folder_lock, probe_output, staged_folder

PROG = "lat_sim synthesize"


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="DIR")
    parser.add_argument("--seed", type=seed_argument, default=0)
    parser.add_argument("--count", type=int, default=8, help="number of sections (default 8)")
    parser.add_argument("--min-duration", type=finite_float, default=6.0, metavar="S")
    parser.add_argument("--max-duration", type=finite_float, default=60.0, metavar="S")
    parser.add_argument(
        "--u-bound",
        type=float,
        default=float("inf"),
        metavar="U",
        help="symmetric kappa_ddot bound in 1/(m s^2) (default: none)",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace the sections already in DIR, whole"
    )
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error(f"--count must be >= 1, got {args.count}")
    if not 0.2 <= args.min_duration <= args.max_duration:
        parser.error("--min-duration must be >= 0.2 s and <= --max-duration")
    if not args.u_bound > 0:
        parser.error(f"--u-bound must be > 0, got {args.u_bound}")
    output = args.output
    try:
        probe_output(output)
        with folder_lock(output, PROG):
            check_replaceable(output, args.overwrite, _is_section, "prepared sections")
            sections = random_sections(
                args.seed,
                args.count,
                duration_s=(args.min_duration, args.max_duration),
                u_bound=args.u_bound if np.isfinite(args.u_bound) else np.inf,
            )
            with staged_folder(output) as staging:
                for section in sections:
                    save_section(section, staging.path / f"{section.name}.npz")
                staging.commit()
    except SimError as err:
        fail(PROG, str(err))
    except OSError as err:
        fail(PROG, f"cannot write to {output}: {err.strerror or err}")
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word}; {output} is as it was", status)
    for section in sections:
        print(output / f"{section.name}.npz")
    return 0


def _is_section(entry: Path) -> bool:
    return entry.is_file() and entry.suffix == ".npz"


if __name__ == "__main__":
    raise SystemExit(main())
