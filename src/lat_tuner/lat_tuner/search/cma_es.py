"""CMA-ES (``cmaes.CMA``) stepped a generation at a time, with exact resume.

The same protocol as :mod:`lat_tuner.search.de`: each generation asks the
optimizer for a whole population, evaluates it with one objective call (so
every backend evaluates it at once, as DE's vectorised path does), tells the
costs back, and writes the optimizer's complete state, its random generator's
state and the history to the checkpoint. A run resumed from a checkpoint
continues where the saved one stopped: every later generation's population,
mean and costs are bit for bit those of the uninterrupted run.

CMA-ES is not elitist: the result is the best candidate evaluated in any
generation, and the history's ``best_cost`` is that best so far.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import lat_tuner.search.cmaes_state as cmaes_state
from lat_tuner.errors import CheckpointError
from lat_tuner.search.checkpoint import (
    CheckpointData,
    check_identity,
    check_optimizer,
    read_checkpoint,
)
from lat_tuner.search.generations import (
    GenerationSummary,
    Objective,
    OnGeneration,
    ResumePoint,
    run_generations,
    search_identity,
    with_diverged_as_worst,
)
from lat_tuner.search.outcome import SearchOutcome
from lat_tuner.search.settings import CMAESSettings, spread_converged
from lat_tuner.search.state import SolverState


def _resumable(
    checkpoint: Path, run: cmaes_state.CMAESRun, identity: dict[str, Any]
) -> CheckpointData:
    data = read_checkpoint(checkpoint)
    check_optimizer(data, CMAESSettings.optimizer, checkpoint)
    check_identity(data, identity, checkpoint)
    cmaes_state.restore(run, data.solver, str(checkpoint))
    if run.optimizer.generation != data.generation:
        raise CheckpointError(
            f"checkpoint {checkpoint}: the optimizer is at generation "
            f"{run.optimizer.generation}, the checkpoint at {data.generation}"
        )
    return data


def check_resume_cmaes(
    checkpoint: Path,
    bounds: Sequence[tuple[float, float]],
    x0: NDArray[np.float64],
    settings: CMAESSettings,
    identity: dict[str, Any] | None = None,
) -> None:
    """Raise :class:`CheckpointError` unless ``checkpoint`` resumes this search
    (everything ``run_cmaes(..., resume=True)`` checks, evaluating nothing)."""
    run = cmaes_state.make_run(bounds, x0, settings)
    _resumable(checkpoint, run, search_identity(bounds, x0, settings, identity))


def _stop_reason(run: cmaes_state.CMAESRun, settings: CMAESSettings) -> str | None:
    """Why the search ends after the generation just told (None: it goes on)."""
    if run.optimizer.should_stop():  # also caches C's eigendecomposition for the next ask
        return "converged (cmaes's own stopping criterion, should_stop)"
    if spread_converged(run.costs, settings)[0]:
        return "converged (generation costs within tol)"
    return None


def _generation(run: cmaes_state.CMAESRun, objective: Objective) -> None:
    """Ask a population, evaluate it at once, tell the costs, keep the best."""
    optimizer = run.optimizer
    asked = [optimizer.ask() for _ in range(optimizer.population_size)]
    population = np.array(asked)
    costs = np.asarray(objective(population.copy()), dtype=np.float64)
    if costs.shape != (len(asked),):
        raise ValueError(f"the objective returned {costs.shape} costs for {len(asked)} candidates")
    costs = with_diverged_as_worst(costs)
    optimizer.tell([(x, float(c)) for x, c in zip(asked, costs, strict=True)])
    run.population, run.costs = population, costs
    best = int(np.argmin(costs))
    if costs[best] < run.best_cost:
        run.best_variables, run.best_cost = population[best].copy(), float(costs[best])


def run_cmaes(
    objective: Objective,
    bounds: Sequence[tuple[float, float]],
    x0: NDArray[np.float64],
    settings: CMAESSettings,
    *,
    on_generation: OnGeneration | None = None,
    checkpoint: Path | None = None,
    resume: bool = False,
    identity: dict[str, Any] | None = None,
) -> SearchOutcome:
    """Minimise ``objective`` (a (P, n) population to (P,) costs) over ``bounds``.

    The distribution's mean starts at ``x0``. ``checkpoint``, ``resume``,
    ``identity`` and ``on_generation(record, best_variables)`` work as for
    :func:`lat_tuner.search.de.run_de`; a checkpoint of a DE search is refused.
    """
    if resume and checkpoint is None:
        raise CheckpointError("resuming needs a checkpoint file")
    identity = search_identity(bounds, x0, settings, identity)
    search = _CMAESSearch(objective, cmaes_state.make_run(bounds, x0, settings), settings)
    start = ResumePoint()
    if resume and checkpoint is not None:
        start = ResumePoint.of(_resumable(checkpoint, search.run, identity))
        search.evaluations = start.evaluations
    return run_generations(search, settings.maxiter, start, identity, checkpoint, on_generation)


class _CMAESSearch:
    """A ``cmaes.CMA`` run as a :class:`~lat_tuner.search.generations.GenerationSearch`."""

    optimizer = CMAESSettings.optimizer

    def __init__(
        self, objective: Objective, run: cmaes_state.CMAESRun, settings: CMAESSettings
    ) -> None:
        self.objective, self.run, self.settings, self.evaluations = objective, run, settings, 0

    def step(self) -> GenerationSummary:
        _generation(self.run, self.objective)
        self.evaluations += len(self.run.costs)
        return GenerationSummary.of(
            self.run.best_cost, self.run.costs, self.evaluations, self.settings
        )

    def stop_reason(self) -> str | None:
        return _stop_reason(self.run, self.settings)

    def capture(self) -> SolverState:
        return cmaes_state.capture(self.run)

    def best(self) -> tuple[NDArray[np.float64], float]:
        return self.run.best_variables.copy(), float(self.run.best_cost)
