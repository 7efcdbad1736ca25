"""What an evaluator returns (lat_sim.closed_loop.evaluation): J per section,
the sum, the JSON of ``lat_sim evaluate --json`` (design section 7), and a
non-finite J as an error naming the section."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluation import Evaluation, SectionCost, section_cost, total
from lat_sim.closed_loop.simulation import ClosedLoopResult
from lat_sim.errors import EvaluationError

DCFP = DesiredCostFunctionParameters(1.0, 1.0, 1.0, 1.0, 1.0)


def loop(rows: int, offset: float) -> ClosedLoopResult:
    states = np.zeros((rows, 4))
    states[:, 0] = offset
    return ClosedLoopResult(states, np.zeros(rows - 1), np.zeros((rows, 4)))


def test_section_cost_is_j_with_the_rows_as_steps() -> None:
    assert section_cost("a", loop(4, 0.5), DCFP) == SectionCost("a", 4, 1.0)


@pytest.mark.parametrize("offset", [np.nan, 1e200])
def test_non_finite_cost_names_the_section(offset: float) -> None:
    with pytest.raises(EvaluationError, match=r"section 'wild': cost J is not finite \((nan|inf)"):
        section_cost("wild", loop(3, offset), DCFP)


def test_total_sums_the_sections_in_order() -> None:
    costs = [SectionCost("b", 3, 2.5), SectionCost("a", 5, 0.25)]
    evaluation = total(costs, 1.5)
    assert evaluation == Evaluation(2.75, costs, 1.5)


def test_json_is_the_evaluate_contract() -> None:
    evaluation = Evaluation(3.0, [SectionCost("s1", 61, 1.0), SectionCost("s2", 70, 2.0)], 9.0)
    printed = json.loads(json.dumps(evaluation.as_json()))
    assert printed == {
        "total_cost": 3.0,
        "sections": [
            {"name": "s1", "steps": 61, "cost": 1.0},
            {"name": "s2", "steps": 70, "cost": 2.0},
        ],
    }
