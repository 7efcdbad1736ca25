"""The generation loop both searches share: make a generation, record it, checkpoint, report, stop.

DE (:mod:`lat_tuner.search.de`) and CMA-ES (:mod:`lat_tuner.search.cma_es`)
differ in how a generation is made and in what their state is (behind
:class:`GenerationSearch`); what happens around each generation is written
once here: the history record, the checkpoint written after it (so a run
killed at any point resumes from its last whole generation), the caller's
``on_generation`` (called after the checkpoint, so an exception it raises
leaves that generation resumable), and the stop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from lat_tuner.search.checkpoint import CheckpointData, Generation, write_checkpoint
from lat_tuner.search.feasibility import DIVERGED_COST
from lat_tuner.search.outcome import SearchOutcome
from lat_tuner.search.settings import CMAESSettings, DESettings, spread_converged
from lat_tuner.search.state import SolverState

OnGeneration = Callable[[Generation, NDArray[np.float64]], None]


def with_diverged_as_worst(costs: NDArray[np.float64]) -> NDArray[np.float64]:
    """The costs with every non-finite one (a diverged closed loop) as DIVERGED_COST."""
    return np.where(np.isfinite(costs), costs, DIVERGED_COST)


class GenerationSummary(NamedTuple):
    """What the history records of the generation just made."""

    best_cost: float  # the best cost found so far
    mean_cost: float  # of the generation's population (inf with a diverged member)
    evaluations: int  # candidate evaluations so far, all generations
    convergence: float  # tol / (std / |mean|) of the generation's costs

    @classmethod
    def of(
        cls,
        best_cost: float,
        costs: NDArray[np.float64],
        evaluations: int,
        settings: DESettings | CMAESSettings,
    ) -> GenerationSummary:
        """The summary of a generation whose population costs ``costs``."""
        # Diverged members cost the largest float: their mean overflows to inf.
        with np.errstate(over="ignore", invalid="ignore"):
            mean = float(np.mean(costs))
        return cls(best_cost, mean, evaluations, spread_converged(costs, settings)[1])


class GenerationSearch(Protocol):
    """One search, stepped a generation at a time (its state already resumed)."""

    optimizer: str  # its name in checkpoints, one of checkpoint.OPTIMIZERS

    def step(self) -> GenerationSummary:
        """Make one generation (evaluating its candidates) and summarise it."""
        ...

    def stop_reason(self) -> str | None:
        """Why the search has ended (converged), None while it goes on; called once
        after each generation (and once on resuming), as it may update state
        (cmaes's ``should_stop`` caches its eigendecomposition)."""
        ...

    def capture(self) -> SolverState:
        """The complete state, for the checkpoint."""
        ...

    def best(self) -> tuple[NDArray[np.float64], float]:
        """The best candidate so far and its cost."""
        ...


class ResumePoint(NamedTuple):
    """Where a search starts: nothing done, or what a checkpoint holds."""

    generation: int = 0
    evaluations: int = 0
    elapsed_s: float = 0.0
    history: tuple[Generation, ...] = ()

    @classmethod
    def of(cls, data: CheckpointData) -> ResumePoint:
        return cls(data.generation, data.evaluations, data.elapsed_s, tuple(data.history))


def run_generations(
    search: GenerationSearch,
    maxiter: int,
    start: ResumePoint,
    identity: dict[str, Any],
    checkpoint: Path | None,
    on_generation: OnGeneration | None,
) -> SearchOutcome:
    """Generations until ``maxiter`` or the search's stop reason; a checkpoint after each
    (with ``checkpoint``), then ``on_generation(record, best_variables)``."""
    history = list(start.history)
    generation = start.generation
    evaluations = start.evaluations
    clock = time.perf_counter() - start.elapsed_s
    # A resumed search may have stopped at its last generation already.
    reason = search.stop_reason() if history else None
    while generation < maxiter and reason is None:
        summary = search.step()
        generation += 1
        evaluations = summary.evaluations
        reason = search.stop_reason()
        record = Generation(
            generation,
            summary.best_cost,
            summary.mean_cost,
            evaluations,
            summary.convergence,
            time.perf_counter() - clock,
        )
        history.append(record)
        if checkpoint is not None:
            write_checkpoint(
                checkpoint,
                CheckpointData(
                    search.capture(),
                    generation,
                    evaluations,
                    record.elapsed_s,
                    history,
                    identity,
                    search.optimizer,
                ),
            )
        if on_generation is not None:
            on_generation(record, search.best()[0])
    variables, cost = search.best()
    return SearchOutcome(
        variables,
        cost,
        generation,
        evaluations,
        reason is not None,
        reason or f"maximum number of generations ({maxiter}) reached",
        history,
        time.perf_counter() - clock,
    )


Objective = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""A population (rows of search variables) -> its costs: what every search minimises."""


def search_identity(
    bounds: Sequence[tuple[float, float]],
    x0: NDArray[np.float64],
    settings: DESettings | CMAESSettings,
    identity: dict[str, Any] | None,
) -> dict[str, Any]:
    """What a checkpoint must match to be resumed: settings (seed included), box,
    start and the caller's ``identity`` (data fingerprint, DCFP, backend...)."""
    return {
        **asdict(settings),
        "bounds": [list(map(float, b)) for b in bounds],
        "x0": [float(v) for v in x0],
        **(identity or {}),
    }
