"""Train/test split by whole sections with matching state distributions
(lat_sim.data.split, the paper's 795/132 s split): a seeded partition near the
target share, ranked by the largest two-sample KS statistic over the states."""

from __future__ import annotations

import numpy as np
import pytest
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.split import (
    PAPER_TEST_FRACTION,
    STATE_COLUMNS,
    SplitError,
    compare_states,
    duration_s,
    section_states,
    split_sections,
)
from lat_sim.data.synthetic import random_sections


@pytest.fixture(scope="module")
def sections() -> list[PreparedSection]:
    return random_sections(101, 12, duration_s=(6.0, 12.0))


def test_states_are_speed_curvature_rate_and_offset(sections: list[PreparedSection]) -> None:
    s = sections[0]
    assert STATE_COLUMNS == ("speed_mps", "curvature_1pm", "curvature_rate_1pms", "delta_d_m")
    np.testing.assert_array_equal(
        section_states(s), np.column_stack([s.v_sim, s.ref_true[:, 1], s.ref_true[:, 2], s.delta_d])
    )
    assert duration_s(s) == pytest.approx((s.steps - 1) * 0.1)


def test_split_partitions_whole_sections_near_the_target_share(
    sections: list[PreparedSection],
) -> None:
    split = split_sections(sections, seed=3)
    names = [s.name for s in split.train + split.test]
    assert sorted(names) == sorted(s.name for s in sections) and len(set(names)) == len(names)
    assert split.train and split.test
    total = sum(duration_s(s) for s in sections)
    assert split.train_duration_s == pytest.approx(sum(duration_s(s) for s in split.train))
    assert split.test_duration_s == pytest.approx(sum(duration_s(s) for s in split.test))
    share = split.test_duration_s / total
    assert abs(share - PAPER_TEST_FRACTION) <= 0.25 * PAPER_TEST_FRACTION
    assert split.statistics == compare_states(split.train, split.test)
    assert [s.state for s in split.statistics] == list(STATE_COLUMNS)


def test_split_is_deterministic_for_a_seed(sections: list[PreparedSection]) -> None:
    a, b = split_sections(sections, seed=3), split_sections(sections, seed=3)
    assert [s.name for s in a.test] == [s.name for s in b.test]
    assert a.statistics == b.statistics


def test_more_trials_never_match_worse(sections: list[PreparedSection]) -> None:
    # The first trial of a seed is the same draw whatever the number of trials.
    def worst(split) -> float:
        return max(s.ks_statistic for s in split.statistics)

    one = split_sections(sections, seed=5, trials=1)
    many = split_sections(sections, seed=5, trials=200)
    assert worst(many) <= worst(one)


def test_identical_sets_have_ks_zero(sections: list[PreparedSection]) -> None:
    for statistic in compare_states(sections[:3], sections[:3]):
        assert statistic.ks_statistic == 0.0 and statistic.p_value == 1.0


@pytest.mark.parametrize(
    ("kwargs", "count", "message"),
    [
        ({}, 1, "a train/test split needs at least 2 sections, got 1"),
        ({"trials": 0}, 4, "trials must be >= 1, got 0"),
        ({"test_fraction": 1.0}, 4, r"test fraction must be in \(0, 1\), got 1.0"),
        ({"test_fraction": 0.0}, 4, r"test fraction must be in \(0, 1\), got 0.0"),
    ],
)
def test_impossible_splits_are_rejected(
    sections: list[PreparedSection], kwargs: dict, count: int, message: str
) -> None:
    with pytest.raises(SplitError, match=message):
        split_sections(sections[:count], **kwargs)
