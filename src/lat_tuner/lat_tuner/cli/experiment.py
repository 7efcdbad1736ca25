"""``lat_tuner experiment``: the paper's protocol over DCFP sets.

Each set is tuned on the training data and judged on the test data; prints
a table like the paper's Tables 2-3 and writes experiment.md / .json.

One experiment at a time writes ``--out`` (a lock beside it, as tune's); ``--out`` is
probed by a write before any tuning. Each set's tuning keeps its checkpoint in
``OUT/checkpoints/draw_<i>/<set>_<optimizer>.npz`` after every generation, and
``OUT/experiment_state.json`` says what the experiment is and which sets are
finished: a killed or interrupted experiment continues with ``--resume`` to the
uninterrupted run's costs, bit for bit. ``--repeats K`` runs the protocol over K
draws of the split (split seeds seed .. seed+K-1, the paper's test share; a folder
split into train/ and test/ is pooled and split again) and adds the spread of the
result over the draws (``repeats`` and ``summary`` in experiment.json). ``--datasets K``
(instead of ``--data``) makes the data too: K datasets of ``make_dataset`` seeds
S..S+K-1 (``--dataset-seed S``, default 2025; ``--dataset-duration``, default the
paper's 927 s), prepared in memory, each split with every split seed: K x repeats draws.

Example::

    experiment --data .cache/dataset/prepared --sets A-J --seed 1 --out out/experiment
    experiment --data bags --generate 5 --seed 1 --out out/generated
    experiment --data .cache/dataset/prepared --sets A-J --optimizer de,cmaes --out out/both
    experiment --data bags --sets A --limit-sweep lateral_jerk_rms=0.15,0.2,0.25 --out out/sweep
    experiment --data bags --sets A-J --repeats 5 --seed 1 --out out/repeats
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import NamedTuple

from lat_planner.planner_parameters import PARAMETER_SPECS
from lat_planner.process_signals import TerminatedError, stop_status
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.cli.arguments import (
    OneLineArgumentParser,
    fail,
    finite_float,
    positive_int,
    seed_argument,
    warn,
)
from lat_sim.closed_loop.ride_limits import RideLimit
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.prepare import PrepareOptions
from lat_sim.errors import SimError
from lat_sim.output_files import OutputFolderError, atomic_write_text, file_set, folder_lock

from lat_tuner import horizon_study
from lat_tuner.backends.base import check_backend_options
from lat_tuner.cli.arguments import (
    add_backend_arguments,
    add_objective_arguments,
    add_search_arguments,
    check_out_folder,
    objective_limits,
    search_settings,
)
from lat_tuner.data import TuningData, load_tuning_data
from lat_tuner.errors import TunerError
from lat_tuner.experiment import (
    SetOutcome,
    comparison_markdown,
    deviations_markdown,
    generate_dcfps,
    repeats_markdown,
    repeats_summary,
    run_experiment,
    split_draws,
    table_markdown,
)
from lat_tuner.paper_sets import SET_NAMES, paper_dcfp
from lat_tuner.search.checkpoint import normalized
from lat_tuner.search.problem import scaled_like
from lat_tuner.search.settings import SearchSettings

PROG = "lat_tuner experiment"
DATASET_SEED = 2025  # make_dataset's default seed
PAPER_DURATION_S = 927.0  # make_dataset's default: the paper's seconds of sections
STATE_FILE = "experiment_state.json"
CHECKPOINTS = "checkpoints"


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
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(
            PROG,
            f"{word} after {len(cells)} of {len(horizons) * len(sample_times)} cells",
            status,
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
        with file_set(args.out, "horizon_study") as files:  # the three together or none
            text = json.dumps(summary, indent=2) + "\n"
            atomic_write_text(files.path("horizon_study.json"), text)
            atomic_write_text(
                files.path("horizon_study.md"),
                f"# Horizon and sample-time study (set {names[0]})\n\n{table}\n",
            )
            horizon_study.heat_map(cells, files.path("horizon_study.png"))
            files.commit()
    except OutputFolderError as err:
        fail(PROG, f"study done but writing it failed: {err}")
    except OSError as err:
        fail(PROG, f"study done but writing it failed: cannot write to {args.out}: {err}")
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
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, word, status)
    print(table)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", nargs="+", type=Path, metavar="DIR_OR_BAG")
    parser.add_argument("--sets", help="paper sets: A-J (default), A,C,F or all")
    parser.add_argument(
        "--generate",
        type=int,
        metavar="K",
        help="instead: K sets from neutral weights x factors in [0.25, 4]",
    )
    parser.add_argument("--out", required=True, type=Path, metavar="DIR")
    parser.add_argument(
        "--repeats",
        type=positive_int,
        default=1,
        metavar="K",
        help="run the protocol over K draws of the train/test split, split seeds "
        "seed..seed+K-1 (default 1: the one split, as given or drawn with --seed)",
    )
    parser.add_argument(
        "--datasets",
        type=positive_int,
        metavar="K",
        help="instead of --data: K datasets made as make_dataset makes them, seeds "
        "S..S+K-1 (--dataset-seed), each split with every split seed of --repeats",
    )
    parser.add_argument(
        "--dataset-seed",
        type=seed_argument,
        default=DATASET_SEED,
        metavar="S",
        help=f"--datasets: the first make_dataset seed (default {DATASET_SEED})",
    )
    parser.add_argument(
        "--dataset-duration",
        type=finite_float,
        default=PAPER_DURATION_S,
        metavar="S",
        help="--datasets: section seconds per dataset (default 927, the paper's)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help=f"continue the experiment in DIR ({STATE_FILE}, {CHECKPOINTS}/)",
    )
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
    study_asked = args.horizons is not None or args.sample_times is not None
    if study_asked and (args.limit or args.settle):
        parser.error("--limit and --settle are for the DCFP sets, not the horizon study")
    if args.limit_sweep is not None and (
        args.repeats != 1 or args.resume or args.datasets is not None
    ):
        parser.error("--repeats, --datasets and --resume are for the protocol, not --limit-sweep")
    if study_asked and (args.repeats != 1 or args.resume or args.datasets is not None):
        parser.error(
            "--repeats, --datasets and --resume are for the protocol, not the horizon study"
        )
    if (args.data is None) == (args.datasets is None):
        parser.error("give the data: --data DIR_OR_BAG ... or --datasets K (one of them)")
    if args.datasets is None and (
        args.dataset_seed != DATASET_SEED or args.dataset_duration != PAPER_DURATION_S
    ):
        parser.error("--dataset-seed and --dataset-duration are for --datasets")
    if not args.dataset_duration > 0.0:
        parser.error(f"--dataset-duration must be > 0 s, got {args.dataset_duration}")
    limits: tuple[RideLimit, ...] = ()
    if not study_asked and args.limit_sweep is None:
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
    check_out_folder(parser, args.out)
    try:
        with folder_lock(args.out, PROG):  # one experiment per --out, held to the end
            if args.limit_sweep is not None:
                return _limit_sweep(parser, args)
            if study_asked:
                return _study(parser, args)
            return _protocol(args, searches, names, limits)
    except SimError as err:  # the lock: busy, or the folder cannot be written
        fail(PROG, str(err))


class Draw(NamedTuple):
    """One draw of the protocol's data: its train/test split and the seeds that made it
    (None: the split given in --data; the data of --data)."""

    data: TuningData
    split_seed: int | None
    dataset_seed: int | None

    @property
    def label(self) -> str:
        seeds = [] if self.dataset_seed is None else [f"dataset seed {self.dataset_seed}"]
        seeds.append("given split" if self.split_seed is None else f"split seed {self.split_seed}")
        return ", ".join(seeds)


def _dataset_sections(seed: int, duration_s: float) -> list[PreparedSection]:
    """The sections ``make_dataset --seed SEED --duration D`` prepares, made in memory
    (the same drives and names: drive_000_000, ...)."""
    from lat_sim.cli.make_dataset import dataset_drives
    from lat_sim.data.prepare import prepare_drive

    sections: list[PreparedSection] = []
    for i, drive in enumerate(dataset_drives(seed, duration_s)):
        sections += prepare_drive(drive, f"drive_{i:03d}", PrepareOptions()).sections
    return sections


def _draws(args: argparse.Namespace) -> list[Draw]:
    """The data of each draw, and its seeds."""
    seeds = list(range(args.seed, args.seed + args.repeats))
    if args.datasets is not None:
        draws = []
        for dataset_seed in range(args.dataset_seed, args.dataset_seed + args.datasets):
            source = f"make_dataset --seed {dataset_seed} --duration {args.dataset_duration:g}"
            sections = _dataset_sections(dataset_seed, args.dataset_duration)
            split = split_draws(sections, source, args.seed, args.repeats)
            draws += [Draw(d, s, dataset_seed) for d, s in zip(split, seeds, strict=True)]
        return draws
    if args.repeats == 1:
        data = load_tuning_data(args.data, seed=args.seed)
        return [Draw(data, None if data.split == "given" else args.seed, None)]
    paths = [Path(p) for p in args.data]
    if len(paths) == 1 and (paths[0] / "train").is_dir():
        pooled = load_tuning_data(paths, seed=args.seed)
        sections = [*pooled.train, *pooled.test]
    else:
        pooled = load_tuning_data(paths, test_fraction=0.0)
        sections = pooled.train
    split = split_draws(sections, pooled.source, args.seed, args.repeats, pooled.warnings)
    return [Draw(d, s, None) for d, s in zip(split, seeds, strict=True)]


def _distinct_splits(draws: Sequence[Draw]) -> int:
    """How many draws differ in their test sections; a warning on stderr names each
    draw that repeats an earlier one (the split search finds the same best split for
    several seeds when the data has few sections: those draws add no spread)."""
    seen: dict[tuple[object, ...], int] = {}
    for i, draw in enumerate(draws):
        key = (draw.dataset_seed, *sorted(s.name for s in draw.data.test))
        if key in seen:
            j = seen[key]
            warn(
                PROG,
                f"draws {j + 1} and {i + 1} ({draws[j].label} and {draw.label}) have the "
                "same test sections: with this few sections the split search finds the same "
                "best split for several seeds",
            )
        else:
            seen[key] = i
    return len(seen)


def _identity(
    args: argparse.Namespace,
    searches: Sequence[SearchSettings],
    sets: Sequence[tuple[str, DesiredCostFunctionParameters]],
    draws: Sequence[Draw],
    limits: Sequence[RideLimit] = (),
) -> dict[str, object]:
    """What a resumed experiment must share with the one it continues."""
    from lat_tuner.data import fingerprint

    return normalized(
        {
            "data": [str(p) for p in args.data]
            if args.data is not None
            else ["make_dataset", args.dataset_seed, args.datasets, args.dataset_duration],
            "sets": [[name, asdict(dcfp)] for name, dcfp in sets],
            "settings": [asdict(s) for s in searches],
            "backend": args.backend,
            "seed": args.seed,
            "repeats": args.repeats,
            "settle_s": args.settle,
            "limits": {limit.name: limit.value for limit in limits},
            "draws": [[fingerprint(d.data.train), fingerprint(d.data.test)] for d in draws],
        }
    )


def _write_state(path: Path, identity: dict[str, object], finished: list[str]) -> None:
    state = {"identity": identity, "finished": finished}
    atomic_write_text(path, json.dumps(state, indent=2) + "\n")


def _resumed_state(path: Path, identity: dict[str, object]) -> list[str]:
    """The finished sets of the experiment in ``path``, refused unless it is this one."""
    try:
        state = json.loads(path.read_text())
        stored, finished = state["identity"], list(state["finished"])
    except FileNotFoundError:
        fail(PROG, f"--resume: {path.parent} holds no experiment to continue ({path} is missing)")
    except (OSError, ValueError, KeyError, TypeError) as err:
        fail(PROG, f"--resume: {path} is not an experiment's state: {err}")
    if not isinstance(stored, dict):
        fail(PROG, f"--resume: {path} is not an experiment's state")
    differ = [key for key in identity if stored.get(key) != identity[key]]
    if differ:
        fail(
            PROG,
            f"--resume: {path.parent} holds another experiment (its {', '.join(differ)} "
            "differ from these options): give the options it was started with, or "
            "another --out",
        )
    return [str(f) for f in finished]


def _records(outcomes: Sequence[SetOutcome]) -> list[dict[str, object]]:
    return [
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


def _tables(outcomes: Sequence[SetOutcome], several: bool) -> str:
    table = table_markdown(outcomes) + "\n\n" + deviations_markdown(outcomes)
    if several:
        table += "\n\n" + comparison_markdown(outcomes)
    return table


def _protocol(
    args: argparse.Namespace,
    searches: list[SearchSettings],
    names: list[str],
    limits: Sequence[RideLimit] = (),
) -> int:
    """Load, tune every set of every draw (checkpointed), write the outputs (under the
    lock of ``--out``)."""
    state_path, checkpoints = args.out / STATE_FILE, args.out / CHECKPOINTS
    if not args.resume and (state_path.exists() or checkpoints.exists()):
        fail(
            PROG,
            f"{args.out} holds an earlier experiment ({STATE_FILE}, {CHECKPOINTS}/): "
            "continue it with --resume, or choose another --out",
        )
    try:
        draws = _draws(args)
        for warning in draws[0].data.warnings:  # also in experiment.json "warnings"
            warn(PROG, warning["message"])
        if args.generate:
            sets = generate_dcfps(draws[0].data.train, args.generate, args.seed)
        else:
            sets = [(name, paper_dcfp(name)) for name in names]
        identity = _identity(args, searches, sets, draws, limits)
        distinct = _distinct_splits(draws)
        if args.resume:
            finished = _resumed_state(state_path, identity)
        else:
            finished = []
            _write_state(state_path, identity, finished)
        by_draw: list[list[SetOutcome]] = []
        for i, draw in enumerate(draws):
            label = f"draw {i + 1}"

            def done(outcome: SetOutcome, label: str = label) -> None:
                entry = f"{label}: {outcome.name} {outcome.optimizer}"
                if entry not in finished:
                    finished.append(entry)
                _write_state(state_path, identity, finished)

            by_draw.append(
                run_experiment(
                    draw.data,
                    sets,
                    searches,
                    backend=args.backend,
                    scheduler=args.scheduler,
                    workers=args.workers,
                    checkpoints=checkpoints / f"draw_{i + 1}",
                    resume=args.resume,
                    settle_s=args.settle,
                    limits=limits,
                    on_outcome=done,
                )
            )
    except OutputFolderError as err:  # a checkpoint or the state: what was there is kept
        fail(
            PROG,
            f"{err}; the finished sets and the last complete generation are kept in "
            f"{checkpoints}: free space or fix the folder, then continue with --resume",
        )
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(
            PROG,
            f"{word}; the finished sets and the last complete generation are kept in "
            f"{checkpoints}: continue with --resume",
            status,
        )
    several = len(searches) > 1
    spreads = {s.optimizer: repeats_summary(by_draw, s.optimizer) for s in searches}
    if len(draws) == 1:
        table = _tables(by_draw[0], several)
    else:
        parts = [
            f"## Draw {i + 1} ({draw.label})\n\n{_tables(outcomes, several)}"
            for i, (draw, outcomes) in enumerate(zip(draws, by_draw, strict=True))
        ]
        labels = [draw.label for draw in draws]
        table = (
            "\n\n".join(parts)
            + "\n\n## Over the draws\n\n"
            + "\n\n".join(repeats_markdown(spread, labels) for spread in spreads.values())
        )
    first = spreads[searches[0].optimizer]
    summary = first.as_json() | {"distinct_splits": distinct}
    if several:
        summary["by_optimizer"] = {name: spread.as_json() for name, spread in spreads.items()}
    record = {
        "seed": args.seed,
        "data": draws[0].data.source,
        "optimizers": list(args.optimizer),
        "settings": {s.optimizer: asdict(s) for s in searches},
        "backend": args.backend,
        "settle_s": args.settle,
        "limits": {limit.name: limit.value for limit in limits},
        "train_sections": len(draws[0].data.train),
        "test_sections": len(draws[0].data.test),
        "warnings": [dict(w) for w in draws[0].data.warnings],
        "sets": _records(by_draw[0]),
        "repeats": [
            {
                "draw": i + 1,
                "split_seed": draw.split_seed,
                "dataset_seed": draw.dataset_seed,
                "data": draw.data.source,
                "train_sections": [s.name for s in draw.data.train],
                "test_sections": [s.name for s in draw.data.test],
                "mean_test_change": first.draw_mean_test_changes[i],
                "sets": _records(outcomes),
            }
            for i, (draw, outcomes) in enumerate(zip(draws, by_draw, strict=True))
        ],
        "summary": summary,
    }
    try:
        with file_set(args.out, "experiment") as files:  # the table and the record together
            atomic_write_text(files.path("experiment.md"), "# Experiment\n\n" + table + "\n")
            atomic_write_text(files.path("experiment.json"), json.dumps(record, indent=2) + "\n")
            files.commit()
    except OutputFolderError as err:
        fail(
            PROG,
            f"experiment done but writing it failed: {err}; the old experiment.md and "
            "experiment.json are as they were (or none), the tunings are kept: free space "
            "or fix the folder, then --resume writes them",
        )
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
