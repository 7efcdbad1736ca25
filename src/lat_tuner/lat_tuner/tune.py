"""Tuning a planner CFP to a DCFP on training sections (paper eq. 10-11).

``tune(train, dcfp, settings, backend)`` searches (log10 w_d, log10 w_theta,
log10 w_kappa, log10 w_kappa_dot, beta) with w_kappa_ddot = 1, started at the
DCFP (:mod:`lat_tuner.search.problem`), by differential evolution or CMA-ES
(:mod:`lat_tuner.search.optimizers`: the type of ``settings`` chooses). The caller
builds the backend (:func:`lat_tuner.backends.base.make_backend`) and closes it.

``limits`` (``--limit``, upper limits on the driving-dynamics figures of the training
closed loops, :mod:`lat_sim.closed_loop.ride_limits`) make the search a constrained one:
candidates are ranked by Deb's feasibility rules (:mod:`lat_tuner.search.feasibility`).
``settle_s`` (``--settle``) is passed to the backend by the caller; both are part of the
checkpoint's identity (a resume with other limits or another settle time is refused).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.ride_limits import LIMIT_NAMES, RideLimit, total_violation
from lat_sim.closed_loop.section import PreparedSection
from numpy.typing import NDArray

from lat_tuner.backends.base import Backend, FigureBackend, backend_name
from lat_tuner.data import fingerprint
from lat_tuner.errors import TunerError
from lat_tuner.search import SearchOutcome, SearchSettings
from lat_tuner.search.feasibility import ranking_values
from lat_tuner.search.generations import OnGeneration
from lat_tuner.search.optimizers import optimizer_of
from lat_tuner.search.problem import BOUNDS, cfp_from_variables, cfp_rows, initial_variables


class TuneResult(NamedTuple):
    dcfp: DesiredCostFunctionParameters
    initial_cfp: CostFunctionParameters  # beta = 1, DCFP scaled to w_kappa_ddot = 1
    tuned_cfp: CostFunctionParameters  # w_kappa_ddot = 1
    outcome: SearchOutcome
    settings: SearchSettings  # the seed is settings.seed; settings.optimizer names the search
    backend: str
    data_fingerprint: str
    steps_per_candidate: int
    wall_time_s: float
    settle_s: float = 0.0  # --settle: seconds at the start of each section left out of J
    limits: tuple[RideLimit, ...] = ()  # --limit, in ride_limits.LIMIT_NAMES order
    # With limits: the tuned CFP's figures on the training data (LIMIT_NAMES -> value),
    # and whether it holds every limit there.
    train_figures: dict[str, float] | None = None
    feasible: bool | None = None


def _identity(
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    backend: str,
    settle_s: float = 0.0,
    limits: Sequence[RideLimit] = (),
) -> dict[str, Any]:
    identity: dict[str, Any] = {
        "dcfp": asdict(dcfp),
        "train_fingerprint": fingerprint(train),
        "backend": backend,
    }
    # Recorded only when given, so that a checkpoint of an earlier version (the paper's J,
    # no limits) still resumes.
    if settle_s:
        identity["settle_s"] = float(settle_s)
    if limits:
        identity["limits"] = {limit.name: float(limit.value) for limit in limits}
    return identity


def limited_objective(
    backend: FigureBackend, limits: Sequence[RideLimit]
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """The search's objective with limits: Deb's ranking value of each candidate
    (:func:`lat_tuner.search.feasibility.ranking_values`) from its J and its total
    relative violation on the training data."""

    def objective(population: NDArray[np.float64]) -> NDArray[np.float64]:
        costs, figures = backend.costs_and_figures(cfp_rows(population))
        return ranking_values(costs, total_violation(figures, limits))

    return objective


def figures_of(backend: FigureBackend, cfp: CostFunctionParameters) -> dict[str, float]:
    """One CFP's driving-dynamics figures on the backend's sections, by name."""
    _, figures = backend.costs_and_figures(np.array([cfp.as_tuple()], dtype=np.float64))
    return dict(zip(LIMIT_NAMES, map(float, figures[0]), strict=True))


def check_checkpoint(
    path: Path,
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    settings: SearchSettings,
    backend: str,
    *,
    settle_s: float = 0.0,
    limits: Sequence[RideLimit] = (),
) -> None:
    """Raise :class:`~lat_tuner.errors.CheckpointError` unless ``path`` resumes the
    tuning ``tune(train, dcfp, settings, <backend named backend>, ...)`` with these
    ``settle_s`` and ``limits``: before a caller starts an expensive backend."""
    identity = _identity(train, dcfp, backend, settle_s, limits)
    optimizer_of(settings).check_resume(path, BOUNDS, initial_variables(dcfp), settings, identity)


def tune(
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    settings: SearchSettings,
    backend: Backend,
    *,
    on_generation: OnGeneration | None = None,
    checkpoint: Path | None = None,
    resume: bool = False,
    settle_s: float = 0.0,
    limits: Sequence[RideLimit] = (),
) -> TuneResult:
    """Tune the CFP on ``train`` so that the closed loop comes closest to ``dcfp``.

    ``backend`` evaluates a population of CFPs on ``train`` (built by the
    caller for these sections and this DCFP; not closed here).
    ``on_generation(record, best_variables)`` reports progress after each
    generation; ``checkpoint`` is the file the state is written to after each
    generation, and ``resume`` continues from it (refused, before any
    evaluation, if it is of another tuning or damaged). ``settle_s``: the settle time
    the backend was built with (recorded in the checkpoint). ``limits``: the constrained
    search (module docstring); the backend must give figures (``make_backend(...,
    figures=True)``).
    """
    if not train:
        raise TunerError("no training sections to tune on")
    search = optimizer_of(settings).run  # TunerError for settings of no search
    start = time.perf_counter()
    x0 = initial_variables(dcfp)
    name = backend_name(backend)
    limits = tuple(limits)
    identity = _identity(train, dcfp, name, settle_s, limits)
    if limits and not hasattr(backend, "costs_and_figures"):
        raise TunerError(f"the {name} backend gives no driving-dynamics figures for --limit")
    objective = (
        limited_objective(backend, limits)  # type: ignore[arg-type]  # checked just above
        if limits
        else lambda population: backend.costs(cfp_rows(population))
    )
    outcome = search(
        objective,
        BOUNDS,
        x0,
        settings,
        on_generation=on_generation,
        checkpoint=checkpoint,
        resume=resume,
        identity=identity,
    )
    tuned = cfp_from_variables(outcome.variables)
    train_figures, feasible = None, None
    if limits:
        train_figures = figures_of(backend, tuned)  # type: ignore[arg-type]  # limits imply a FigureBackend, checked where the objective is made
        figures = np.array([[train_figures[n] for n in LIMIT_NAMES]])
        feasible = bool(total_violation(figures, limits)[0] == 0.0)
    return TuneResult(
        dcfp,
        cfp_from_variables(x0),
        tuned,
        outcome,
        settings,
        name,
        identity["train_fingerprint"],
        backend.steps_per_candidate,
        time.perf_counter() - start,
        float(settle_s),
        limits,
        train_figures,
        feasible,
    )
