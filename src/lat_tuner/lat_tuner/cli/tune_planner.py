"""``tune --planner SPEC --budget N``: tune a planner node's own parameters through its
spec (design section 11; docs/planner_spec.md). :mod:`lat_tuner.cli.tune` hands over
here once it sees ``--planner``; the general options (``--data``, ``--dcfp``, ``--out``,
``--seed``, ``--test-fraction``, ``--settle``, ``--quiet``, ``--no-plots``, ``--resume``)
mean what they mean for ``tune``, the ones of the CFP search are refused."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import Any

from lat_planner.command_line import fail_lines
from lat_planner.errors import ParameterError
from lat_planner.process_signals import TerminatedError, sigterm_raises, stop_status
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.cli.arguments import fail, warn
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.errors import SimError
from lat_sim.output_files import folder_lock
from lat_sim.planners.converters import is_known_output_type
from lat_sim.planners.spec import PlannerSpec, SpecError, resolve_spec

from lat_tuner.data import TuningData, check_test_fraction, load_tuning_data
from lat_tuner.errors import TunerError
from lat_tuner.planner_report import FinalCosts

PROG = "lat_tuner tune"
# Options of the CFP search that mean nothing for another planner (refused by name).
CFP_ONLY_OPTIONS = (
    "--backend", "--optimizer", "--speed-bands", "--validate-ros", "--scheduler", "--maxiter",
    "--popsize", "--tol", "--atol", "--strategy", "--mutation", "--recombination", "--init",
    "--sigma0",
)  # fmt: skip


def given_options(argv: Sequence[str]) -> set[str]:
    """The long options written on the command line (``--x`` and ``--x=v`` alike)."""
    return {a.split("=", 1)[0] for a in argv if a.startswith("--")}


def check_planner_options(argv: Sequence[str], args: argparse.Namespace) -> None:
    """ValueError naming what cannot go with ``--planner`` (or is missing)."""
    refused = sorted(given_options(argv) & set(CFP_ONLY_OPTIONS))
    if refused:
        raise ValueError(
            f"{', '.join(refused)} cannot go with --planner: they set the CFP search of "
            "lat_planner's weights; a spec's planner is tuned by --budget trials"
        )
    if args.budget is None:
        raise ValueError("--planner needs --budget N (the number of candidates to evaluate)")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")


def _split_names(sections: Sequence[PreparedSection]) -> list[str]:
    return [s.name for s in sections]


def tune_planner(
    parser: argparse.ArgumentParser, args: argparse.Namespace, argv: Sequence[str]
) -> int:
    """``tune --planner``: tune's general checks, then :func:`main_planner` under the lock
    of ``--out``."""
    from lat_tuner.cli.arguments import check_out_folder, dcfp_argument, objective_limits

    try:
        check_planner_options(argv, args)
        args.dcfp_value = dcfp_argument(args.dcfp)
        args.limit_values = objective_limits(args)
        if args.test_fraction is not None:
            check_test_fraction(args.test_fraction)
    except (ValueError, ParameterError, TunerError) as err:
        parser.error(str(err))
    check_out_folder(parser, args.out)
    try:
        with folder_lock(args.out, PROG), sigterm_raises():
            return main_planner(args)
    except SimError as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word}; the trials so far are in {args.out}: --resume continues", status)


EXIT_INFEASIBLE = 3  # as tune's: no candidate holds the --limit values (outputs written)


def main_planner(args: argparse.Namespace) -> int:
    """The run under the lock of ``--out`` (``tune.main`` holds it)."""
    from lat_tuner.planner_report import summarize, write_planner_outputs
    from lat_tuner.planner_tuning import Trial, run_search

    try:
        spec = resolve_spec(args.planner, is_known_output_type)
    except SpecError as err:
        fail_lines(PROG, [f"{err.source}: {p}" for p in err.problems], 2)
    dcfp: DesiredCostFunctionParameters = args.dcfp_value
    try:
        data = load_tuning_data(args.data, args.test_fraction, args.seed)
        for warning in data.warnings:
            warn(PROG, warning["message"])
        bare = next((s.name for s in [*data.train, *data.test] if s.geometry is None), None)
        if bare is not None:
            raise TunerError(
                f"section {bare} has no geometry (centre line and lane estimates) for a "
                "replay: tune on bags, or on folders prepared by this version"
            )
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    workers = args.workers or 1
    progress = _progress(args, spec)

    def on_trial(trial: Trial, done: int, total: int) -> None:
        if progress is not None:
            progress.total = total
            progress.n = done
            best = progress.best = min(progress.best, trial.cost or math.inf)
            progress.set_postfix(best_J=f"{best:.4g}", trial=trial.number)

    sessions: list[Any] = []
    try:
        start_sessions(spec, workers, args.settle, sessions)
        search = run_search(
            spec, sessions, data.train, dcfp, args.budget, args.seed, args.out,
            resume=args.resume, on_trial=on_trial, limits=args.limit_values,
        )  # fmt: skip
        final = _final_costs(sessions, data, dcfp, search.baseline.values, search.best.values)
    except SpecError as err:
        fail_lines(PROG, [f"{err.source}: {p}" for p in err.problems], 2)
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(
            PROG,
            f"{word}; the planner nodes are stopped, the trials so far are in {args.out}/"
            "trials.journal: --resume continues",
            status,
        )
    finally:
        if progress is not None:
            progress.close()
        for session in sessions:
            session.close()
    warnings = [dict(w) for w in data.warnings]
    if search.stateful_warning:
        warnings.append({"kind": "stateful_node", "message": search.stateful_warning})
        warn(PROG, search.stateful_warning)
    settings = {"seed": args.seed, "budget": args.budget, "workers": workers,
                "settle_s": args.settle}  # fmt: skip
    names = {"train_sections": _split_names(data.train), "test_sections": _split_names(data.test)}
    report = summarize(spec, search, dcfp, final, names, settings, warnings)
    try:
        write_planner_outputs(args.out, spec, search, report, plots=not args.no_plots)
    except (SimError, OSError) as err:
        fail(PROG, f"tuning done but writing the report failed: {err}; --resume writes it")
    _print_summary(report)
    if not search.limits_held:
        message = next(w["message"] for w in report["warnings"] if w["kind"] == "infeasible")
        fail(PROG, f"{message} (outputs written, marked infeasible)", EXIT_INFEASIBLE)
    return 0


def start_sessions(spec: PlannerSpec, workers: int, settle_s: float, into: list[Any]) -> None:
    """One started node and its replay per worker, appended to ``into`` as each comes up
    (so a failure closes those already started). Started here, in the main thread: a
    node process dies with the thread that started it (lat_planner.node_process)."""
    from lat_sim.ros.planner_session import PlannerSession

    for worker in range(workers):
        into.append(PlannerSession(spec, worker, settle_s=settle_s))


def _progress(args: argparse.Namespace, spec: PlannerSpec) -> Any:
    if args.quiet:
        return None
    from tqdm import tqdm

    bar = tqdm(total=args.budget + 1, desc=spec.node, unit="trial", file=sys.stderr,
               dynamic_ncols=True)  # fmt: skip
    bar.best = math.inf
    return bar


def _final_costs(
    sessions: Sequence[Any],
    data: TuningData,
    dcfp: DesiredCostFunctionParameters,
    baseline: dict[str, float | int],
    tuned: dict[str, float | int],
) -> FinalCosts:
    """Baseline and tuned J and figures on train and test, the two on two workers where
    there are."""
    from concurrent.futures import ThreadPoolExecutor

    out: FinalCosts = {"train": None, "test": None}
    first, second = sessions[0], sessions[-1]
    with ThreadPoolExecutor(max_workers=2 if first is not second else 1) as pool:
        for split, sections in (("train", data.train), ("test", data.test)):
            if not sections:
                continue
            a = pool.submit(first.evaluate_with_figures, sections, dcfp, baseline)
            b = pool.submit(second.evaluate_with_figures, sections, dcfp, tuned)
            out[split] = (a.result(), b.result())
    return out


def _print_summary(report: dict[str, Any]) -> None:
    print(f"{'data':<6} {'J, baseline':>14} {'J, tuned':>14} {'change':>9}")
    for split in ("train", "test"):
        block = report["costs"][split]
        if block is None:
            print(f"{split:<6} no test set")
            continue
        print(
            f"{split:<6} {block['baseline']:>14.6g} {block['tuned_planner']:>14.6g} "
            f"{100 * block['relative_change']:>+8.2f}%"
        )
    tuned = ", ".join(f"{p['name']}={p['tuned']:.4g}" for p in report["planner"]["parameters"])
    print(f"tuned {report['planner']['node']}: {tuned}")
    for warning in report["warnings"]:
        print(f"warning: {warning['kind']}: {warning['message']}")
