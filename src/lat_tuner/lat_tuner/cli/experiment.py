"""``lat_tuner experiment``: the paper's protocol over DCFP sets.

Each set is tuned on the training data and judged on the test data; prints
a table like the paper's Tables 2-3 and writes experiment.md / .json.

Example::

    experiment --data .cache/dataset/prepared --sets A-J --seed 1 --out out/experiment
    experiment --data bags --generate 5 --seed 1 --out out/generated
    experiment --data .cache/dataset/prepared --sets A-J --optimizer de,cmaes --out out/both
    experiment --data bags --sets A --limit-sweep lateral_jerk_rms=0.15,0.2,0.25 --out out/sweep
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from lat_planner.planner_parameters import PARAMETER_SPECS
from lat_sim.cli.arguments import OneLineArgumentParser, fail
from lat_sim.data.prepare import PrepareOptions
from lat_sim.errors import SimError

from lat_tuner import horizon_study
from lat_tuner.backends.base import check_backend_options
from lat_tuner.cli.arguments import (
    add_backend_arguments,
    add_objective_arguments,
    add_search_arguments,
    objective_limits,
    search_settings,
)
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


def _number_list(text: str, kind: type, name: str) -> list:
    try:
        values = [kind(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of {name}: {text!r}") from None
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"a value is given twice in {text!r}")
    return values


def _int_list(text: str) -> list[int]:
    """``10,20,30``: horizons, each in the planner's range."""
    values = _number_list(text, int, "integers")
    spec = PARAMETER_SPECS["horizon_steps"]
    for n in values:
        if not spec.low <= n <= spec.high:
            raise argparse.ArgumentTypeError(f"horizon {n} is not in [{spec.low}, {spec.high}]")
    return sorted(values)


def _float_list(text: str) -> list[float]:
    """``0.05,0.1,0.2``: sample times, each in the planner's range."""
    values = _number_list(text, float, "numbers")
    spec = PARAMETER_SPECS["sample_time"]
    for ts in values:
        if not (math.isfinite(ts) and spec.low <= ts <= spec.high):
            raise argparse.ArgumentTypeError(
                f"sample time {ts} is not in [{spec.low}, {spec.high}]"
            )
    return sorted(values)


def _study(parser: OneLineArgumentParser, args: argparse.Namespace) -> int:
    """``--horizons`` / ``--sample-times``: the study of :mod:`lat_tuner.horizon_study`."""
    horizons = args.horizons or [30]
    sample_times = args.sample_times or [0.1]
    try:
        settings = search_settings(args)
        if args.generate is not None:
            raise ValueError("the horizon study tunes the paper's sets: --generate is not for it")
        if args.backend != "inprocess":
            raise ValueError("the horizon study tunes in process: --backend is not for it")
        if len(args.optimizer) > 1:
            raise ValueError("the horizon study tunes with one optimizer: give one --optimizer")
        names = parse_sets(args.sets or "A")
        if len(names) != 1:
            raise ValueError(f"the horizon study tunes one set per cell, got {len(names)}")
    except (ValueError, TunerError) as err:
        parser.error(str(err))
    dcfp = paper_dcfp(names[0])

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    cells = []
    try:
        data = horizon_study.prepare_study_data(
            args.data, sample_times, max(horizons), PrepareOptions(), args.seed, progress=say
        )
        for ts in sample_times:
            for n in horizons:
                cells.append(horizon_study.run_cell(data, n, ts, dcfp, settings))
                c = cells[-1]
                say(
                    f"N={n} Ts={ts:g}: test J·Ts/T {c.test_cost_per_s_tuned_planner:.4g} "
                    f"(DCFP planner {c.test_cost_per_s_dcfp_planner:.4g}), {c.tuning_s:.1f} s"
                )
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    except KeyboardInterrupt:
        fail(
            PROG,
            f"interrupted after {len(cells)} of {len(horizons) * len(sample_times)} cells",
            130,
        )
    table = horizon_study.table_markdown(cells)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        summary = {
            "set": names[0],
            "dcfp": asdict(dcfp),
            "seed": settings.seed,
            "settings": asdict(settings),
            "data": [str(p) for p in args.data],
            "horizons": horizons,
            "sample_times_s": sample_times,
            "train_windows": [w._asdict() for w in data.windows if w.name in set(data.train)],
            "test_windows": [w._asdict() for w in data.windows if w.name in set(data.test)],
            "cost_per_second": "J Ts / T: the stage cost summed times Ts, per second of data",
            "cells": [c.as_json() for c in cells],
        }
        (args.out / "horizon_study.json").write_text(json.dumps(summary, indent=2) + "\n")
        (args.out / "horizon_study.md").write_text(
            f"# Horizon and sample-time study (set {names[0]})\n\n{table}\n"
        )
        horizon_study.heat_map(cells, args.out / "horizon_study.png")
    except OSError as err:
        fail(PROG, f"cannot write to {args.out}: {err}")
    print(table)
    return 0


def _sweep(text: str) -> tuple[str, tuple[float, ...]]:
    from lat_tuner.limit_sweep import parse_sweep

    try:
        return parse_sweep(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _limit_sweep(parser: OneLineArgumentParser, args: argparse.Namespace) -> int:
    """``--limit-sweep``: one set, tuned without the limit and under each value."""
    from lat_tuner.limit_sweep import sweep_limit, write_sweep

    try:
        if args.limit or args.generate is not None or args.horizons or args.sample_times:
            raise ValueError(
                "--limit-sweep tunes one paper set under one limit: without --limit, "
                "--generate, --horizons and --sample-times"
            )
        names = parse_sets(args.sets or "A")
        if len(names) != 1 or len(args.optimizer) != 1:
            raise ValueError("--limit-sweep takes one set in --sets and one --optimizer")
        settings = search_settings(args)
        check_backend_options(args.backend, args.scheduler, args.workers)
        if args.backend == "ros":
            raise ValueError("--limit-sweep needs the figures the ros backend does not give")
    except (ValueError, TunerError) as err:
        parser.error(str(err))
    name, values = args.limit_sweep
    try:
        data = load_tuning_data(args.data, seed=args.seed)
        points = sweep_limit(
            data, names[0], paper_dcfp(names[0]), name, values, settings,
            backend=args.backend, scheduler=args.scheduler, workers=args.workers,
            settle_s=args.settle,
        )  # fmt: skip
        table = write_sweep(args.out, names[0], name, points)
    except (TunerError, SimError, OSError) as err:
        fail(PROG, str(err))
    except KeyboardInterrupt:
        fail(PROG, "interrupted", 130)
    print(table)
    return 0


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
    study = parser.add_argument_group(
        "horizon and sample-time study (raw bags in --data, prepared once per Ts; one set)"
    )
    study.add_argument(
        "--horizons", type=_int_list, metavar="N,N,...", help="horizons N, steps (default 30)"
    )
    study.add_argument(
        "--sample-times",
        type=_float_list,
        metavar="TS,TS,...",
        help="sample times Ts, s, each dividing the largest (default 0.1)",
    )
    parser.add_argument(
        "--limit-sweep",
        type=_sweep,
        metavar="NAME=V1,V2,...",
        help="instead: tune the one set of --sets (default A) without a limit and under "
        "NAME <= each value; writes limit_sweep.md/.json/.png (J against the limit)",
    )
    add_search_arguments(parser, several=True)
    add_objective_arguments(parser)
    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    if args.limit_sweep is not None:
        return _limit_sweep(parser, args)
    if args.horizons is not None or args.sample_times is not None:
        if args.limit or args.settle:
            parser.error("--limit and --settle are for the DCFP sets, not the horizon study")
        return _study(parser, args)
    try:
        searches = [search_settings(args, name) for name in args.optimizer]
        check_backend_options(args.backend, args.scheduler, args.workers)
        limits = objective_limits(args)
        if limits and args.backend == "ros":
            raise ValueError(
                "--limit needs each candidate's driving-dynamics figures, which the ros "
                "backend does not give: use --backend inprocess, reference or dask"
            )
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
            settle_s=args.settle,
            limits=limits,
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
            **(
                {"train_figures": o.result.train_figures, "limits_held": o.result.feasible}
                if o.result.limits
                else {}
            ),
        }
        for o in outcomes
    ]
    summary = {
        "seed": args.seed,
        "data": data.source,
        "optimizers": list(args.optimizer),
        "settings": {s.optimizer: asdict(s) for s in searches},
        "backend": args.backend,
        "settle_s": args.settle,
        "limits": {limit.name: limit.value for limit in limits},
        "train_sections": len(data.train),
        "test_sections": len(data.test),
        "sets": records,
    }
    (args.out / "experiment.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
