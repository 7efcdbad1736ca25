"""Speed-scheduled CFP tuning (beyond the paper), guarded by cross-validation.

The paper tunes one CFP for all speeds. With ``tune --speed-bands 40,60,80,100``
the four state weights get one value per breakpoint (km/h, converted to m/s), the
planner interpolating log-linearly in each horizon step's planned speed
(:class:`lat_planner.weights.SpeedScheduledCFP`): 4 K + 1 search variables
(log10 of each weight at each breakpoint, beta; w_kappa_ddot = 1 as in
:mod:`lat_tuner.search.problem`, in the same box). The search starts from the tuned
single CFP at every breakpoint (a member of the first population), so on the data it
is tuned on it is never worse than the single CFP; its population is as large as the
single search's (``popsize x 5`` members), so both spend the same per generation.

More parameters fit the training data better whether or not they generalise, so
the schedule is kept only if it wins on data it did not see: 5-fold cross-validation
over whole sections (folds balanced by duration, seeded), each fold tuning the single
and the scheduled CFP on the other four and judging both on it; the schedule is kept
if its held-out J summed over the folds is lower. Reports also split the test J by
speed band (the rows' simulated speed between breakpoints).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import NamedTuple

import numpy as np
from lat_planner.weights import (
    CostFunctionParameters,
    DesiredCostFunctionParameters,
    PlannerWeights,
    SpeedScheduledCFP,
)
from lat_sim.closed_loop.cost import stage_costs
from lat_sim.closed_loop.fast_evaluator import FastEvaluator
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import simulate_section
from numpy.typing import ArrayLike, NDArray

from lat_tuner.backends.base import InProcessBackend
from lat_tuner.errors import TunerError
from lat_tuner.search import (
    DESettings,
    SearchOutcome,
    SearchSettings,
)
from lat_tuner.search.optimizers import optimizer_of
from lat_tuner.search.problem import DECAY_BOUNDS, LOG10_WEIGHT_BOUNDS
from lat_tuner.tune import tune

KMH_PER_MPS = 3.6
FOLDS = 5


def breakpoints_from_kmh(values_kmh: Sequence[float]) -> tuple[float, ...]:
    """Speed bands in km/h (increasing, >= 2) to the planner's breakpoints in m/s."""
    values = [float(v) for v in values_kmh]
    if len(values) < 2:
        raise TunerError(f"--speed-bands needs at least 2 speeds, got {len(values)}")
    for i, v in enumerate(values):
        if not (math.isfinite(v) and v >= 0.0):
            raise TunerError(f"--speed-bands: speed {i} is {v!r} km/h, not a speed")
        if i and not v > values[i - 1]:
            raise TunerError(f"--speed-bands must increase: {values[i - 1]:g}, then {v:g} km/h")
    return tuple(v / KMH_PER_MPS for v in values)


def schedule_bounds(breakpoints: int) -> tuple[tuple[float, float], ...]:
    """The box: log10 of 4 weights at each of K breakpoints, then beta."""
    return (LOG10_WEIGHT_BOUNDS,) * (4 * breakpoints) + (DECAY_BOUNDS,)


def schedule_rows(variables: ArrayLike, breakpoints: int) -> NDArray[np.float64]:
    """(P, 4 K + 1) variables to (P, 4 K + 2) rows of the fast evaluator (w_kappa_ddot = 1)."""
    x = np.atleast_2d(np.asarray(variables, dtype=np.float64))
    k4 = 4 * breakpoints
    rows = np.empty((x.shape[0], k4 + 2))
    rows[:, :k4] = 10.0 ** x[:, :k4]
    rows[:, k4] = 1.0
    rows[:, k4 + 1] = x[:, k4]
    return rows


def schedule_from_variables(
    variables: ArrayLike, breakpoints: Sequence[float]
) -> SpeedScheduledCFP:
    k = len(breakpoints)
    row = schedule_rows(variables, k)[0]
    w_d, w_theta, w_kappa, w_kappa_dot = (
        tuple(map(float, row[i * k : (i + 1) * k])) for i in range(4)
    )
    return SpeedScheduledCFP(
        tuple(breakpoints),
        w_d,
        w_theta,
        w_kappa,
        w_kappa_dot,
        w_curvature_accel=1.0,
        decay=float(row[4 * k + 1]),
    )


def schedule_variables(cfp: CostFunctionParameters, breakpoints: int) -> NDArray[np.float64]:
    """The variables of the schedule that is ``cfp`` (w_kappa_ddot = 1) at every breakpoint."""
    logs = np.log10(np.array(cfp.as_tuple()[:4]) / cfp.w_curvature_accel)
    logs = np.clip(logs, *LOG10_WEIGHT_BOUNDS)
    return np.append(np.repeat(logs, breakpoints), np.clip(cfp.decay, *DECAY_BOUNDS))


class ScheduleResult(NamedTuple):
    schedule: SpeedScheduledCFP
    outcome: SearchOutcome
    wall_time_s: float


def tune_schedule(
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    breakpoints: Sequence[float],
    settings: SearchSettings,
    start: CostFunctionParameters,
) -> ScheduleResult:
    """The speed schedule on ``train`` closest to ``dcfp`` (eq. 10), searched by the
    optimizer of ``settings`` (DE or CMA-ES) from ``start`` (the tuned single CFP) at
    every breakpoint."""
    if not train:
        raise TunerError("no training sections to tune on")
    begin = time.perf_counter()
    k = len(breakpoints)
    evaluator = FastEvaluator.from_sections(train)
    dims = 4 * k + 1
    scheduled_settings = settings
    if isinstance(settings, DESettings):
        # DE's population is popsize x the variables: keep the single search's
        # (popsize x 5 members), so both spend alike per generation. CMA-ES's is
        # 5 x popsize whatever the dimension.
        scheduled_settings = replace(settings, popsize=max(1, round(settings.popsize * 5 / dims)))

    def objective(population: NDArray[np.float64]) -> NDArray[np.float64]:
        costs = evaluator.evaluate_population(
            schedule_rows(population, k), dcfp, speed_breakpoints=breakpoints
        )
        return np.asarray(costs).sum(axis=1)

    outcome = optimizer_of(scheduled_settings).run(
        objective, schedule_bounds(k), schedule_variables(start, k), scheduled_settings
    )
    schedule = schedule_from_variables(outcome.variables, breakpoints)
    return ScheduleResult(schedule, outcome, time.perf_counter() - begin)


def tune_single(
    train: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    settings: SearchSettings,
) -> CostFunctionParameters:
    """The paper's single CFP on ``train`` (:func:`lat_tuner.tune.tune`, in process)."""
    backend = InProcessBackend(train, dcfp)
    try:
        return tune(train, dcfp, settings, backend).tuned_cfp
    finally:
        backend.close()


def section_folds(sections: Sequence[PreparedSection], folds: int, seed: int) -> list[list[int]]:
    """Indices of whole sections in ``folds`` groups of about equal duration (seeded):
    in a seeded order, longest first, each section joins the shortest group so far."""
    if len(sections) < folds:
        raise TunerError(
            f"{folds}-fold cross-validation needs at least {folds} sections, got {len(sections)}"
        )
    rng = np.random.default_rng(seed)
    durations = np.array([(s.steps - 1) * s.ts for s in sections])
    order = rng.permutation(len(sections))
    order = order[np.argsort(-durations[order], kind="stable")]
    groups: list[list[int]] = [[] for _ in range(folds)]
    totals = np.zeros(folds)
    for i in order:
        g = int(np.argmin(totals))
        groups[g].append(int(i))
        totals[g] += durations[i]
    return [sorted(g) for g in groups]


# Held-out costs closer than this (relative) are the same planner's: the schedule
# started from the single CFP and did not move, and the two kernels round differently.
SAME_COST_RTOL = 1e-9


def _lower(a: float, b: float) -> bool:
    """Whether ``a`` is lower than ``b`` by more than rounding."""
    return a < b * (1.0 - SAME_COST_RTOL)


class FoldOutcome(NamedTuple):
    held_out: list[str]  # section names
    single_cost: float  # held-out J of the single CFP tuned on the other folds
    scheduled_cost: float

    @property
    def scheduled_wins(self) -> bool:
        return _lower(self.scheduled_cost, self.single_cost)


class CrossValidation(NamedTuple):
    folds: list[FoldOutcome]

    @property
    def single_cost(self) -> float:
        return float(sum(f.single_cost for f in self.folds))

    @property
    def scheduled_cost(self) -> float:
        return float(sum(f.scheduled_cost for f in self.folds))

    @property
    def keep_schedule(self) -> bool:
        """Whether the schedule beats the single CFP on the held-out folds as a whole."""
        return _lower(self.scheduled_cost, self.single_cost)

    @property
    def wins(self) -> int:
        return sum(f.scheduled_wins for f in self.folds)


def cross_validate(
    sections: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    breakpoints: Sequence[float],
    settings: SearchSettings,
    folds: int = FOLDS,
    progress: Callable[[str], None] | None = None,
) -> CrossValidation:
    """Single against scheduled CFP, each tuned on all folds but one and judged on it."""
    outcomes = []
    for f, held in enumerate(section_folds(sections, folds, settings.seed)):
        train = [s for i, s in enumerate(sections) if i not in held]
        test = [sections[i] for i in held]
        single = tune_single(train, dcfp, settings)
        scheduled = tune_schedule(train, dcfp, breakpoints, settings, single).schedule
        judge = FastEvaluator.from_sections(test)
        outcome = FoldOutcome(
            [s.name for s in test],
            judge.evaluate(single, dcfp).total_cost,
            judge.evaluate(scheduled, dcfp).total_cost,
        )
        outcomes.append(outcome)
        if progress is not None:
            progress(
                f"fold {f + 1}/{folds}: held-out J single {outcome.single_cost:.6g}, "
                f"scheduled {outcome.scheduled_cost:.6g}"
            )
    return CrossValidation(outcomes)


def band_edges_kmh(breakpoints: Sequence[float]) -> list[tuple[float, float]]:
    """The speed bands the breakpoints make, km/h: below the first, between each two,
    above the last."""
    kmh = [b * KMH_PER_MPS for b in breakpoints]
    return list(zip([0.0, *kmh], [*kmh, math.inf], strict=True))


def cost_by_speed_band(
    sections: Sequence[PreparedSection],
    cfp: PlannerWeights,
    dcfp: DesiredCostFunctionParameters,
    breakpoints: Sequence[float],
) -> list[dict[str, float]]:
    """J (eq. 11) split by the speed of each row (``v_sim``) into the bands of
    :func:`band_edges_kmh`: per band its rows, seconds and J (the reference closed loop)."""
    edges = band_edges_kmh(breakpoints)
    costs = np.zeros(len(edges))
    rows = np.zeros(len(edges), dtype=np.int64)
    seconds = np.zeros(len(edges))
    for section in sections:
        result = simulate_section(section, cfp)
        terms = stage_costs(result.states, result.desired, result.inputs, dcfp)
        band = np.searchsorted(np.asarray(breakpoints), section.v_sim, side="right")
        np.add.at(costs, band, terms)
        np.add.at(rows, band, 1)
        np.add.at(seconds, band[:-1], section.ts)  # each step (not the last row) is Ts
    return [
        {"low_kmh": low, "high_kmh": high, "rows": int(n), "seconds": float(t), "cost": float(c)}
        for (low, high), n, t, c in zip(edges, rows, seconds, costs, strict=True)
    ]
