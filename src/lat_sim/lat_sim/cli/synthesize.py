"""``lat_sim synthesize``: seeded synthetic prepared sections (roads of straights,
arcs and clothoids, noisy lane estimates) written as ``.npz``.

Example::

    synthesize -o out/synthetic --seed 1 --count 8
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lat_sim.cli.arguments import OneLineArgumentParser, fail, finite_float, seed_argument
from lat_sim.closed_loop.section import save_section
from lat_sim.data.synthetic import random_sections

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
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error(f"--count must be >= 1, got {args.count}")
    if not 0.2 <= args.min_duration <= args.max_duration:
        parser.error("--min-duration must be >= 0.2 s and <= --max-duration")
    if not args.u_bound > 0:
        parser.error(f"--u-bound must be > 0, got {args.u_bound}")
    try:
        sections = random_sections(
            args.seed,
            args.count,
            duration_s=(args.min_duration, args.max_duration),
            u_bound=args.u_bound if np.isfinite(args.u_bound) else np.inf,
        )
        for section in sections:
            path = save_section(section, args.output / f"{section.name}.npz")
            print(path)
    except OSError as err:
        fail(PROG, f"cannot write to {args.output}: {err}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
