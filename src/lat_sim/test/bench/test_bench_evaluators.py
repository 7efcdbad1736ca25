"""The evaluator benchmark (lat_sim.bench.evaluators): its candidates, its
metric names (read by ``lat_tuner bench`` and outside checks) and its output."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lat_sim.bench import evaluators as bench


def test_population_spreads_around_the_dcfp_with_unit_input_weight() -> None:
    cfps = bench.population(50, seed=3)
    assert cfps.shape == (50, 6)
    np.testing.assert_array_equal(cfps[:, 4], 1.0)
    assert np.all((0.7 <= cfps[:, 5]) & (cfps[:, 5] <= 1.0))
    ratio = cfps[:, :4] * bench.SET_A.w_curvature_accel / np.array(bench.SET_A.as_tuple()[:4])
    assert np.all((0.1 <= ratio) & (ratio <= 10.0))
    np.testing.assert_array_equal(bench.population(50, seed=3), cfps)


def test_rows_print_as_one_json_object_per_line(capsys: pytest.CaptureFixture) -> None:
    bench.print_rows([("a_metric", 1.5, "steps/s"), ("machine", "x86", "")], as_json=True)
    lines = capsys.readouterr().out.splitlines()
    assert [json.loads(line) for line in lines] == [
        {"metric": "a_metric", "value": 1.5, "unit": "steps/s"},
        {"metric": "machine", "value": "x86", "unit": ""},
    ]


@pytest.mark.slow
def test_figures_name_the_metrics_of_the_bench_contract() -> None:
    rows = bench.evaluator_figures(reference_seconds=1.0, seconds=1.0, population_size=2, repeats=1)
    values = {metric: value for metric, value, _ in rows}
    for name in (
        "reference_evaluator_steps_per_s",
        "fast_evaluator_steps_per_s",
        "fast_evaluator_steps_per_s_1core",
        "fast_evaluator_steps_per_s_bounded",
        "fast_evaluator_steps_per_s_limits",
        "fast_evaluator_steps_per_s_1core_limits_bounded",
        "limits_over_plain_1core",
    ):
        assert values[name] > 0, name
    assert values["fast_constrained_step_fraction"] == 0.0  # no bounds, nothing active
    assert values["fast_constrained_step_fraction_bounded"] > 0.0
