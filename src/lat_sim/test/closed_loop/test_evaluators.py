"""The evaluators of the tuning objective (lat_sim.closed_loop.evaluators): the
reference is the closed loop's J summed over sections; ``evaluate`` dispatches
by name (fast == reference to 1e-6 is held in test_fast_evaluator)."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.cost import closed_loop_cost
from lat_sim.closed_loop.evaluators import EVALUATORS, evaluate, evaluate_reference
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import simulate_section
from lat_sim.data.synthetic import random_sections
from lat_sim.errors import EvaluationError

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


@pytest.fixture(scope="module")
def sections() -> list[PreparedSection]:
    return random_sections(81, 2, duration_s=(6.0, 7.0), u_bound=3e-3)


def test_reference_is_the_sum_of_the_closed_loop_costs(sections: list[PreparedSection]) -> None:
    cfp = SET_A.as_planner_parameters(decay=0.95)
    evaluation = evaluate_reference(sections, cfp, SET_A)
    for got, section in zip(evaluation.sections, sections, strict=True):
        r = simulate_section(section, cfp)
        assert (got.name, got.steps) == (section.name, section.steps)
        assert got.cost == closed_loop_cost(r.states, r.desired, r.inputs, SET_A)
    assert evaluation.total_cost == sum(s.cost for s in evaluation.sections)
    assert evaluation.total_cost > 0 and evaluation.wall_time_s > 0


def test_evaluate_dispatches_by_name(sections: list[PreparedSection]) -> None:
    cfp = SET_A.as_planner_parameters()
    assert EVALUATORS == ("reference", "fast")
    reference = evaluate(sections, cfp, SET_A)
    assert reference.sections == evaluate_reference(sections, cfp, SET_A).sections
    fast = evaluate(sections, cfp, SET_A, evaluator="fast")
    # Fast == reference (design section 5): 1e-6 relative in J.
    assert fast.total_cost == pytest.approx(reference.total_cost, rel=1e-6)
    with pytest.raises(
        ValueError, match="unknown evaluator 'exact'; choose one of reference, fast"
    ):
        evaluate(sections, cfp, SET_A, evaluator="exact")


def test_a_diverging_section_is_an_error_naming_it(sections: list[PreparedSection]) -> None:
    arrays = sections[0].arrays()
    arrays["delta_d"] = np.full(sections[0].steps, 1e200)
    wild = PreparedSection(name="wild", **arrays)
    with pytest.raises(EvaluationError, match="section 'wild'"):
        evaluate_reference([sections[1], wild], SET_A.as_planner_parameters(), SET_A)
