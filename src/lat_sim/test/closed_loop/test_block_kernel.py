"""The vectorised block kernel equals the scalar pair kernel (its reference form) to
1e-12 relative in J, and the OSQP reference evaluator to 1e-6 (design section 5),
over the tuner's whole box: blocks that mix lanes with and without active bounds,
populations that do not fill the last block, and lanes whose closed loop diverges."""

import numba
import numpy as np
import pytest
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.fast_evaluator import FastEvaluator
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.structured_qp_block import BLOCK
from lat_sim.data.synthetic import random_sections

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)
KERNEL_RTOL = 1e-12
REFERENCE_RTOL = 1e-6


def box_cfps(rng: np.random.Generator, count: int) -> np.ndarray:
    """The tuner's box: log10 of 4 weights in [-8, 8], w_kappa_ddot = 1, beta in [0.5, 1]."""
    return np.column_stack(
        [10.0 ** rng.uniform(-8.0, 8.0, (count, 4)), np.ones(count), rng.uniform(0.5, 1.0, count)]
    )


def diverging_section(seed: int) -> PreparedSection:
    """A lane estimate 1e150 m off: a candidate with a large w_d plans inputs that
    overflow the closed loop (J = inf), one with a small w_d stays finite."""
    section = random_sections(seed, 1, duration_s=(6.0, 6.0))[0]
    arrays = section.arrays()
    arrays["delta_d"] = np.full(section.steps, 1e150)
    return PreparedSection(name="far_off", **arrays)


def both_kernels(evaluator: FastEvaluator, cfps: np.ndarray):
    block = evaluator.evaluate_population(cfps, SET_A, return_counts=True)
    pair = evaluator.evaluate_population(cfps, SET_A, return_counts=True, kernel="pair")
    return block, pair


def assert_costs_equal(block: np.ndarray, pair: np.ndarray) -> None:
    np.testing.assert_array_equal(np.isinf(block), np.isinf(pair))
    finite = np.isfinite(pair)
    np.testing.assert_allclose(block[finite], pair[finite], rtol=KERNEL_RTOL, atol=0.0)


@pytest.mark.parametrize("population", [BLOCK + 5, 2 * BLOCK + 1, 3])
def test_block_kernel_equals_the_pair_kernel(population: int) -> None:
    rng = np.random.default_rng(population)
    sections = random_sections(population, 2, duration_s=(6.0, 10.0), u_bound=2e-3)
    sections += random_sections(population + 100, 1, duration_s=(6.0, 8.0))
    sections.append(diverging_section(population + 200))
    cfps = box_cfps(rng, population)
    cfps[:2, 0] = [1e8, 1e-8]  # one lane diverges on far_off, one does not
    evaluator = FastEvaluator.from_sections(sections)
    (block, b_constrained, b_passes), (pair, p_constrained, p_passes) = both_kernels(
        evaluator, cfps
    )
    assert block.shape == (population, len(sections))
    assert_costs_equal(block, pair)
    np.testing.assert_array_equal(b_constrained, p_constrained)
    np.testing.assert_array_equal(b_passes, p_passes)
    # What the cases must contain, or they prove nothing.
    far_off = block[:, -1]
    assert np.isinf(far_off).any() and np.isfinite(far_off).any()
    assert np.isfinite(block[:, :3]).all()
    first_block = b_constrained[:BLOCK, :2]
    assert (first_block == 0).any() and (first_block > 0).any(), "mixed active sets"
    assert b_constrained[:, 2].sum() == 0  # the unbounded section


def test_block_kernel_is_deterministic_across_thread_counts() -> None:
    sections = random_sections(7, 3, duration_s=(6.0, 10.0), u_bound=2e-3)
    cfps = box_cfps(np.random.default_rng(7), BLOCK + 3)
    evaluator = FastEvaluator.from_sections(sections)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = evaluator.evaluate_population(cfps, SET_A)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(evaluator.evaluate_population(cfps, SET_A), one)


def test_block_kernel_equals_the_reference_evaluator() -> None:
    """A population that does not fill its last block, over the whole box, with bounds
    active on part of the steps, against OSQP at every step."""
    sections = random_sections(17, 1, duration_s=(6.0, 6.0), u_bound=2e-3)
    cfps = box_cfps(np.random.default_rng(17), BLOCK + 1)
    costs, constrained, _ = FastEvaluator.from_sections(sections).evaluate_population(
        cfps, SET_A, return_counts=True
    )
    assert 0 < constrained.sum() < cfps.shape[0] * (sections[0].steps - 1)
    for row, cost in zip(cfps, costs[:, 0], strict=True):
        reference = evaluate_reference(
            sections, CostFunctionParameters.from_sequence(row.tolist()), SET_A
        )
        assert cost == pytest.approx(reference.total_cost, rel=REFERENCE_RTOL), row


def test_unknown_kernel_is_refused() -> None:
    evaluator = FastEvaluator.from_sections(random_sections(3, 1, duration_s=(6.0, 6.0)))
    with pytest.raises(ValueError, match="unknown kernel 'simd'"):
        evaluator.evaluate_population(np.ones((1, 6)), SET_A, kernel="simd")
