"""``lat_tuner tune``: tune the planner's CFP to a DCFP on recorded data.

Example::

    tune --data bags --dcfp A --seed 1 --out out/tune_A --maxiter 40
    tune --data bags --dcfp A --seed 1 --out out/tune_A_cmaes --optimizer cmaes
    tune --data bags --dcfp A --seed 1 --out out/tune_A_comfort --limit lateral_jerk_rms=0.05

Exit status: 0 done, 1 an error, 2 a bad argument, 3 no candidate holds the ``--limit``
values on the training data (the outputs are written, marked infeasible), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
from lat_planner.errors import ParameterError
from lat_planner.process_signals import TerminatedError, sigterm_raises, stop_status
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.cli.arguments import OneLineArgumentParser, fail, positive_int, warn
from lat_sim.closed_loop.ride_limits import RideLimit
from lat_sim.errors import SimError
from lat_sim.output_files import OutputFolderError, folder_lock

from lat_tuner.backends.base import check_backend_options, make_backend
from lat_tuner.cli.arguments import (
    add_backend_arguments,
    add_objective_arguments,
    add_search_arguments,
    check_out_folder,
    dcfp_argument,
    objective_limits,
    search_settings,
)
from lat_tuner.data import TuningData, check_test_fraction, load_tuning_data
from lat_tuner.errors import TunerError
from lat_tuner.report import add_ros_validation, change_interval_text, write_outputs
from lat_tuner.search import Generation
from lat_tuner.search.checkpoint import FILE_NAME
from lat_tuner.search.settings import SearchSettings
from lat_tuner.speed_schedule import breakpoints_from_kmh
from lat_tuner.tune import TuneResult, check_checkpoint, tune

PROG = "lat_tuner tune"
EXIT_INFEASIBLE = 3  # no candidate holds the --limit values (outputs written)


def build_parser() -> OneLineArgumentParser:
    parser = OneLineArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--data",
        required=True,
        nargs="+",
        type=Path,
        metavar="DIR_OR_BAG",
        help="prepared folder (with train/ and test/), .npz folder or bags",
    )
    parser.add_argument(
        "--dcfp",
        required=True,
        metavar="SET_OR_WEIGHTS",
        help="paper set A-J or W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT",
    )
    parser.add_argument("--out", required=True, type=Path, metavar="DIR")
    add_search_arguments(parser)
    add_objective_arguments(parser)
    add_backend_arguments(parser)
    parser.add_argument(
        "--test-fraction",
        type=float,
        metavar="SHARE",
        help="share of test data when the split is made here (default: the paper's 132/927); "
        "0: no test set, tune on all the data (one section is enough; the report says so)",
    )
    parser.add_argument("--resume", action="store_true", help=f"continue from DIR/{FILE_NAME}")
    parser.add_argument("--no-plots", action="store_true", help="no test-section plot")
    parser.add_argument(
        "--validate-ros",
        action="store_true",
        help="after tuning, replay the test data (train data if there is no test set) "
        "through a started planner node with the tuned parameters set over its parameter "
        "services; its J must equal the offline J to 1e-3 (needs data with geometry: bags, "
        "or folders prepared by this version)",
    )
    parser.add_argument(
        "--speed-bands",
        type=_kmh_list,
        metavar="KMH,KMH,...",
        help="also tune speed-scheduled weights, one value of each state weight per "
        "breakpoint (km/h, increasing, >= 2; 4 K + 1 parameters), judged against the single "
        "CFP by 5-fold cross-validation over whole sections (kept in tuned.yaml only if it "
        "wins held out; always in tuned_scheduled.yaml); runs after the single tuning",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    group = parser.add_argument_group("another planner node (docs/planner_spec.md)")
    group.add_argument(
        "--planner",
        metavar="SPEC",
        help="tune this planner node's own parameters through its spec (YAML, or a shipped "
        "one: lat_planner, pure_pursuit_example) instead of lat_planner's CFP",
    )
    group.add_argument(
        "--budget",
        type=positive_int,
        metavar="N",
        help="with --planner: candidates to evaluate (the node's defaults come on top)",
    )
    return parser


def _kmh_list(text: str) -> tuple[float, ...]:
    """``40,60,80,100`` (km/h) to the planner's breakpoints (m/s)."""
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of speeds in km/h: {text!r}") from None
    try:
        return breakpoints_from_kmh(values)
    except TunerError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def speed_schedule(
    args: argparse.Namespace,
    report: dict[str, object],
    result: TuneResult,
    data: TuningData,
    settings: SearchSettings,
) -> None:
    """``--speed-bands``: cross-validate, tune the schedule on all train data, report."""
    from lat_tuner.report import add_speed_schedule
    from lat_tuner.search.problem import scaled_like
    from lat_tuner.speed_schedule import (
        FOLDS,
        KMH_PER_MPS,
        cost_by_speed_band,
        cross_validate,
        tune_schedule,
    )

    breakpoints = args.speed_bands
    train, test = data.train, data.test
    dcfp = result.dcfp

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    try:
        say(f"speed schedule: {len(breakpoints)} breakpoints, {FOLDS}-fold cross-validation")
        cv = cross_validate(train, dcfp, breakpoints, settings, FOLDS, progress=say)
        final = tune_schedule(train, dcfp, breakpoints, settings, result.tuned_cfp)
        schedule = scaled_like(final.schedule, dcfp)
        single = scaled_like(result.tuned_cfp, dcfp)
        bands = None
        if test:
            bands = {
                "single": cost_by_speed_band(test, single, dcfp, breakpoints),
                "scheduled": cost_by_speed_band(test, schedule, dcfp, breakpoints),
            }
    except (TunerError, SimError) as err:
        fail(PROG, f"speed schedule failed (the single tuning's outputs are written): {err}")
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(
            PROG, f"{word} in the speed schedule (the single tuning's outputs are written)", status
        )
    block = {
        "speed_bands_kmh": [b * KMH_PER_MPS for b in breakpoints],
        "speed_breakpoints_mps": list(breakpoints),
        "schedule": {
            name: list(getattr(schedule, name))
            for name in ("w_lateral_offset", "w_heading", "w_curvature", "w_curvature_rate")
        }
        | {"w_curvature_accel": schedule.w_curvature_accel, "decay": schedule.decay},
        "train_cost": final.outcome.cost,
        "generations": final.outcome.generations,
        "evaluations": final.outcome.evaluations,
        "cross_validation": {
            "folds": [f._asdict() | {"scheduled_wins": f.scheduled_wins} for f in cv.folds],
            "single_cost": cv.single_cost,
            "scheduled_cost": cv.scheduled_cost,
            "wins": cv.wins,
        },
        "kept": cv.keep_schedule,
        "test_by_speed_band": bands,
    }
    try:
        add_speed_schedule(args.out, report, block, schedule, train)
    except OSError as err:
        fail(PROG, f"speed schedule done but writing it failed: {err}")
    print(
        f"speed schedule: won {cv.wins} of {len(cv.folds)} held-out folds, held-out J "
        f"{cv.scheduled_cost:.6g} vs single {cv.single_cost:.6g}: "
        + ("kept (tuned.yaml)" if cv.keep_schedule else "not kept (tuned_scheduled.yaml)")
    )


def print_table(report: dict[str, Any]) -> None:
    costs = report["costs"]
    print(f"{'data':<6} {'J, DCFP planner':>16} {'J, tuned planner':>17} {'change':>9}")
    for label in ("train", "test"):
        c = costs[label]
        if c is None:
            print(f"{label:<6} no test set (--test-fraction 0): judged on the training data only")
            continue
        print(
            f"{label:<6} {c['dcfp_planner']:>16.3f} {c['tuned_planner']:>17.3f} "
            f"{100 * c['relative_change']:>+8.2f}%"
        )
    interval = change_interval_text(cast(dict[str, Any] | None, report.get("test_change")))
    if interval is not None:
        print(interval)
    tuned = report["tuned_cfp"]
    print("tuned CFP: " + ", ".join(f"{k}={v:.4g}" for k, v in tuned.items()))
    for entry in report.get("limits") or []:
        test = "" if entry["test"] is None else f", test {entry['test']:.4g}"
        print(
            f"limit {entry['name']} <= {entry['value']:g} {entry['unit']}: train "
            f"{entry['train']:.4g} ({'held' if entry['held_train'] else 'broken'}){test}; "
            f"DCFP planner train {entry['dcfp_planner_train']:.4g}"
        )
    print_warnings(report)


def print_warnings(report: Mapping[str, Any]) -> None:
    """report.json's ``warnings``, one line each under the table they qualify (stdout:
    stderr is for the one-line error of a failure, and ``--quiet`` silences only the
    progress bar)."""
    for warning in report.get("warnings", []):
        print(f"warning: {warning['kind']}: {warning['message']}")


def validate(out: Path, report: dict[str, object], result: TuneResult, data: TuningData) -> None:
    """``--validate-ros``: the tuned planner through a real node (lat_tuner.validation)."""
    from lat_tuner.search.problem import scaled_like
    from lat_tuner.validation import validate_over_ros

    sections = data.test or data.train
    tuned = scaled_like(result.tuned_cfp, result.dcfp)
    try:
        validation = validate_over_ros(sections, tuned, result.dcfp)
    except (TunerError, SimError) as err:
        fail(PROG, f"validation through a planner node failed (outputs are written): {err}")
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word} during the validation (outputs are written)", status)
    add_ros_validation(out, report, validation.as_json())
    print(
        f"planner node {validation.node}: J = {validation.ros_cost:.6g}, offline "
        f"{validation.offline_cost:.6g} (relative difference {validation.relative_difference:.2g})"
    )


def check_before_tuning(
    args: argparse.Namespace, data: TuningData, dcfp: DesiredCostFunctionParameters
) -> None:
    """What would fail only after the search, refused before it: a DCFP whose own
    planner's J on the training data is not finite (weights that overflow: the report
    could not be written), and ``--validate-ros`` on sections without the geometry a
    planner node needs."""
    from lat_sim.closed_loop.evaluators import evaluate

    if args.validate_ros:
        sections = data.test or data.train
        bare = next((s.name for s in sections if s.geometry is None), None)
        if bare is not None:
            raise TunerError(
                f"--validate-ros replays through a planner node, which needs the sections' "
                f"geometry (bags, or folders prepared by this version): section {bare} has "
                "none; nothing was tuned"
            )
    try:
        planner = dcfp.as_planner_parameters(decay=1.0)
        cost = evaluate(data.train, planner, dcfp, "fast").total_cost
        problem = None if np.isfinite(cost) else f"J = {cost}"
    except SimError as err:  # the evaluators refuse a J that is not finite
        problem = str(err)
    if problem is not None:
        raise TunerError(
            f"--dcfp {args.dcfp}: the DCFP planner's J on the training data is not finite "
            f"({problem}): weights this large overflow, scale them down; nothing was tuned"
        )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    given = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(given)
    if args.planner is not None:
        from lat_tuner.cli.tune_planner import tune_planner

        return tune_planner(parser, args, given)
    if args.budget is not None:
        parser.error("--budget goes with --planner (lat_planner's CFP search: --maxiter)")
    try:
        dcfp = dcfp_argument(args.dcfp)
        settings = search_settings(args)
        check_backend_options(args.backend, args.scheduler, args.workers)
        limits = objective_limits(args)
        if limits and args.backend == "ros":
            raise ValueError(
                "--limit needs each candidate's driving-dynamics figures, which the ros "
                "backend does not give: use --backend inprocess, reference or dask"
            )
        if args.speed_bands and (limits or args.settle):
            raise ValueError(
                "--speed-bands tunes the schedule on the paper's J without limits: run it "
                "without --limit and --settle"
            )
        if args.test_fraction is not None:
            check_test_fraction(args.test_fraction)
        if args.speed_bands and args.validate_ros:
            raise ValueError(
                "--validate-ros replays the single CFP (the ros backend sets constant "
                "weights): run it without --speed-bands"
            )
    except (ValueError, ParameterError, TunerError) as err:
        parser.error(str(err))
    check_out_folder(parser, args.out)
    try:
        lock = folder_lock(args.out, PROG)  # one tuning per --out, held to the end
        with lock, sigterm_raises():  # SIGTERM stops it as Ctrl-C does (exit 143)
            return run(args, dcfp, settings, limits)
    except SimError as err:  # the lock: busy, or the folder cannot be written
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:  # between the stages of run()
        word, status = stop_status(stop)
        fail(
            PROG,
            f"{word}; the report's files are one whole set (the old one or the new), the last "
            f"complete generation is in {args.out / FILE_NAME}: --resume continues",
            status,
        )


def run(
    args: argparse.Namespace,
    dcfp: DesiredCostFunctionParameters,
    settings: SearchSettings,
    limits: tuple[RideLimit, ...] = (),
) -> int:
    """Load, tune and write the outputs (under the lock of ``--out``)."""
    checkpoint = args.out / FILE_NAME
    if not args.resume and checkpoint.exists():
        fail(
            PROG,
            f"{args.out} holds the checkpoint of an earlier tuning ({checkpoint}): "
            "continue it with --resume, or choose another --out",
        )
    try:
        data = load_tuning_data(args.data, args.test_fraction, args.seed)
        for warning in data.warnings:  # also in report.json "warnings"
            warn(PROG, warning["message"])
        check_before_tuning(args, data, dcfp)
        if args.resume:  # before a backend (a cluster, planner nodes) is started
            check_checkpoint(
                checkpoint,
                data.train,
                dcfp,
                settings,
                args.backend,
                settle_s=args.settle,
                limits=limits,
            )
        backend = make_backend(
            args.backend,
            data.train,
            dcfp,
            scheduler=args.scheduler,
            workers=args.workers,
            settle_s=args.settle,
            figures=bool(limits),
        )
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, f"{word} while loading the data; nothing was written", status)
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        progress = tqdm(
            total=settings.maxiter,
            desc=settings.label,
            unit="gen",
            file=sys.stderr,
            dynamic_ncols=True,
        )

    def on_generation(record: Generation, best: np.ndarray) -> None:
        if progress is not None:
            progress.n = record.generation
            rate = record.evaluations / max(record.elapsed_s, 1e-9)
            progress.set_postfix(best=f"{record.best_cost:.4g}", evals_per_s=f"{rate:.0f}")

    try:
        result = tune(
            data.train,
            dcfp,
            settings,
            backend,
            on_generation=on_generation,
            checkpoint=checkpoint,
            resume=args.resume,
            settle_s=args.settle,
            limits=limits,
        )
    except (KeyboardInterrupt, TerminatedError) as stop:
        if progress is not None:
            progress.close()
        word, status = stop_status(stop)
        fail(
            PROG,
            f"{word}; the last complete generation is saved in {checkpoint}, "
            "continue with --resume",
            status,
        )
    except OutputFolderError as err:  # the checkpoint: the one before is intact
        fail(
            PROG,
            f"{err}; the last complete generation is kept in {checkpoint}: free space or "
            "fix the folder, then continue with --resume",
        )
    except (TunerError, SimError) as err:
        fail(PROG, str(err))
    finally:
        if progress is not None:
            progress.close()
        backend.close()
    try:
        report = write_outputs(args.out, result, data, plots=not args.no_plots)
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(
            PROG,
            f"tuning done but {word} while writing the report; the report's files are the "
            f"set before (or none), the tuning is kept in {checkpoint}: --resume writes "
            "the report",
            status,
        )
    except (SimError, OSError) as err:
        fail(
            PROG,
            f"tuning done but writing the report failed: {err}; the report's files are the "
            f"set before (or none), the tuning is kept in {checkpoint}: free space or fix "
            "the folder, then --resume writes the report",
        )
    print_table(report)
    if args.speed_bands:
        speed_schedule(args, report, result, data, settings)
    if args.validate_ros:
        validate(args.out, report, result, data)
    print(
        f"wrote {args.out}/tuned.yaml, report.json, report.md "
        f"({settings.label}: {result.outcome.generations} generations, "
        f"{result.outcome.evaluations} candidate evaluations, {result.wall_time_s:.1f} s)"
    )
    if report.get("limits_held") is False:
        warnings = cast(list[dict[str, str]], report["warnings"])
        warning = next(w for w in warnings if w["kind"] == "infeasible")
        fail(PROG, f"{warning['message']} (outputs written, marked infeasible)", EXIT_INFEASIBLE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
