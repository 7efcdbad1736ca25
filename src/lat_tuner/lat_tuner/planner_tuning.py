"""``tune --planner``: the search over a planner node's own parameters (design section 11).

Each candidate is a full lock-step replay of the training sections through the node
(:class:`lat_sim.ros.planner_session.PlannerSession`), so the search is one made for
expensive evaluations: optuna's TPE, seeded, its trials in a journal file on disk (a
``kill -9`` loses at most the candidates in flight; ``--resume`` continues). The node's
defaults are evaluated first as the baseline (a trial of its own, not counted in the
budget). Trials are asked and told a batch at a time (one per worker, each worker a node
and its replay in a namespace of their own), in trial order, so that the same seed and
the same number of workers give the same trials in the same order.

A candidate that fails (no output, a command that is not finite, parameters the node
refused, a node that crashed twice) is a failed trial with its reason; three crashed
candidates in a row stop the run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import optuna
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluation import Evaluation
from lat_sim.closed_loop.ride_limits import LIMIT_NAMES, RideLimit, total_violation
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.planners.failures import CandidateFailedError, NodeCrashedError
from lat_sim.planners.spec import PlannerSpec, Scale, SearchParameter, search_space
from optuna.distributions import BaseDistribution, FloatDistribution, IntDistribution
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock
from optuna.trial import TrialState

from lat_tuner.errors import TunerError

JOURNAL = "trials.journal"
STUDY = "lat_tuning"
MAX_CRASHES_IN_A_ROW = 3
BASELINE = "baseline"


class CandidateEvaluator(Protocol):
    """A worker (:class:`lat_sim.ros.planner_session.PlannerSession`): a planner node of
    ``spec`` and its replay."""

    spec: PlannerSpec

    def declared_parameters(self) -> Mapping[str, Any]: ...

    def evaluate(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        values: Mapping[str, Any] | None = None,
    ) -> Evaluation: ...

    def evaluate_with_figures(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        values: Mapping[str, Any] | None = None,
    ) -> tuple[Evaluation, dict[str, float]]: ...

    def state_warning(
        self, sections: Sequence[PreparedSection], dcfp: DesiredCostFunctionParameters
    ) -> str | None: ...


@dataclass
class Trial:
    """One evaluated candidate: its number, values, train J (None: failed) and why."""

    number: int
    values: dict[str, float | int]
    cost: float | None
    error: str = ""
    baseline: bool = False
    section_costs: list[float] = field(default_factory=list)
    figures: dict[str, float] = field(default_factory=dict)  # with --limit
    violation: float | None = None  # total relative violation of the limits (0: held)


@dataclass
class PlannerSearch:
    """What a search found: the space, every trial in order, and the best."""

    space: list[SearchParameter]
    trials: list[Trial]
    defaults: dict[str, float | int]
    wall_time_s: float
    stateful_warning: str | None = None
    limits: tuple[RideLimit, ...] = ()

    @property
    def baseline(self) -> Trial:
        return next(t for t in self.trials if t.baseline)

    @property
    def best(self) -> Trial:
        """The lowest J; with limits, among the candidates that hold them, else the one
        that violates them least (Deb's rules, as tune's search ranks)."""
        done = [t for t in self.trials if t.cost is not None]
        if not done:
            raise TunerError("every candidate failed: " + self.trials[-1].error)
        return min(done, key=lambda t: (t.violation or 0.0, t.cost, t.number))

    @property
    def limits_held(self) -> bool:
        return not self.limits or self.best.violation == 0.0


def distributions(space: Sequence[SearchParameter]) -> dict[str, BaseDistribution]:
    """optuna's distributions of the search space (integers on integers)."""
    out: dict[str, BaseDistribution] = {}
    for p in space:
        log = p.scale is Scale.LOG
        if p.integer:
            out[p.name] = IntDistribution(math.ceil(p.low), math.floor(p.high), log=log)
        else:
            out[p.name] = FloatDistribution(p.low, p.high, log=log)
    return out


def _typed(space: Sequence[SearchParameter], params: Mapping[str, Any]) -> dict[str, float | int]:
    return {p.name: p.typed(params[p.name]) for p in space}


def _defaults(space: Sequence[SearchParameter]) -> dict[str, float | int]:
    return {p.name: p.typed(float(p.default)) for p in space}


def _constraints(trial: optuna.trial.FrozenTrial) -> Sequence[float]:
    """optuna's constraints of a trial (<= 0: held): figure / limit - 1 per limit."""
    return list(trial.user_attrs.get("constraints", []))


def open_study(folder: Path, seed: int, resume: bool, constrained: bool = False) -> optuna.Study:
    """The study in ``folder``'s journal: new (the journal must not exist) or resumed;
    trials left running by a killed run are marked failed ("in flight when stopped")."""
    journal = folder / JOURNAL
    if journal.exists() and not resume:
        raise TunerError(
            f"{folder} holds the trials of an earlier tuning ({journal}): continue it with "
            "--resume, or choose another --out"
        )
    if resume and not journal.exists():
        raise TunerError(f"--resume: {journal} is not there (no tuning to continue)")
    folder.mkdir(parents=True, exist_ok=True)
    backend = JournalFileBackend(str(journal), lock_obj=JournalFileOpenLock(str(journal)))
    storage = JournalStorage(backend)
    sampler = optuna.samplers.TPESampler(
        seed=seed,
        n_startup_trials=10,
        multivariate=True,
        constraints_func=_constraints if constrained else None,
    )
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=STUDY, storage=storage, sampler=sampler, direction="minimize",
        load_if_exists=resume,
    )  # fmt: skip
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_user_attr(trial._trial_id, "error", "in flight when the run stopped")
        storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
    return study


def _trial_record(frozen: optuna.trial.FrozenTrial, space: Sequence[SearchParameter]) -> Trial:
    cost = frozen.value if frozen.state is TrialState.COMPLETE else None
    return Trial(
        number=frozen.number,
        values=_typed(space, frozen.params),
        cost=cost,
        error=str(frozen.user_attrs.get("error", "")),
        baseline=bool(frozen.user_attrs.get(BASELINE, False)),
        section_costs=list(frozen.user_attrs.get("section_costs", [])),
        figures=dict(frozen.user_attrs.get("figures", {})),
        violation=frozen.user_attrs.get("violation"),
    )


class CandidateRunner:
    """Evaluates candidates on the workers' sessions (one thread per worker)."""

    def __init__(
        self,
        sessions: Sequence[CandidateEvaluator],
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        figures: bool = False,
    ) -> None:
        """``figures``: each candidate's driving-dynamics figures too (``--limit``)."""
        self.sessions = list(sessions)
        self.sections = list(sections)
        self.dcfp = dcfp
        self.figures = figures
        self._pool = ThreadPoolExecutor(max_workers=len(self.sessions))

    def evaluate(
        self, session: CandidateEvaluator, values: Mapping[str, Any]
    ) -> tuple[Evaluation, dict[str, float]]:
        if self.figures:
            return session.evaluate_with_figures(self.sections, self.dcfp, values)
        return session.evaluate(self.sections, self.dcfp, values), {}

    def batch(
        self, candidates: Sequence[Mapping[str, Any]]
    ) -> list[tuple[Evaluation, dict[str, float]] | CandidateFailedError]:
        """Each candidate on its own worker, in parallel; an evaluation or the failure."""

        def one(session: CandidateEvaluator, values: Mapping[str, Any]) -> Any:
            try:
                return self.evaluate(session, values)
            except CandidateFailedError as err:
                return err

        futures = [
            self._pool.submit(one, session, values)
            for session, values in zip(self.sessions, candidates, strict=False)
        ]
        return [f.result() for f in futures]

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def run_search(
    spec: PlannerSpec,
    sessions: Sequence[CandidateEvaluator],
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    budget: int,
    seed: int,
    folder: Path,
    resume: bool = False,
    on_trial: Callable[[Trial, int, int], None] | None = None,
    limits: Sequence[RideLimit] = (),
) -> PlannerSearch:
    """The search (module docstring); ``on_trial(trial, done, total)`` after each."""
    started = time.perf_counter()
    space = search_space(spec, sessions[0].declared_parameters())  # SpecError: phase two
    defaults = _defaults(space)
    warning = sessions[0].state_warning(train, dcfp)
    limits = tuple(limits)
    study = open_study(folder, seed, resume, constrained=bool(limits))
    dists = distributions(space)
    runner = CandidateRunner(sessions, train, dcfp, figures=bool(limits))
    total = budget + 1
    crashes_in_a_row = 0
    try:
        if not study.trials:
            inside = all(p.low <= defaults[p.name] <= p.high for p in space)
            if not inside:
                raise TunerError(
                    "the node's defaults are outside the spec's ranges: "
                    + ", ".join(f"{k}={v}" for k, v in defaults.items())
                )
            study.enqueue_trial(defaults, user_attrs={BASELINE: True})
        while len(study.trials) < total:
            done = len(study.trials)
            batch = [study.ask(dists) for _ in range(min(len(sessions), total - done))]
            candidates = [_typed(space, t.params) for t in batch]
            outcomes = runner.batch(candidates)
            for trial, outcome in zip(batch, outcomes, strict=True):
                if isinstance(outcome, CandidateFailedError):
                    crashes_in_a_row = (
                        crashes_in_a_row + 1 if isinstance(outcome, NodeCrashedError) else 0
                    )
                    trial.set_user_attr("error", str(outcome))
                    study.tell(trial, state=TrialState.FAIL)
                else:
                    crashes_in_a_row = 0
                    evaluation, figures = outcome
                    trial.set_user_attr("section_costs", [c.cost for c in evaluation.sections])
                    if limits:
                        _record_limits(trial, figures, limits)
                    study.tell(trial, evaluation.total_cost)
                record = _trial_record(study.trials[trial.number], space)
                if on_trial is not None:
                    on_trial(record, len(study.trials), total)
                if crashes_in_a_row >= MAX_CRASHES_IN_A_ROW:
                    raise TunerError(
                        f"node {spec.node} crashed on {crashes_in_a_row} candidates in a row "
                        f"(last: {outcome}); the trials so far are in {folder / JOURNAL}: "
                        "--resume continues"
                    )
    finally:
        runner.close()
    trials = [_trial_record(t, space) for t in study.trials]
    wall = time.perf_counter() - started
    return PlannerSearch(space, trials, defaults, wall, warning, limits)


def _record_limits(
    trial: optuna.trial.Trial, figures: Mapping[str, float], limits: Sequence[RideLimit]
) -> None:
    """A trial's figures, its total violation and optuna's constraints (<= 0: held)."""
    row = np.array([[figures[name] for name in LIMIT_NAMES]])
    trial.set_user_attr("figures", dict(figures))
    trial.set_user_attr("violation", float(total_violation(row, limits)[0]))
    constraints = [figures[limit.name] / limit.value - 1.0 for limit in limits]
    trial.set_user_attr("constraints", [c if math.isfinite(c) else 1e300 for c in constraints])
