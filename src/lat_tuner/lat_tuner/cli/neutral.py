"""``lat_tuner neutral``: the paper's neutral weights of a dataset.

Runs the closed loop with the probe CFPs (the paper's sets A-J with beta = 1,
or those named by ``--probes``) over all sections of the data (train and test
alike) and prints the inverse variances of the state errors and of the input
(paper section 5.2, :mod:`lat_tuner.neutral`), beside the geometric mean of the
paper's Table 1 sets.

Example::

    neutral --data .cache/dataset/prepared
    neutral --data bags/udacity_hmb1 bags/comma2k19_example1 --json
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lat_planner.process_signals import TerminatedError, stop_status
from lat_planner.weights import WEIGHT_NAMES
from lat_sim.cli.arguments import OneLineArgumentParser, fail
from lat_sim.errors import SimError

from lat_tuner.cli.experiment import parse_sets
from lat_tuner.errors import TunerError
from lat_tuner.neutral import (
    PROBE_SETS,
    load_all_sections,
    neutral_cfp,
    neutral_weights,
)
from lat_tuner.paper_sets import paper_dcfp

PROG = "lat_tuner neutral"


def table_1_geometric_mean() -> np.ndarray:
    """Per weight, the geometric mean of the paper's sets A-J (Table 1)."""
    weights = np.array([paper_dcfp(name).as_tuple() for name in PROBE_SETS])
    return np.exp(np.mean(np.log(weights), axis=0))


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, nargs="+", type=Path, metavar="DIR_OR_BAG")
    parser.add_argument(
        "--probes", default="A-J", help="probe planners: paper sets A-J (default), A,C,F or all"
    )
    parser.add_argument("--json", action="store_true", help='print {"neutral_cfp": {...}} only')
    args = parser.parse_args(argv)
    try:
        probes = parse_sets(args.probes)
    except ValueError as err:
        parser.error(str(err).replace("--sets", "--probes"))
    try:
        sections = load_all_sections(args.data)
        weights = neutral_weights(sections, probes)
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, word, status)
    if args.json:
        print(json.dumps({"neutral_cfp": neutral_cfp(weights)}))
        return 0
    seconds = sum((s.steps - 1) * s.ts for s in sections)
    print(
        f"neutral weights of {len(sections)} sections ({seconds:.1f} s), "
        f"probe planners {','.join(probes)} with beta = 1"
    )
    print(f"{'weight':<20} {'neutral':>11} {'Table 1 gm':>11} {'ratio':>7}")
    for name, w, g in zip(WEIGHT_NAMES, weights, table_1_geometric_mean(), strict=True):
        print(f"{name:<20} {w:>11.4g} {g:>11.4g} {w / g:>7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
