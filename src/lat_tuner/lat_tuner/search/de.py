"""Differential evolution stepped a generation at a time, with exact resume.

scipy's ``differential_evolution`` is a loop over its solver object; this
module runs that same solver (built by :mod:`lat_tuner.search.scipy_de_state`:
vectorized, deferred updating, no polish) generation by generation, and after
each one writes the solver's complete state, the random generator's state and
the history to a checkpoint. A run resumed from a checkpoint continues where
the saved one stopped: every later generation's population and costs are bit
for bit those of the uninterrupted run (tested for every strategy).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import lat_tuner.search.scipy_de_state as scipy_de_state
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
from lat_tuner.search.settings import DESettings, spread_converged
from lat_tuner.search.state import SolverState

__all__ = ["DEOutcome", "Objective", "OnGeneration", "check_resume", "run_de", "search_identity"]


DEOutcome = SearchOutcome  # its name before CMA-ES came beside DE


def _resumable(
    checkpoint: Path, solver: scipy_de_state.Solver, identity: dict[str, Any]
) -> CheckpointData:
    data = read_checkpoint(checkpoint)
    check_optimizer(data, DESettings.optimizer, checkpoint)
    check_identity(data, identity, checkpoint)
    scipy_de_state.restore(solver, data.solver, str(checkpoint))
    return data


def _never_called(x: NDArray[np.float64]) -> NDArray[np.float64]:
    raise RuntimeError("check_resume evaluates nothing")  # pragma: no cover


def check_resume(
    checkpoint: Path,
    bounds: Sequence[tuple[float, float]],
    x0: NDArray[np.float64],
    settings: DESettings,
    identity: dict[str, Any] | None = None,
) -> None:
    """Raise :class:`CheckpointError` unless ``checkpoint`` resumes this search.

    Everything ``run_de(..., resume=True)`` checks, without evaluating anything:
    for callers that want the answer before they start an expensive backend.
    """
    rng = np.random.default_rng(settings.seed)
    solver = scipy_de_state.make_solver(_never_called, bounds, x0, settings, rng)
    _resumable(checkpoint, solver, search_identity(bounds, x0, settings, identity))


def run_de(
    objective: Objective,
    bounds: Sequence[tuple[float, float]],
    x0: NDArray[np.float64],
    settings: DESettings,
    *,
    on_generation: OnGeneration | None = None,
    checkpoint: Path | None = None,
    resume: bool = False,
    identity: dict[str, Any] | None = None,
) -> DEOutcome:
    """Minimise ``objective`` (a (P, n) population to (P,) costs) over ``bounds``.

    ``x0`` is a member of the initial population. With ``checkpoint`` (a file
    path) the state is written there after every generation; ``resume``
    continues from it, after checking that it belongs to this search
    (settings, bounds, x0 and ``identity``, e.g. the data fingerprint) and is
    intact. ``on_generation(record, best_variables)`` is called after the
    generation's checkpoint was written, so an exception it raises (a
    KeyboardInterrupt, a stop) leaves that generation resumable.
    """
    if resume and checkpoint is None:
        raise CheckpointError("resuming needs a checkpoint file")
    identity = search_identity(bounds, x0, settings, identity)
    search = _DESearch(objective, bounds, x0, settings)
    start = ResumePoint()
    if resume and checkpoint is not None:
        start = ResumePoint.of(_resumable(checkpoint, search.solver, identity))
        search.evaluations = start.evaluations
    with search.solver:
        return run_generations(search, settings.maxiter, start, identity, checkpoint, on_generation)


class _DESearch:
    """scipy's solver as a :class:`~lat_tuner.search.generations.GenerationSearch`."""

    optimizer = "de"

    def __init__(
        self,
        objective: Objective,
        bounds: Sequence[tuple[float, float]],
        x0: NDArray[np.float64],
        settings: DESettings,
    ) -> None:
        self.objective, self.settings, self.evaluations = objective, settings, 0
        rng = np.random.default_rng(settings.seed)
        self.solver = scipy_de_state.make_solver(self._vectorized, bounds, x0, settings, rng)

    def _vectorized(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        population = np.atleast_2d(x.T)
        self.evaluations += population.shape[0]
        return with_diverged_as_worst(np.asarray(self.objective(population), dtype=np.float64))

    def step(self) -> GenerationSummary:
        next(self.solver)
        energies = self.solver.population_energies
        return GenerationSummary.of(float(energies[0]), energies, self.evaluations, self.settings)

    def stop_reason(self) -> str | None:
        converged = spread_converged(self.solver.population_energies, self.settings)[0]
        return "converged (population costs within tol)" if converged else None

    def capture(self) -> SolverState:
        return scipy_de_state.capture(self.solver)

    def best(self) -> tuple[NDArray[np.float64], float]:
        return (
            np.asarray(self.solver.x, dtype=np.float64),
            float(self.solver.population_energies[0]),
        )
