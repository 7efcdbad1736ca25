"""Tuning a planner CFP to a DCFP on training sections (paper eq. 10-11).

``tune(train, dcfp, settings, backend)`` searches (log10 w_d, log10 w_theta,
log10 w_kappa, log10 w_kappa_dot, beta) with w_kappa_ddot = 1, started at the
DCFP (:mod:`lat_tuner.search.problem`), by differential evolution or CMA-ES
(:mod:`lat_tuner.search.optimizers`: the type of ``settings`` chooses). The caller
builds the backend (:func:`lat_tuner.backends.base.make_backend`) and closes it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, NamedTuple

from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.section import PreparedSection

from lat_tuner.backends.base import Backend, backend_name
from lat_tuner.data import fingerprint
from lat_tuner.errors import TunerError
from lat_tuner.search import SearchOutcome, SearchSettings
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


def _identity(
    train: Sequence[PreparedSection], dcfp: DesiredCostFunctionParameters, backend: str
) -> dict[str, Any]:
    return {"dcfp": asdict(dcfp), "train_fingerprint": fingerprint(train), "backend": backend}


def check_checkpoint(
    path: Path,
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    settings: SearchSettings,
    backend: str,
) -> None:
    """Raise :class:`~lat_tuner.errors.CheckpointError` unless ``path`` resumes the
    tuning ``tune(train, dcfp, settings, <backend named backend>)``: before a
    caller starts an expensive backend."""
    identity = _identity(train, dcfp, backend)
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
) -> TuneResult:
    """Tune the CFP on ``train`` so that the closed loop comes closest to ``dcfp``.

    ``backend`` evaluates a population of CFPs on ``train`` (built by the
    caller for these sections and this DCFP; not closed here).
    ``on_generation(record, best_variables)`` reports progress after each
    generation; ``checkpoint`` is the file the state is written to after each
    generation, and ``resume`` continues from it (refused, before any
    evaluation, if it is of another tuning or damaged).
    """
    if not train:
        raise TunerError("no training sections to tune on")
    search = optimizer_of(settings).run  # TunerError for settings of no search
    start = time.perf_counter()
    x0 = initial_variables(dcfp)
    name = backend_name(backend)
    identity = _identity(train, dcfp, name)
    outcome = search(
        lambda population: backend.costs(cfp_rows(population)),
        BOUNDS,
        x0,
        settings,
        on_generation=on_generation,
        checkpoint=checkpoint,
        resume=resume,
        identity=identity,
    )
    return TuneResult(
        dcfp,
        cfp_from_variables(x0),
        cfp_from_variables(outcome.variables),
        outcome,
        settings,
        name,
        identity["train_fingerprint"],
        backend.steps_per_candidate,
        time.perf_counter() - start,
    )
