"""The paper's protocol: generated DCFP sets, tuning each set, the tables."""

import numpy as np
import pytest
from lat_sim.closed_loop.evaluators import evaluate
from lat_tuner.data import TuningData
from lat_tuner.experiment import (
    FACTOR_RANGE,
    comparison_markdown,
    deviations_markdown,
    evaluations_to_reach,
    generate_dcfps,
    neutral_weights,
    run_experiment,
    table_markdown,
)
from lat_tuner.neutral import deviations
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search import CMAESSettings, DESettings, Generation
from lat_tuner.search.problem import scaled_like

SETTINGS = DESettings(seed=1, popsize=1, maxiter=2)
Calls = dict[str, list[dict[str, object]]]


def test_generated_sets_are_neutral_weights_times_bounded_factors(small_data: tuple) -> None:
    train = small_data[0][:1]  # the probe planners run the reference loop: keep it short
    neutral = neutral_weights(train)
    assert np.all(np.isfinite(neutral)) and np.all(neutral > 0)
    sets = generate_dcfps(train, 4, seed=9)
    assert [name for name, _ in sets] == ["G1", "G2", "G3", "G4"]
    for _, dcfp in sets:
        factors = np.array(dcfp.as_tuple()) / neutral
        assert np.all((factors >= FACTOR_RANGE[0]) & (factors <= FACTOR_RANGE[1]))
    again = generate_dcfps(train, 4, seed=9)
    assert [d for _, d in again] == [d for _, d in sets]
    other = generate_dcfps(train, 4, seed=10)
    assert [d for _, d in other] != [d for _, d in sets]


def test_each_set_is_tuned_on_train_and_judged_on_test(small_data: tuple) -> None:
    train, test = small_data
    data = TuningData(train, test, "memory", "given")
    sets = [("A", paper_dcfp("A")), ("C", paper_dcfp("C"))]
    outcomes = run_experiment(data, sets, SETTINGS)
    assert [o.name for o in outcomes] == ["A", "C"]
    for outcome, (_, dcfp) in zip(outcomes, sets, strict=True):
        assert outcome.result.settings == SETTINGS and outcome.result.dcfp == dcfp
        before = evaluate(test, dcfp.as_planner_parameters(), dcfp, "fast").total_cost
        tuned = scaled_like(outcome.result.tuned_cfp, dcfp)
        after = evaluate(test, tuned, dcfp, "fast").total_cost
        assert (outcome.test_dcfp_planner, outcome.test_tuned_planner) == (before, after)
        assert outcome.relative_change == pytest.approx((after - before) / before, rel=1e-12)


def test_the_experiment_builds_the_named_backend_per_set(
    small_data: tuple, backend_calls: Calls
) -> None:
    train, test = small_data
    data = TuningData(train, test, "memory", "given")
    sets = [("A", paper_dcfp("A")), ("B", paper_dcfp("B"))]
    outcomes = run_experiment(data, sets, SETTINGS, backend="dask", scheduler="tcp://h:8786")
    assert (
        backend_calls["dask"]
        == [{"args": (), "scheduler": "tcp://h:8786", "workers": None, "settle_s": 0.0}] * 2
    )
    assert {o.result.backend for o in outcomes} == {"dask"}


def test_the_table_holds_each_set_and_the_papers_change(small_data: tuple) -> None:
    train, test = small_data
    data = TuningData(train, test, "memory", "given")
    outcomes = run_experiment(data, [("A", paper_dcfp("A")), ("G1", paper_dcfp("B"))], SETTINGS)
    table = table_markdown(outcomes)
    rows = [line for line in table.splitlines() if line.startswith("| A |")]
    assert len(rows) == 1 and "-9.18 %" in rows[0]  # the paper's change for A beside ours
    generated = next(line for line in table.splitlines() if line.startswith("| G1 |"))
    assert generated.count("|") == 15  # 14 columns, no paper value for a generated set
    mean = np.mean([o.relative_change for o in outcomes])
    assert f"Mean relative change on test, de: {100 * mean:+.2f} %" in table


def test_outcomes_hold_the_test_deviations_of_both_planners(small_data: tuple) -> None:
    train, test = small_data
    data = TuningData(train, test, "memory", "given")
    (outcome,) = run_experiment(data, [("A", paper_dcfp("A"))], SETTINGS)
    tuned = scaled_like(outcome.result.tuned_cfp, outcome.dcfp)
    expected = deviations(test, tuned)
    np.testing.assert_array_equal(outcome.test_deviations_tuned_planner.mean_abs, expected.mean_abs)
    np.testing.assert_array_equal(outcome.test_deviations_tuned_planner.max_abs, expected.max_abs)
    before = deviations(test, paper_dcfp("A").as_planner_parameters())
    np.testing.assert_array_equal(outcome.test_deviations_dcfp_planner.mean_abs, before.mean_abs)
    table = deviations_markdown([outcome])
    assert "| paper | 0.119 | 0.00586 | 0.000591 | 0.00133 |" in table
    assert f"| A | {expected.mean_abs[0]:.3g} ({before.mean_abs[0]:.3g}) |" in table


def test_several_optimizers_tune_every_set_in_turn(small_data: tuple) -> None:
    train, test = small_data
    data = TuningData(train, test, "memory", "given")
    cmaes = CMAESSettings(seed=1, popsize=1, maxiter=2)
    sets = [("A", paper_dcfp("A")), ("C", paper_dcfp("C"))]
    outcomes = run_experiment(data, sets, [SETTINGS, cmaes])
    assert [(o.name, o.optimizer) for o in outcomes] == [
        ("A", "de"),
        ("A", "cmaes"),
        ("C", "de"),
        ("C", "cmaes"),
    ]
    assert outcomes[1].result.settings == cmaes
    table = table_markdown(outcomes)
    assert "| A | de |" in table and "| A | cmaes |" in table
    assert "Mean relative change on test, cmaes:" in table
    comparison = comparison_markdown(outcomes)
    assert comparison.count("\n| A |") == 1 and "evaluations to 0.5 %, cmaes" in comparison
    assert "train J, de | train J, cmaes" in comparison
    deviations = deviations_markdown(outcomes)
    assert "| A, cmaes |" in deviations and "| mean, de |" in deviations


def _history(best: list[float], per_generation: int) -> list[Generation]:
    return [Generation(i + 1, b, b, per_generation * (i + 1), 1.0, 0.0) for i, b in enumerate(best)]


def test_evaluations_to_reach_count_until_the_best_is_within_the_target() -> None:
    history = _history([10.0, 8.0, 5.0, 5.0], 7)
    assert evaluations_to_reach(history, 8.0) == 14
    assert evaluations_to_reach(history, 5.01) == 21
    assert evaluations_to_reach(history, 4.0) is None
