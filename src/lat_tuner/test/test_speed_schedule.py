"""Tests of lat_tuner.speed_schedule: the box and its rows, folds, the cross-validation's
decision, the per-band split of J."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lat_planner.weights import CostFunctionParameters, SpeedScheduledCFP
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.fast_evaluator import FastEvaluator
from lat_sim.data.synthetic import random_sections
from lat_tuner.errors import TunerError
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search import CMAESSettings, DESettings
from lat_tuner.speed_schedule import (
    CrossValidation,
    FoldOutcome,
    band_edges_kmh,
    breakpoints_from_kmh,
    cost_by_speed_band,
    cross_validate,
    schedule_from_variables,
    schedule_rows,
    schedule_variables,
    section_folds,
    tune_schedule,
    tune_single,
)

DCFP = paper_dcfp("A")
BANDS_MPS = breakpoints_from_kmh([60, 75, 90])


@pytest.fixture(scope="module")
def sections() -> list:
    return random_sections(3, 8, duration_s=(6.0, 10.0))  # 54-92 km/h


def test_speed_bands_are_km_per_hour_and_checked() -> None:
    assert breakpoints_from_kmh([36, 72]) == pytest.approx((10.0, 20.0))
    for bad, match in (([50], "at least 2"), ([50, 40], "must increase"), ([0, math.nan], "not")):
        with pytest.raises(TunerError, match=match):
            breakpoints_from_kmh(bad)


def test_rows_and_variables_of_a_schedule_round_trip() -> None:
    cfp = CostFunctionParameters(10.0, 2e3, 3e5, 4e4, 1e3, decay=0.9)
    x = schedule_variables(cfp, 3)
    assert x.shape == (13,)
    schedule = schedule_from_variables(x, BANDS_MPS)
    assert isinstance(schedule, SpeedScheduledCFP)
    np.testing.assert_allclose(schedule.w_heading, (2.0,) * 3)  # scaled to w_kappa_ddot = 1
    assert schedule.decay == 0.9 and schedule.w_curvature_accel == 1.0
    row = schedule_rows(x, 3)[0]
    assert row.shape == (14,) and row[12] == 1.0 and row[13] == 0.9
    np.testing.assert_allclose(row, schedule.as_tuple()[3:], rtol=1e-15)


def test_folds_hold_every_section_once_with_about_equal_durations(sections) -> None:
    folds = section_folds(sections, 4, seed=2)
    assert sorted(i for f in folds for i in f) == list(range(len(sections)))
    durations = [sum((sections[i].steps - 1) * sections[i].ts for i in f) for f in folds]
    assert max(durations) - min(durations) <= max((s.steps - 1) * s.ts for s in sections)
    assert section_folds(sections, 4, seed=2) == folds
    with pytest.raises(TunerError, match="at least 9 sections"):
        section_folds(sections, 9, seed=2)


def test_the_schedule_is_kept_only_if_it_wins_held_out_as_a_whole() -> None:
    folds = [FoldOutcome(["a"], 10.0, 9.0), FoldOutcome(["b"], 10.0, 12.0)]
    cv = CrossValidation(folds)
    assert cv.wins == 1 and cv.single_cost == 20.0 and cv.scheduled_cost == 21.0
    assert not cv.keep_schedule
    assert CrossValidation([FoldOutcome(["a"], 10.0, 9.0)]).keep_schedule


def test_a_scheduled_tuning_is_never_worse_on_its_training_data(sections) -> None:
    settings = DESettings(seed=1, maxiter=3, popsize=3)
    single = tune_single(sections, DCFP, settings)
    result = tune_schedule(sections, DCFP, BANDS_MPS, settings, single)
    evaluator = FastEvaluator.from_sections(sections)
    single_j = evaluator.evaluate(single, DCFP).total_cost
    assert result.outcome.cost <= single_j * (1 + 1e-12)
    assert result.schedule.speed_breakpoints == BANDS_MPS
    # The population is the single search's size: popsize x 5 members.
    assert result.outcome.evaluations % (round(3 * 5 / 13) * 13) == 0


def test_a_scheduled_tuning_runs_the_optimizer_of_its_settings(sections) -> None:
    # CMA-ES settings are searched by CMA-ES (DE's run refused them: no strategy).
    settings = CMAESSettings(seed=1, maxiter=2, popsize=2)
    start = CostFunctionParameters(1.0, 1.0, 1.0, 1.0, 1.0)
    result = tune_schedule(sections, DCFP, BANDS_MPS, settings, start)
    assert result.outcome.generations == 2
    # CMA-ES's population: popsize x the 4 K + 1 = 13 search variables.
    assert result.outcome.evaluations == 2 * 2 * 13
    assert result.schedule.speed_breakpoints == BANDS_MPS


def test_cross_validation_tunes_and_judges_each_fold(sections) -> None:
    lines: list[str] = []
    cv = cross_validate(
        sections, DCFP, BANDS_MPS, DESettings(seed=1, maxiter=2, popsize=2), 4, lines.append
    )
    assert len(cv.folds) == 4 and len(lines) == 4
    assert sorted(n for f in cv.folds for n in f.held_out) == sorted(s.name for s in sections)
    assert all(f.single_cost > 0 and f.scheduled_cost > 0 for f in cv.folds)
    assert 0 <= cv.wins <= 4


def test_cost_by_band_sums_to_j_and_puts_each_row_in_its_speed_band(sections) -> None:
    cfp = DCFP.as_planner_parameters()
    bands = cost_by_speed_band(sections[:3], cfp, DCFP, BANDS_MPS)
    assert [(b["low_kmh"], b["high_kmh"]) for b in bands] == [
        (low, high) for low, high in band_edges_kmh(BANDS_MPS)
    ]
    total = evaluate_reference(sections[:3], cfp, DCFP).total_cost
    assert sum(b["cost"] for b in bands) == pytest.approx(total, rel=1e-12)
    speeds = np.concatenate([s.v_sim for s in sections[:3]]) * 3.6
    for b in bands:
        assert b["rows"] == int(np.sum((speeds >= b["low_kmh"]) & (speeds < b["high_kmh"])))
    assert sum(b["seconds"] for b in bands) == pytest.approx(
        sum((s.steps - 1) * s.ts for s in sections[:3])
    )


def test_a_rounding_difference_is_not_a_win() -> None:
    fold = FoldOutcome(["a"], 1329.8862378987264, 1329.8862378986842)
    assert not fold.scheduled_wins and not CrossValidation([fold]).keep_schedule
