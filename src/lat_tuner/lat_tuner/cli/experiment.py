"""``lat_tuner experiment``: the paper's protocol over DCFP sets.

Each set is tuned on the training data and judged on the test data; prints
a table like the paper's Tables 2-3 and writes experiment.md / .json.

Example::

    experiment --data .cache/dataset/prepared --sets A-J --seed 1 --out out/experiment
    experiment --data bags --generate 5 --seed 1 --out out/generated
    experiment --data .cache/dataset/prepared --sets A-J --optimizer de,cmaes --out out/both
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from lat_sim.cli.arguments import OneLineArgumentParser, fail
from lat_sim.errors import SimError

from lat_tuner.backends.base import check_backend_options
from lat_tuner.cli.arguments import add_backend_arguments, add_search_arguments, search_settings
from lat_tuner.data import load_tuning_data
from lat_tuner.errors import TunerError
from lat_tuner.experiment import (
    comparison_markdown,
    deviations_markdown,
    generate_dcfps,
    run_experiment,
    table_markdown,
)
from lat_tuner.paper_sets import SET_NAMES, paper_dcfp
from lat_tuner.search.problem import scaled_like

PROG = "lat_tuner experiment"


def parse_sets(text: str) -> list[str]:
    """``A-J``, ``A,C,F`` or ``all``."""
    text = text.strip().upper()
    if text == "ALL":
        return list(SET_NAMES)
    names: list[str] = []
    for part in text.split(","):
        if "-" in part:
            first, last = part.split("-", 1)
            if first not in SET_NAMES or last not in SET_NAMES:
                raise ValueError(f"--sets: {part!r} is not a range of the sets A-J")
            names += list(SET_NAMES[SET_NAMES.index(first) : SET_NAMES.index(last) + 1])
        elif part in SET_NAMES:
            names.append(part)
        else:
            raise ValueError(f"--sets: {part!r} is not one of the paper's sets A-J")
    return names


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, nargs="+", type=Path, metavar="DIR_OR_BAG")
    parser.add_argument("--sets", help="paper sets: A-J (default), A,C,F or all")
    parser.add_argument(
        "--generate",
        type=int,
        metavar="K",
        help="instead: K sets from neutral weights x factors in [0.25, 4]",
    )
    parser.add_argument("--out", required=True, type=Path, metavar="DIR")
    add_search_arguments(parser, several=True)
    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    try:
        searches = [search_settings(args, name) for name in args.optimizer]
        check_backend_options(args.backend, args.scheduler, args.workers)
        if args.generate is not None and args.generate < 1:
            raise ValueError(f"--generate must be >= 1, got {args.generate}")
        if args.generate is not None and args.sets is not None:
            raise ValueError("--sets and --generate exclude each other: give one")
        names = [] if args.generate else parse_sets(args.sets or "A-J")
    except (ValueError, TunerError) as err:
        parser.error(str(err))
    try:
        data = load_tuning_data(args.data, seed=args.seed)
        if args.generate:
            sets = generate_dcfps(data.train, args.generate, args.seed)
        else:
            sets = [(name, paper_dcfp(name)) for name in names]
        outcomes = run_experiment(
            data,
            sets,
            searches,
            backend=args.backend,
            scheduler=args.scheduler,
            workers=args.workers,
        )
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    except KeyboardInterrupt:
        fail(PROG, "interrupted", 130)
    table = table_markdown(outcomes) + "\n\n" + deviations_markdown(outcomes)
    if len(searches) > 1:
        table += "\n\n" + comparison_markdown(outcomes)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "experiment.md").write_text("# Experiment\n\n" + table + "\n")
    records = [
        {
            "set": o.name,
            "optimizer": o.optimizer,
            "dcfp": asdict(o.dcfp),
            "tuned_cfp": asdict(scaled_like(o.result.tuned_cfp, o.dcfp)),
            "test_cost_dcfp_planner": o.test_dcfp_planner,
            "test_cost_tuned_planner": o.test_tuned_planner,
            "relative_change": o.relative_change,
            "generations": o.result.outcome.generations,
            "evaluations": o.result.outcome.evaluations,
            "message": o.result.outcome.message,
            "best_train_cost": o.result.outcome.cost,
            "history": [g._asdict() for g in o.result.outcome.history],
            **{
                f"test_{kind}_abs_deviations_{planner}_planner": getattr(
                    getattr(o, f"test_deviations_{planner}_planner"), f"{kind}_abs"
                ).tolist()
                for planner in ("dcfp", "tuned")
                for kind in ("mean", "max")
            },
            "wall_time_s": o.wall_time_s,
        }
        for o in outcomes
    ]
    summary = {
        "seed": args.seed,
        "data": data.source,
        "optimizers": list(args.optimizer),
        "settings": {s.optimizer: asdict(s) for s in searches},
        "backend": args.backend,
        "train_sections": len(data.train),
        "test_sections": len(data.test),
        "sets": records,
    }
    (args.out / "experiment.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
