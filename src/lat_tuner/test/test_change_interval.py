"""The relative test change and its paired-bootstrap interval over whole sections."""

import itertools

import numpy as np
import pytest
from lat_tuner.change_interval import (
    METHOD,
    RESAMPLES,
    paired_change_interval,
    ratio_of_sums_change,
    relative_change,
)

BEFORE = [12.0, 30.0, 7.5, 20.0, 4.0]
AFTER = [10.0, 21.0, 8.0, 15.0, 3.5]


def test_relative_is_the_ratio_of_summed_costs_minus_one_and_inside_the_interval() -> None:
    found = paired_change_interval(BEFORE, AFTER, seed=3)
    assert found.relative == relative_change(sum(BEFORE), sum(AFTER))
    assert found.relative == pytest.approx(sum(AFTER) / sum(BEFORE) - 1, rel=1e-12)
    low, high = found.ci95
    assert low < found.relative < high
    assert (found.method, found.resamples, found.sections, found.seed) == (
        METHOD,
        RESAMPLES,
        5,
        3,
    )


def test_the_interval_is_the_percentiles_of_a_hand_made_paired_resampling() -> None:
    """Each resample draws section indices once and sums both planners' costs over the
    same indices (paired); the ends are numpy's 2.5th and 97.5th percentiles."""
    before, after = np.array(BEFORE), np.array(AFTER)
    rng = np.random.default_rng(11)
    picks = rng.integers(0, before.size, (RESAMPLES, before.size))
    ratios = after[picks].sum(axis=1) / before[picks].sum(axis=1) - 1
    expected = np.percentile(ratios, [2.5, 97.5])
    found = paired_change_interval(BEFORE, AFTER, seed=11)
    assert found.ci95 == pytest.approx(tuple(expected), rel=1e-12)
    # Unpaired (each planner's sections drawn apart) would be another, wider interval.
    other = rng.integers(0, before.size, (RESAMPLES, before.size))
    unpaired = np.percentile(after[other].sum(1) / before[picks].sum(1) - 1, [2.5, 97.5])
    assert unpaired[1] - unpaired[0] > 1.5 * (found.ci95[1] - found.ci95[0])


def test_three_sections_give_the_exact_bootstrap_ends_the_extreme_section_changes() -> None:
    """Known answer: of the 27 equally likely index triples, each of (i, i, i) has
    probability 1/27 > 2.5 %, and no resample lies beyond them, so the 2.5th and 97.5th
    percentiles are the smallest and largest single-section changes."""
    before, after = [5.0, 8.0, 20.0], [4.0, 9.0, 17.0]
    triples = np.array(list(itertools.product(range(3), repeat=3)))
    exact = ratio_of_sums_change(np.array(before)[triples], np.array(after)[triples])
    changes = [b / a - 1 for a, b in zip(before, after, strict=True)]
    assert (exact.min(), exact.max()) == pytest.approx((min(changes), max(changes)))
    found = paired_change_interval(before, after, seed=0)
    assert found.ci95 == pytest.approx((min(changes), max(changes)), rel=1e-12)


def test_the_interval_is_seeded() -> None:
    assert paired_change_interval(BEFORE, AFTER, 5) == paired_change_interval(BEFORE, AFTER, 5)
    assert (
        paired_change_interval(BEFORE, AFTER, 5).ci95
        != paired_change_interval(BEFORE, AFTER, 6).ci95
    )


def test_fewer_than_two_sections_have_no_interval() -> None:
    one = paired_change_interval([10.0], [8.0], seed=0)
    assert one.relative == pytest.approx(-0.2) and one.ci95 is None and one.sections == 1
    assert one.as_json()["ci95"] is None
    none = paired_change_interval([], [], seed=0)
    assert none.relative is None and none.ci95 is None and none.sections == 0


def test_the_same_change_in_every_section_is_a_point_interval() -> None:
    found = paired_change_interval([10.0, 20.0, 40.0], [9.0, 18.0, 36.0], seed=0)
    assert found.ci95 == pytest.approx((-0.1, -0.1)) and found.relative == pytest.approx(-0.1)


def test_costs_of_unequal_lengths_are_refused() -> None:
    with pytest.raises(ValueError, match="two lists of one length"):
        paired_change_interval([1.0, 2.0], [1.0], seed=0)


def test_the_json_names_the_method_and_resamples() -> None:
    block = paired_change_interval(BEFORE, AFTER, seed=1).as_json()
    assert set(block) == {"relative", "ci95", "method", "resamples", "sections", "seed"}
    assert "paired bootstrap" in block["method"] and "percentile" in block["method"]
    assert isinstance(block["ci95"], list) and len(block["ci95"]) == 2
