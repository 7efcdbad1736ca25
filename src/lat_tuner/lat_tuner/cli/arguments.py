"""Options shared by ``tune`` and ``experiment``: the DCFP, the search settings, the
backend, and the check of ``--out`` before any work.

Each option is written once here, and turned into its value (a DCFP, a
:class:`~lat_tuner.search.DESettings` or :class:`~lat_tuner.search.CMAESSettings`)
by one function, so that both executables pass every option on. An option of
one optimizer given for the other alone is refused with one line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lat_planner.errors import ParameterError
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.cli.arguments import fail
from lat_sim.closed_loop.ride_limits import LIMIT_NAMES, RideLimit, check_limits, parse_limit
from lat_sim.output_files import OutputFolderError, probe_output

from lat_tuner.backends.base import BACKENDS
from lat_tuner.paper_sets import SET_NAMES, paper_dcfp
from lat_tuner.search import INITS, STRATEGIES, CMAESSettings, DESettings, SearchSettings
from lat_tuner.search.optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS

_DEFAULTS = DESettings()
_CMAES_DEFAULTS = CMAESSettings()


def dcfp_argument(text: str) -> DesiredCostFunctionParameters:
    """A paper set A-J or five weights W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT."""
    if text.strip().upper() in SET_NAMES:
        return paper_dcfp(text)
    parts = text.split(",")
    if len(parts) != 5:
        raise ValueError(
            f"--dcfp must be one of the paper's sets {'-'.join((SET_NAMES[0], SET_NAMES[-1]))} "
            f"or 5 comma-separated weights, got {text!r}"
        )
    try:
        return DesiredCostFunctionParameters.from_sequence([float(p) for p in parts])
    except (ValueError, ParameterError) as err:
        raise ValueError(f"--dcfp: {err}") from err


def mutation_argument(text: str) -> float | tuple[float, float]:
    """``F`` or ``FMIN,FMAX`` (dithering)."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"not a number in {text!r}") from err
    if len(values) == 1:
        return values[0]
    if len(values) == 2:
        return (values[0], values[1])
    raise argparse.ArgumentTypeError(f"F or FMIN,FMAX, got {text!r}")


_NAMES = ", ".join(OPTIMIZERS)


def optimizers_argument(text: str) -> list[str]:
    """Names of the registry's optimizers, comma-separated (``experiment --optimizer
    de,cmaes``)."""
    names = [part.strip().lower() for part in text.split(",")]
    for name in names:
        if name not in OPTIMIZERS:
            raise argparse.ArgumentTypeError(
                f"{name!r} is not an optimizer: give one or more of {_NAMES}, comma-separated"
            )
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"an optimizer is named twice in {text!r}")
    return names


def add_search_arguments(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """The optimizer, its settings (:class:`DESettings`, :class:`CMAESSettings`) and the seed.

    ``several``: ``--optimizer`` takes a comma-separated list (experiment).
    """
    described = "; ".join(f"{o.name}: {o.full_name}" for o in OPTIMIZERS.values())
    group = parser.add_argument_group(f"search ({described})")
    if several:
        group.add_argument(
            "--optimizer",
            type=optimizers_argument,
            default=[DEFAULT_OPTIMIZER],
            metavar="|".join(OPTIMIZERS) + "|" + ",".join(OPTIMIZERS),
            help=f"run each named optimizer on every set (default {DEFAULT_OPTIMIZER})",
        )
    else:
        group.add_argument(
            "--optimizer",
            choices=tuple(OPTIMIZERS),
            default=DEFAULT_OPTIMIZER,
            help=f"the search (default {DEFAULT_OPTIMIZER}): {described}",
        )
    group.add_argument(
        "--seed",
        type=int,
        default=_DEFAULTS.seed,
        help="of the search and of a train/test split made here (CMA-ES: < 2**32)",
    )
    group.add_argument(
        "--maxiter",
        type=int,
        default=_DEFAULTS.maxiter,
        help=f"generations at most, DE and CMA-ES (default {_DEFAULTS.maxiter})",
    )
    group.add_argument(
        "--popsize",
        type=int,
        help=f"population = popsize x 5 candidates per generation, DE and CMA-ES "
        f"(default: DE {_DEFAULTS.popsize}; CMA-ES 8 candidates, cmaes's 4 + 3 ln 5)",
    )
    group.add_argument(
        "--tol",
        type=float,
        default=_DEFAULTS.tol,
        help="stop when the costs' standard deviation <= atol + tol |mean| (DE: of the "
        "population; CMA-ES: of a generation's candidates, besides cmaes's own should_stop)",
    )
    group.add_argument(
        "--atol", type=float, default=_DEFAULTS.atol, help="absolute tolerance of the spread"
    )
    group.add_argument(
        "--strategy",
        choices=STRATEGIES,
        help=f"DE only: the mutation strategy (default {_DEFAULTS.strategy})",
    )
    group.add_argument(
        "--mutation",
        type=mutation_argument,
        metavar="F_OR_FMIN,FMAX",
        help="DE only: differential weight in [0, 2), or a range to dither in (default 0.5,1)",
    )
    group.add_argument(
        "--recombination",
        type=float,
        help=f"DE only: crossover probability in [0, 1] (default {_DEFAULTS.recombination})",
    )
    group.add_argument(
        "--init",
        choices=INITS,
        help=f"DE only: how the first population is drawn (default {_DEFAULTS.init})",
    )
    group.add_argument(
        "--sigma0",
        type=float,
        help=f"CMA-ES only: initial step size as a share of each variable's range, in (0, 1] "
        f"(default {_CMAES_DEFAULTS.sigma0})",
    )


def _optimizers(args: argparse.Namespace) -> list[str]:
    return list(args.optimizer) if isinstance(args.optimizer, list) else [args.optimizer]


def check_optimizer_options(args: argparse.Namespace) -> None:
    """Refuse an option given for an optimizer that none of ``--optimizer`` names."""
    names = _optimizers(args)
    for owner in OPTIMIZERS.values():
        if owner.name in names:
            continue
        for option in owner.own_options:
            if getattr(args, option, None) is not None:
                raise ValueError(
                    f"--{option} is an option of {owner.full_name} (--optimizer {owner.name}): "
                    f"it has no meaning for --optimizer {','.join(names)}"
                )


def search_settings(args: argparse.Namespace, optimizer: str | None = None) -> SearchSettings:
    """The settings the search options name for ``optimizer`` (default: ``--optimizer``).

    Raises ValueError for an option of the other optimizer and SettingsError
    (with the valid range) for a bad value.
    """
    check_optimizer_options(args)
    name = optimizer if optimizer is not None else _optimizers(args)[0]
    return OPTIMIZERS[name].settings_from_options(vars(args))


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Which backend evaluates the candidates, and its options."""
    group = parser.add_argument_group("backend")
    group.add_argument(
        "--backend", choices=BACKENDS, default="inprocess", help="evaluator of the candidates"
    )
    group.add_argument(
        "--scheduler", metavar="ADDRESS", help="dask: join this scheduler (default: a LocalCluster)"
    )
    group.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="dask: LocalCluster workers (default: one per core); ros: planner pairs (default 1)",
    )


def limit_argument(text: str) -> RideLimit:
    """``NAME=VALUE``: an upper limit on a driving-dynamics figure (``--limit``)."""
    try:
        return parse_limit(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def settle_argument(text: str) -> float:
    """``--settle S``: seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (value >= 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a number of seconds >= 0, got {text!r}")
    return value


def add_objective_arguments(parser: argparse.ArgumentParser) -> None:
    """What the search minimises beside the DCFP: ``--settle`` and ``--limit``."""
    group = parser.add_argument_group("objective (J and limits)")
    group.add_argument(
        "--settle",
        type=settle_argument,
        default=0.0,
        metavar="S",
        help="leave the first S seconds of every section out of J and of the limits' "
        "figures (the closed loop still runs them; default 0, the paper's J)",
    )
    group.add_argument(
        "--limit",
        type=limit_argument,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an upper limit on a driving-dynamics figure of the training closed loops "
        f"(repeatable; NAME one of {', '.join(LIMIT_NAMES)}); the search ranks candidates "
        "by Deb's feasibility rules, exit 3 if none holds them",
    )


def objective_limits(args: argparse.Namespace) -> tuple[RideLimit, ...]:
    """The ``--limit`` values, canonical order; ValueError for a figure named twice."""
    return check_limits(args.limit)


def check_out_folder(parser: argparse.ArgumentParser, out: Path) -> None:
    """Before anything is evaluated: --out is a folder that can be written (or made): a
    file written and removed there (a full disk, no permission, a path under /proc)."""
    # exit 1, as every writer's "cannot write" (not 2: the argument is well formed)
    if out.exists() and not out.is_dir():
        fail(parser.prog, f"--out {out} exists and is not a folder")
    if out.is_symlink():
        fail(parser.prog, f"--out {out} is a link: give the folder itself")
    try:
        probe_output(out)
    except OutputFolderError as err:
        fail(parser.prog, f"--out: {err}")
