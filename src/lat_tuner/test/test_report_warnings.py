"""report.json's warnings: each kind fires on data made to trigger it and is silent
where it does not apply."""

import numpy as np
import pytest
from lat_tuner.report_warnings import (
    CHECKS,
    ReportWarning,
    SectionBeyondView,
    SectionStageCosts,
    SplitFacts,
    WarningFacts,
    cost_concentration,
    report_warnings,
)

TS = 0.1


def _section(name: str, costs: list[float] | np.ndarray) -> SectionStageCosts:
    costs = np.asarray(costs, dtype=float)
    return SectionStageCosts(name, TS * np.arange(costs.size), costs)


def _kinds(facts: WarningFacts) -> list[str]:
    return [w.kind for w in report_warnings(facts)]


@pytest.mark.parametrize(
    ("split", "fires"),
    [
        (SplitFacts(1, 0.15, 132 / 927), True),  # make tune's sample bags: one test section
        (SplitFacts(2, 0.14, 132 / 927), True),
        (SplitFacts(3, 0.50, 132 / 927), True),  # two drives: one each way
        (SplitFacts(3, 0.18, 132 / 927), False),  # 3.8 points off: within 5
        (SplitFacts(8, 0.14, 132 / 927), False),
        (SplitFacts(0, 0.0, 0.0), False),  # no test set asked for (--test-fraction 0)
        (SplitFacts(4, 0.40, None), False),  # a given split: no share was asked for
        (SplitFacts(2, 0.40, None), True),
    ],
)
def test_small_split(split: SplitFacts, fires: bool) -> None:
    assert _kinds(WarningFacts(split=split)) == (["small_split"] if fires else [])


def test_small_split_names_both_reasons() -> None:
    (warning,) = report_warnings(WarningFacts(split=SplitFacts(1, 0.5, 0.14)))
    assert "1 section (fewer than 3)" in warning.message
    assert "50.0 % of the duration, 14.0 % was asked for" in warning.message


def test_the_fewest_rows_holding_more_than_half_are_counted_largest_first() -> None:
    # Total 10: the largest row (5) holds exactly half, not more: two rows are needed.
    found = cost_concentration([_section("a", [1, 1, 5, 1]), _section("b", [1, 1])])
    assert (found.rows_holding_half, found.rows, found.section) == (2, 6, "a")
    assert cost_concentration([]) is None
    assert cost_concentration([_section("zero", [0.0, 0.0])]) is None


def test_cost_concentrated_fires_on_a_start_up_transient_naming_section_and_time() -> None:
    transient = np.ones(600)
    transient[:20] = 100.0  # of J = 2980, half is 1490: 15 rows of 100 hold more
    facts = WarningFacts(
        stage_costs={
            "train": {
                "DCFP planner": [_section("flat", np.ones(400)), _section("ramp", transient)],
                "tuned planner": [_section("flat", np.ones(400)), _section("ramp", np.ones(600))],
            }
        }
    )
    (warning,) = report_warnings(facts)
    assert warning.kind == "cost_concentrated"
    assert warning.message.startswith("train J of the DCFP planner: 15 of 1000 rows")
    assert "section ramp at t = 0.0-1.4 s" in warning.message


def test_cost_concentrated_is_silent_on_costs_spread_over_the_rows() -> None:
    rng = np.random.default_rng(0)
    spread = [_section(f"s{i}", rng.gamma(2.0, 1.0, 300)) for i in range(3)]
    facts = WarningFacts(stage_costs={"test": {"DCFP planner": spread}})
    assert report_warnings(facts) == []


def test_extrapolated_fires_above_a_tenth_of_the_horizon_points_naming_the_worst() -> None:
    many = [
        SectionBeyondView("motorway", 0.02, 31_000),
        SectionBeyondView("urban", 0.45, 10_000),
    ]
    (warning,) = report_warnings(WarningFacts(extrapolation=many))
    assert warning.kind == "extrapolated"
    assert warning.message.startswith("12.5 % of the horizon points")
    assert "urban 45 %" in warning.message and "motorway" not in warning.message
    few = [SectionBeyondView("motorway", 0.02, 31_000), SectionBeyondView("u", 0.3, 2_000)]
    assert report_warnings(WarningFacts(extrapolation=few)) == []


def test_no_facts_no_warnings_and_a_kind_is_one_function() -> None:
    assert report_warnings(WarningFacts()) == []

    def infeasible(facts: WarningFacts) -> list[ReportWarning]:
        return [ReportWarning("infeasible", "made up")]

    facts = WarningFacts(split=SplitFacts(1, 0.15, 0.14))
    assert [w.kind for w in report_warnings(facts, (*CHECKS, infeasible))] == [
        "small_split",
        "infeasible",
    ]
    assert report_warnings(facts)[0].as_json().keys() == {"kind", "message"}
