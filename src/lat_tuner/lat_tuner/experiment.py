"""The paper's protocol (section 5): DCFP sets tuned on train, judged on test.

The sets are the paper's A-J (Table 1) or ``generate_dcfps``: neutral weights
from the inverse variances of the closed-loop errors of reasonably chosen
planners (:mod:`lat_tuner.neutral`), times seeded factors in [0.25, 4], as the
paper made its sets. Besides the costs, each set's outcome holds the mean and
maximum absolute deviations of the states on the test data, of the DCFP and
of the tuned planner (the figures the paper gives for its tuned planner).
With several optimizers (``--optimizer de,cmaes``) every set is tuned by each,
and :func:`comparison_markdown` sets them side by side: the test J each
reaches and the candidate evaluations each needs to come within 0.5 % of the
better of the two (on the best train J of the per-generation history).

An experiment resumes: with a ``checkpoints`` folder each set's tuning writes its
own checkpoint there after every generation (``<set>_<optimizer>.npz``, what
``tune`` writes), and ``resume`` continues each from it, so a killed experiment
continues to exactly the uninterrupted run's costs (a finished set's checkpoint
gives its result again without a generation; only the times differ).

Repeats (``experiment --repeats K``, issue 21): the protocol over K draws of the
split, seeds ``seed .. seed + K - 1`` (:func:`split_draws`), summarised by
:func:`repeats_summary` (mean and sample standard deviation of the draws' mean
test changes, draws that improved, per set the mean and spread).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.ride_limits import RideLimit
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.split import PAPER_TEST_FRACTION, split_sections
from lat_sim.errors import SimError

from lat_tuner.backends.base import make_backend
from lat_tuner.data import TuningData
from lat_tuner.errors import TunerError
from lat_tuner.neutral import PAPER_MEAN_ABS_DEVIATIONS, Deviations, deviations, neutral_weights
from lat_tuner.paper_sets import PAPER_RELATIVE_CHANGES_PERCENT
from lat_tuner.search import Generation, SearchSettings
from lat_tuner.search.problem import scaled_like
from lat_tuner.tune import TuneResult, check_checkpoint, tune

FACTOR_RANGE = (0.25, 4.0)
WITHIN = 0.005  # "within 0.5 % of the better" (comparison_markdown)


class SetOutcome(NamedTuple):
    name: str
    dcfp: DesiredCostFunctionParameters
    result: TuneResult
    test_dcfp_planner: float
    test_tuned_planner: float
    wall_time_s: float
    test_deviations_dcfp_planner: Deviations
    test_deviations_tuned_planner: Deviations

    @property
    def relative_change(self) -> float:
        return (self.test_tuned_planner - self.test_dcfp_planner) / self.test_dcfp_planner

    @property
    def optimizer(self) -> str:
        return self.result.settings.optimizer


def generate_dcfps(
    sections: Sequence[PreparedSection], count: int, seed: int
) -> list[tuple[str, DesiredCostFunctionParameters]]:
    """``count`` DCFPs: neutral weights times seeded log-uniform factors in [0.25, 4]."""
    neutral = neutral_weights(sections)
    rng = np.random.default_rng(seed)
    low, high = np.log(FACTOR_RANGE[0]), np.log(FACTOR_RANGE[1])
    return [
        (
            f"G{i + 1}",
            DesiredCostFunctionParameters(*map(float, neutral * np.exp(rng.uniform(low, high, 5)))),
        )
        for i in range(count)
    ]


def split_draws(
    sections: Sequence[PreparedSection],
    source: str,
    seed: int,
    repeats: int,
    warnings: Sequence[dict[str, str]] = (),
) -> list[TuningData]:
    """``repeats`` train/test splits of the same sections by whole sections (the
    paper's test share), split seeds ``seed .. seed + repeats - 1``: the draws of
    ``experiment --repeats``."""
    if repeats < 1:
        raise TunerError(f"repeats must be >= 1, got {repeats}")
    draws = []
    for r in range(repeats):
        try:
            split = split_sections(sections, PAPER_TEST_FRACTION, seed + r)
        except SimError as err:
            raise TunerError(str(err)) from err
        draws.append(
            TuningData(
                split.train,
                split.test,
                source,
                f"made (seed {seed + r})",
                PAPER_TEST_FRACTION,
                tuple(warnings),
            )
        )
    return draws


def checkpoint_name(name: str, settings: SearchSettings) -> str:
    """The file of one set's tuning in an experiment's checkpoint folder."""
    return f"{name}_{settings.optimizer}.npz"


def run_experiment(
    data: TuningData,
    sets: Sequence[tuple[str, DesiredCostFunctionParameters]],
    settings: SearchSettings | Sequence[SearchSettings],
    *,
    backend: str = "inprocess",
    scheduler: str | None = None,
    workers: int | None = None,
    settle_s: float = 0.0,
    limits: Sequence[RideLimit] = (),
    checkpoints: Path | None = None,
    resume: bool = False,
    on_outcome: Callable[[SetOutcome], None] | None = None,
) -> list[SetOutcome]:
    """Tune each set on ``data.train`` with ``settings`` (the same seed for every
    set) on the named backend, and judge it on ``data.test`` with the fast
    evaluator. A sequence of settings (one per optimizer) tunes every set with
    each, in that order: the outcomes are set by set, optimizer by optimizer.
    ``settle_s`` and ``limits``: as ``tune --settle/--limit`` (the test J leaves the
    same rows out; each result says whether its tuned CFP holds the limits).

    ``checkpoints``: a folder where each set's tuning keeps its checkpoint
    (:func:`checkpoint_name`); ``resume`` continues every set whose checkpoint is
    there (a finished one gives its result again). ``on_outcome`` is called with
    each finished set's outcome."""
    searches = [settings] if isinstance(settings, SearchSettings) else list(settings)
    outcomes = []
    for (name, dcfp), search in ((s, search) for s in sets for search in searches):
        start = time.perf_counter()
        checkpoint = None if checkpoints is None else checkpoints / checkpoint_name(name, search)
        again = resume and checkpoint is not None and checkpoint.exists()
        if again and checkpoint is not None:  # refused before a backend is started
            check_checkpoint(
                checkpoint, data.train, dcfp, search, backend, settle_s=settle_s, limits=limits
            )
        evaluator = make_backend(
            backend,
            data.train,
            dcfp,
            scheduler=scheduler,
            workers=workers,
            settle_s=settle_s,
            figures=bool(limits),
        )
        try:
            result = tune(
                data.train,
                dcfp,
                search,
                evaluator,
                checkpoint=checkpoint,
                resume=again,
                settle_s=settle_s,
                limits=limits,
            )
        finally:
            evaluator.close()
        tuned = scaled_like(result.tuned_cfp, dcfp)
        baseline = dcfp.as_planner_parameters()
        before = evaluate(data.test, baseline, dcfp, "fast", settle_s).total_cost
        after = evaluate(data.test, tuned, dcfp, "fast", settle_s).total_cost
        wall = time.perf_counter() - start
        outcomes.append(
            SetOutcome(
                name,
                dcfp,
                result,
                before,
                after,
                wall,
                deviations(data.test, dcfp.as_planner_parameters()),
                deviations(data.test, tuned),
            )
        )
        if on_outcome is not None:
            on_outcome(outcomes[-1])
    return outcomes


def _sample_sd(values: Sequence[float]) -> float | None:
    """The sample standard deviation (ddof 1); None for fewer than 2 values."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


class SetSpread(NamedTuple):
    """One set's relative test change over the draws."""

    mean_test_change: float
    sd_test_change: float | None  # sample standard deviation; None with one draw
    improved_draws: int


class RepeatsSummary(NamedTuple):
    """The spread of the protocol's result over draws, for one optimizer. Changes are
    fractions (-0.1: a 10 % lower test J)."""

    optimizer: str
    draw_mean_test_changes: list[float]  # each draw's mean relative test change
    mean_test_change: float
    sd_test_change: float | None  # sample standard deviation (ddof 1); None: one draw
    improved_draws: int  # draws whose mean change is < 0
    sets: dict[str, SetSpread]

    @property
    def draws(self) -> int:
        return len(self.draw_mean_test_changes)

    def as_json(self) -> dict[str, object]:
        """``experiment.json`` ``summary``."""
        return {
            "optimizer": self.optimizer,
            "draws": self.draws,
            "draw_mean_test_changes": self.draw_mean_test_changes,
            "mean_test_change": self.mean_test_change,
            "sd_test_change": self.sd_test_change,
            "improved_draws": self.improved_draws,
            "sets": {name: spread._asdict() for name, spread in self.sets.items()},
        }


def repeats_summary(draws: Sequence[Sequence[SetOutcome]], optimizer: str) -> RepeatsSummary:
    """Each draw's mean relative test change over its sets (of ``optimizer``), their
    mean and sample standard deviation, the draws that improved, and per set the mean,
    sample standard deviation and improved draws of its change."""
    means: list[float] = []
    per_set: dict[str, list[float]] = {}
    for outcomes in draws:
        mine = [o for o in outcomes if o.optimizer == optimizer]
        means.append(float(np.mean([o.relative_change for o in mine])))
        for o in mine:
            per_set.setdefault(o.name, []).append(o.relative_change)
    return RepeatsSummary(
        optimizer,
        means,
        float(np.mean(means)),
        _sample_sd(means),
        sum(m < 0 for m in means),
        {
            name: SetSpread(
                float(np.mean(changes)), _sample_sd(changes), sum(c < 0 for c in changes)
            )
            for name, changes in per_set.items()
        },
    )


def _percent(value: float) -> str:
    return f"{100 * value:+.2f} %"


def _points(value: float | None) -> str:
    return "n/a (one draw)" if value is None else f"{100 * value:.2f} points"


def repeats_markdown(summary: RepeatsSummary, draw_labels: Sequence[str]) -> str:
    """The tables of a :class:`RepeatsSummary`: one row per draw (``draw_labels`` say
    which seeds made it), one per set."""
    lines = [
        f"Over {summary.draws} draws of the split ({summary.optimizer}):",
        "",
        "| draw | seeds | mean test change |",
        "|---|---|---|",
    ]
    lines += [
        f"| {i + 1} | {label} | {_percent(m)} |"
        for i, (label, m) in enumerate(
            zip(draw_labels, summary.draw_mean_test_changes, strict=True)
        )
    ]
    lines += [
        "",
        f"Mean test change {_percent(summary.mean_test_change)}, standard deviation "
        f"{_points(summary.sd_test_change)}; {summary.improved_draws} of {summary.draws} "
        "draws improved. The paper: -4.13 % (7 of 10 sets), one draw.",
        "",
        "| set | mean test change | standard deviation | draws improved |",
        "|---|---|---|---|",
    ]
    for name, row in summary.sets.items():
        lines.append(
            f"| {name} | {_percent(row.mean_test_change)} | {_points(row.sd_test_change)} | "
            f"{row.improved_draws} of {summary.draws} |"
        )
    return "\n".join(lines)


def table_markdown(outcomes: Sequence[SetOutcome]) -> str:
    """Tables 2 and 3 of the paper side by side, with the paper's change where known."""
    head = (
        "| set | optimizer | w_d | w_theta | w_kappa | w_kappa_dot | w_kappa_ddot | beta | "
        "test J, DCFP planner | test J, tuned planner | change | paper's change | "
        "evaluations | time |"
    )
    lines = [head, "|" + "---|" * 14]
    for o in outcomes:
        tuned = scaled_like(o.result.tuned_cfp, o.dcfp)
        paper = PAPER_RELATIVE_CHANGES_PERCENT.get(o.name)
        paper_text = f"{paper:+.2f} %" if paper is not None else ""
        lines.append(
            f"| {o.name} | {o.optimizer} | "
            + " | ".join(f"{w:.3g}" for w in tuned.as_tuple()[:5])
            + f" | {tuned.decay:.3f} | {o.test_dcfp_planner:.2f} | {o.test_tuned_planner:.2f} | "
            f"{100 * o.relative_change:+.2f} % | {paper_text} | "
            f"{o.result.outcome.evaluations} | {o.wall_time_s:.1f} s |"
        )
    lines.append("")
    for optimizer in dict.fromkeys(o.optimizer for o in outcomes):
        changes = [o.relative_change for o in outcomes if o.optimizer == optimizer]
        improved = sum(c < 0 for c in changes)
        lines.append(
            f"Mean relative change on test, {optimizer}: {100 * np.mean(changes):+.2f} % "
            f"({improved} of {len(changes)} sets improved); the paper: -4.13 % (7 of 10), "
            "2.5 h per set."
        )
    return "\n".join(lines)


def evaluations_to_reach(history: Sequence[Generation], target: float) -> int | None:
    """Candidate evaluations until the best train J was <= ``target`` (None: never)."""
    for record in history:
        if record.best_cost <= target:
            return record.evaluations
    return None


def comparison_markdown(outcomes: Sequence[SetOutcome], within: float = WITHIN) -> str:
    """Per set: each optimizer's test J and the evaluations it needed to come within
    ``within`` of the better optimizer's final best train J (from its history)."""
    optimizers = list(dict.fromkeys(o.optimizer for o in outcomes))
    by_set: dict[str, dict[str, SetOutcome]] = {}
    for o in outcomes:
        by_set.setdefault(o.name, {})[o.optimizer] = o
    head = (
        "| set | "
        + " | ".join(f"test J, {name}" for name in optimizers)
        + " | "
        + " | ".join(f"train J, {name}" for name in optimizers)
        + " | "
        + " | ".join(f"evaluations to {100 * within:g} %, {name}" for name in optimizers)
        + " |"
    )
    lines = [head, "|" + "---|" * (1 + 3 * len(optimizers))]
    for set_name, runs in by_set.items():
        best = min(r.result.outcome.cost for r in runs.values())
        target = best + within * abs(best)
        cells = [f"{runs[n].test_tuned_planner:.2f}" if n in runs else "" for n in optimizers]
        cells += [f"{runs[n].result.outcome.cost:.2f}" if n in runs else "" for n in optimizers]
        for n in optimizers:
            if n not in runs:
                cells.append("")
                continue
            outcome = runs[n].result.outcome
            reached = evaluations_to_reach(outcome.history, target)
            cells.append(
                str(reached) if reached is not None else f"not reached ({outcome.evaluations})"
            )
        lines.append(f"| {set_name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Train J: the best train J each search found (its own cost, eq. 10, w_kappa_ddot = 1). "
        f"Evaluations: candidates evaluated until that best train J was within "
        f"{100 * within:g} % of the lower of the optimizers' final train J for the set; "
        "'not reached' gives the evaluations of the whole run.",
    ]
    return "\n".join(lines)


def _label(outcome: SetOutcome, several: bool) -> str:
    return f"{outcome.name}, {outcome.optimizer}" if several else outcome.name


def deviations_markdown(outcomes: Sequence[SetOutcome]) -> str:
    """Mean absolute deviations of d, theta, kappa, kappa_dot on test, tuned planner, beside
    the paper's figures for its tuned planner (a row per set and optimizer)."""
    optimizers = list(dict.fromkeys(o.optimizer for o in outcomes))
    several = len(optimizers) > 1
    head = "| set | d, m | theta, rad | kappa, 1/m | kappa_dot, 1/(m s) |"
    lines = [
        "Mean absolute deviations on test, tuned planner (DCFP planner in brackets):",
        "",
        head,
        "|" + "---|" * 5,
    ]
    for o in outcomes:
        cells = (
            f"{t:.3g} ({d:.3g})"
            for t, d in zip(
                o.test_deviations_tuned_planner.mean_abs,
                o.test_deviations_dcfp_planner.mean_abs,
                strict=True,
            )
        )
        lines.append(f"| {_label(o, several)} | " + " | ".join(cells) + " |")
    for optimizer in optimizers:
        mine = [o for o in outcomes if o.optimizer == optimizer]
        mean = np.mean([o.test_deviations_tuned_planner.mean_abs for o in mine], axis=0)
        label = f"mean, {optimizer}" if several else "mean"
        lines.append(f"| {label} | " + " | ".join(f"{m:.3g}" for m in mean) + " |")
    lines.append("| paper | " + " | ".join(f"{p:.3g}" for p in PAPER_MEAN_ABS_DEVIATIONS) + " |")
    return "\n".join(lines)
