"""The summary of the paper's protocol over several draws."""

import json

import numpy as np
import pytest
from lat_tuner.draw_summary import SetSummary, summarize_draws, summary_markdown

# Issue 21's six draws (three split seeds, three dataset seeds): mean test changes.
ISSUE_DRAWS = [-0.199, -0.104, -0.140, -0.036, -0.117, -0.265]


def test_the_issues_six_draws_give_its_mean_and_spread() -> None:
    summary = summarize_draws([{"A": change} for change in ISSUE_DRAWS])
    assert summary.mean_test_change == pytest.approx(-0.1435, abs=1e-12)
    assert 100 * summary.sd_test_change == pytest.approx(7.96, abs=0.01)  # "7.9 points"
    assert summary.improved_draws == 6 and summary.draws == 6


def test_a_draws_change_is_the_mean_over_its_sets_and_sets_are_summarised_apart() -> None:
    draws = [
        {"A": -0.20, "B": 0.04, "C": -0.10},
        {"A": -0.10, "B": 0.02, "C": 0.05},
        {"A": -0.30, "B": 0.06, "C": 0.20},
    ]
    summary = summarize_draws(draws)
    assert summary.draw_test_changes == pytest.approx([-0.26 / 3, -0.03 / 3, -0.04 / 3])
    assert summary.mean_test_change == pytest.approx(np.mean([-0.26, -0.03, -0.04]) / 3)
    assert summary.sd_test_change == pytest.approx(np.std([-0.26, -0.03, -0.04], ddof=1) / 3)
    assert summary.improved_draws == 3
    assert summary.improved_sets_per_draw == [2, 1, 1]
    assert summary.sets["A"] == SetSummary(pytest.approx(-0.2), pytest.approx(0.1), 3, 3)
    assert summary.sets["B"].improved_draws == 0
    assert summary.sets["C"].mean_test_change == pytest.approx(0.05)
    assert summary.sets["C"].improved_draws == 1


def test_one_draw_has_no_spread_and_a_set_missing_from_a_draw_counts_where_it_is() -> None:
    one = summarize_draws([{"A": -0.1, "B": 0.1}])
    assert one.sd_test_change is None and one.sets["A"].sd_test_change is None
    assert one.improved_draws == 0  # its mean change is 0: not an improvement
    uneven = summarize_draws([{"A": -0.1, "B": 0.3}, {"A": -0.3}])
    assert uneven.sets["B"].draws == 1 and uneven.sets["A"].draws == 2
    assert uneven.draw_test_changes == pytest.approx([0.1, -0.3])


@pytest.mark.parametrize(
    ("draws", "message"),
    [
        ([], "needs at least one draw"),
        ([{"A": -0.1}, {}], "draw 1 holds no set"),
        ([{"A": -0.1, "B": float("nan")}], "draw 0, set B: test change is nan"),
    ],
)
def test_bad_draws_are_named(draws: list, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        summarize_draws(draws)


def test_the_json_holds_the_summary_keys_and_the_markdown_the_paper_beside() -> None:
    summary = summarize_draws([{"A": -0.2, "Z1": 0.01}, {"A": -0.1, "Z1": -0.03}])
    block = json.loads(json.dumps(summary.as_json()))
    assert {"mean_test_change", "sd_test_change", "improved_draws", "sets"} <= set(block)
    assert block["sets"]["A"] == {
        "mean_test_change": pytest.approx(-0.15),
        "sd_test_change": pytest.approx(np.std([-0.2, -0.1], ddof=1)),
        "improved_draws": 2,
        "draws": 2,
    }
    text = summary_markdown(summary)
    assert text.startswith("Over 2 draws: mean test change -8.00 %, standard deviation")
    assert "2 of 2 draws improved (the paper, one draw: -4.13 %, 7 of 10 sets improved)" in text
    assert "| A | -15.00 % | 7.07 points | 2 of 2 | -9.18 % |" in text
    assert "| Z1 | -1.00 % | 2.83 points | 1 of 2 |  |" in text
