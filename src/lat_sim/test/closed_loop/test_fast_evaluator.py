"""The fast evaluator (Riccati + exact active set, numba) equals the reference
evaluator (OSQP + active-set polish at every step) to 1e-6 relative in J
(design section 5), with and without active input bounds."""

import numpy as np
import pytest
from lat_planner.errors import ParameterError
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import Evaluation, evaluate_reference
from lat_sim.closed_loop.fast_evaluator import FastEvaluator, evaluate_fast, evaluate_population
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.synthetic import random_sections
from lat_sim.errors import EvaluationError

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)
RTOL = 1e-6


def random_cfps(rng: np.random.Generator, count: int) -> np.ndarray:
    """The tuner's space: log10 of 4 weights in [-8, 8], w_kappa_ddot = 1, beta in [0.5, 1]."""
    return np.column_stack(
        [10.0 ** rng.uniform(-8.0, 8.0, (count, 4)), np.ones(count), rng.uniform(0.5, 1.0, count)]
    )


def reference_costs(sections: list[PreparedSection], cfp_row: np.ndarray) -> np.ndarray:
    """Per-section J of the reference evaluator. It must give a number for every
    candidate here: a case it cannot evaluate would otherwise compare nothing."""
    result = evaluate_reference(
        sections, CostFunctionParameters.from_sequence(cfp_row.tolist()), SET_A
    )
    costs = np.array([s.cost for s in result.sections])
    assert costs.shape == (len(sections),) and np.all(np.isfinite(costs)), cfp_row
    return costs


def dcfp_like_cfps(rng: np.random.Generator, count: int) -> np.ndarray:
    """Candidates near the DCFP (where a tuner spends most of its time)."""
    base = np.array([*SET_A.as_tuple(), 1.0])
    cfps = base * np.exp(rng.uniform(-1.5, 1.5, (count, 6)))
    cfps[:, 5] = rng.uniform(0.6, 1.0, count)
    return cfps


SLOW = pytest.mark.slow  # a reference run at extreme weights takes seconds (OSQP iterates)


@pytest.mark.parametrize(
    ("seed", "u_bound"),
    [
        pytest.param(11, np.inf, marks=SLOW),
        (12, np.inf),
        pytest.param(13, 2e-3, marks=SLOW),
        pytest.param(14, 2e-3, marks=SLOW),
        (15, 5e-4),
    ],
)
def test_fast_equals_reference(seed: int, u_bound: float) -> None:
    rng = np.random.default_rng(seed)
    sections = random_sections(seed, 2, duration_s=(6.0, 10.0), u_bound=u_bound)
    cfps = np.vstack([np.array([*SET_A.as_tuple(), 1.0]), dcfp_like_cfps(rng, 2)])
    cfps = np.vstack([cfps, random_cfps(rng, 3)])
    fast, constrained, _ = FastEvaluator.from_sections(sections).evaluate_population(
        cfps, SET_A, return_counts=True
    )
    assert np.all(np.isfinite(fast)), "the fast evaluator gave up on a candidate"
    for row, fast_row in zip(cfps, fast, strict=True):
        np.testing.assert_allclose(
            fast_row, reference_costs(sections, row), rtol=RTOL, err_msg=f"cfp {row}"
        )
    if np.isfinite(u_bound):
        # The bounds must really be active in these cases, or the test proves nothing.
        assert constrained.sum() > 0.1 * cfps.shape[0] * sum(s.steps - 1 for s in sections)
    else:
        assert constrained.sum() == 0


@pytest.mark.slow
def test_extreme_weights_equal_reference() -> None:
    """Corners of the search space: weights 1e-8 and 1e8, beta 0.5 and 1."""
    sections = random_sections(21, 1, duration_s=(6.0, 8.0), u_bound=2e-3)
    sections += random_sections(22, 1, duration_s=(6.0, 8.0))
    rng = np.random.default_rng(21)
    corners = 10.0 ** rng.choice([-8.0, 8.0], (4, 4))
    cfps = np.column_stack([corners, np.ones(4), [0.5, 1.0, 0.5, 1.0]])
    fast = evaluate_population(sections, cfps, SET_A)
    assert np.all(np.isfinite(fast)), "the fast evaluator gave up on a corner"
    for row, fast_row in zip(cfps, fast, strict=True):
        np.testing.assert_allclose(
            fast_row, reference_costs(sections, row), rtol=RTOL, err_msg=f"cfp {row}"
        )


def test_evaluate_fast_matches_reference_evaluation() -> None:
    sections = random_sections(31, 2, duration_s=(6.0, 8.0), u_bound=2e-3)
    cfp = SET_A.as_planner_parameters(decay=0.9)
    fast = evaluate_fast(sections, cfp, SET_A)
    reference = evaluate_reference(sections, cfp, SET_A)
    assert isinstance(fast, Evaluation)
    assert [(s.name, s.steps) for s in fast.sections] == [
        (s.name, s.steps) for s in reference.sections
    ]
    assert fast.total_cost == pytest.approx(reference.total_cost, rel=RTOL)
    for f, r in zip(fast.sections, reference.sections, strict=True):
        assert f.cost == pytest.approx(r.cost, rel=RTOL)
    assert fast.as_json()["total_cost"] == fast.total_cost


def test_population_equals_one_by_one_and_is_deterministic() -> None:
    sections = random_sections(41, 3, duration_s=(6.0, 10.0), u_bound=2e-3)
    evaluator = FastEvaluator.from_sections(sections)
    cfps = np.vstack(
        [random_cfps(np.random.default_rng(41), 5), dcfp_like_cfps(np.random.default_rng(42), 5)]
    )
    population = evaluator.evaluate_population(cfps, SET_A)
    assert population.shape == (10, 3)
    for row, expected in zip(cfps, population, strict=True):
        single = evaluator.evaluate_population(row[None, :], SET_A)[0]
        np.testing.assert_array_equal(single, expected)
        one_section = evaluate_population(sections[1:2], row[None, :], SET_A)[0]
        np.testing.assert_array_equal(one_section, expected[1:2])
    np.testing.assert_array_equal(evaluator.evaluate_population(cfps, SET_A), population)
    # A fresh evaluator on the same data gives bit-identical costs.
    again = FastEvaluator.from_sections(
        random_sections(41, 3, duration_s=(6.0, 10.0), u_bound=2e-3)
    )
    np.testing.assert_array_equal(again.evaluate_population(cfps, SET_A), population)
    total = evaluate_fast(evaluator, CostFunctionParameters.from_sequence(cfps[0].tolist()), SET_A)
    assert total.total_cost == pytest.approx(population[0].sum(), rel=1e-15)


def test_bad_input_is_rejected() -> None:
    sections = random_sections(51, 1, duration_s=(6.0, 6.0))
    with pytest.raises(ValueError, match=r"\(P, 6\)"):
        evaluate_population(sections, np.ones((2, 5)), SET_A)
    with pytest.raises(ParameterError):
        evaluate_population(sections, np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 1.5]]), SET_A)
    with pytest.raises(ValueError, match="no sections"):
        evaluate_population([], np.ones((1, 6)), SET_A)
    short = random_sections(52, 1, duration_s=(6.0, 6.0), horizon_steps=10)
    with pytest.raises(ValueError, match="horizon"):
        FastEvaluator.from_sections(sections + short)


def test_diverging_closed_loop_is_reported() -> None:
    """A planner that ignores the lane (tiny state weights) on a road with an
    offset estimate does not diverge to inf; but NaN data must not give a cost."""
    sections = random_sections(61, 1, duration_s=(6.0, 6.0))
    arrays = sections[0].arrays()
    arrays["delta_d"] = np.full(sections[0].steps, 1e200)
    bad = PreparedSection(name="huge", **arrays)
    costs = evaluate_population([bad], np.array([[1e8, 1.0, 1.0, 1.0, 1.0, 1.0]]), SET_A)
    assert costs[0, 0] == np.inf
    with pytest.raises(EvaluationError, match="not finite"):
        evaluate_fast([bad], CostFunctionParameters(1e8, 1.0, 1.0, 1.0, 1.0), SET_A)


def test_prefix_and_rebuilt_sections_are_the_packed_data() -> None:
    sections = random_sections(71, 4, duration_s=(6.0, 9.0), u_bound=2e-3)
    evaluator = FastEvaluator.from_sections(sections)
    cfps = random_cfps(np.random.default_rng(71), 3)
    prefix = evaluator.first(2)
    assert np.shares_memory(prefix.ref_plan, evaluator.ref_plan)
    np.testing.assert_array_equal(
        prefix.evaluate_population(cfps, SET_A),
        FastEvaluator.from_sections(sections[:2]).evaluate_population(cfps, SET_A),
    )
    for i, section in enumerate(sections):
        rebuilt = evaluator.section(i)
        assert rebuilt.name == section.name
        for name, array in section.arrays().items():
            np.testing.assert_array_equal(rebuilt.arrays()[name], array, err_msg=name)
    with pytest.raises(ValueError, match=r"count must be in 1\.\.4"):
        evaluator.first(5)
