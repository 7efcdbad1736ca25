"""report.json's test_change (the gain with its interval), the sections' shares of J and
the warnings, as summarize and write_outputs make them, and in report.md."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.data.synthetic import random_sections
from lat_tuner.backends.base import InProcessBackend
from lat_tuner.change_interval import paired_change_interval
from lat_tuner.data import TuningData, load_tuning_data
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.report import (
    closed_loop_warnings,
    closed_loops,
    summarize,
    warning_facts,
    write_markdown,
    write_outputs,
)
from lat_tuner.report_warnings import SectionBeyondView, report_warnings
from lat_tuner.search import DESettings
from lat_tuner.search.problem import scaled_like
from lat_tuner.tune import TuneResult, tune


@pytest.fixture(scope="module")
def tuned() -> tuple[TuneResult, TuningData]:
    """Three training and three test sections (a given split), tuned briefly."""
    sections = random_sections(11, 6, duration_s=(4.0, 6.0))
    train, test = sections[:3], sections[3:]
    dcfp = paper_dcfp("C")
    result = tune(
        train,
        dcfp,
        DESettings(seed=4, popsize=2, maxiter=2, tol=0.0),
        InProcessBackend(train, dcfp),
    )
    return result, TuningData(train, test, "memory", "given")


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory, tuned: tuple) -> tuple[Path, dict]:
    result, data = tuned
    out = tmp_path_factory.mktemp("report")
    return out, write_outputs(out, result, data, plots=False)


def _section_costs(sections: list, result: TuneResult) -> tuple[list[float], list[float]]:
    dcfp = result.dcfp
    tuned_cfp = scaled_like(result.tuned_cfp, dcfp)
    before = evaluate(sections, dcfp.as_planner_parameters(decay=1.0), dcfp, "fast")
    after = evaluate(sections, tuned_cfp, dcfp, "fast")
    return [c.cost for c in before.sections], [c.cost for c in after.sections]


def test_test_change_is_the_relative_change_with_its_paired_bootstrap_interval(
    tuned: tuple,
) -> None:
    result, data = tuned
    report = summarize(result, data)
    block = report["test_change"]
    assert block["relative"] == report["costs"]["test"]["relative_change"]
    low, high = block["ci95"]
    assert low <= block["relative"] <= high and low < high
    assert (block["sections"], block["resamples"], block["seed"]) == (3, 9999, 4)
    # Over the test sections' own costs, seeded with the tuning's seed.
    expected = paired_change_interval(*_section_costs(data.test, result), seed=4)
    assert block["ci95"] == list(expected.ci95)
    assert "paired bootstrap" in block["method"]


def test_each_sections_share_of_j_for_both_planners(tuned: tuple) -> None:
    result, data = tuned
    costs = summarize(result, data)["costs"]
    for split, sections in (("train", data.train), ("test", data.test)):
        rows = costs[split]["sections"]
        assert [r["name"] for r in rows] == [s.name for s in sections]
        assert [r["steps"] for r in rows] == [s.steps for s in sections]
        before, after = _section_costs(sections, result)
        assert [r["dcfp_planner"] for r in rows] == before
        assert [r["tuned_planner"] for r in rows] == after
        assert [r["relative_change"] for r in rows] == pytest.approx(
            [b / a - 1 for a, b in zip(before, after, strict=True)], rel=1e-12
        )
        for planner, own in (("dcfp_planner", before), ("tuned_planner", after)):
            shares = [r[f"{planner}_share"] for r in rows]
            assert shares == pytest.approx([j / sum(own) for j in own], rel=1e-12)
            assert sum(shares) == pytest.approx(1.0, rel=1e-12)


def test_no_test_set_no_change_and_no_interval(tuned: tuple) -> None:
    result, data = tuned
    report = summarize(result, data._replace(test=[], test_fraction=0.0))
    assert report["test_change"]["relative"] is None and report["test_change"]["ci95"] is None
    assert report["test_change"]["sections"] == 0 and report["warnings"] == []


def test_one_test_section_has_a_change_but_no_interval(tuned: tuple, tmp_path: Path) -> None:
    result, data = tuned
    report = summarize(result, data._replace(test=data.test[:1]))
    assert report["test_change"]["ci95"] is None
    assert report["test_change"]["relative"] == report["costs"]["test"]["relative_change"]
    write_markdown(tmp_path / "report.md", report)
    assert "no interval: 1 test section" in (tmp_path / "report.md").read_text()


def test_the_written_report_is_silent_where_no_warning_applies(written: tuple) -> None:
    """Three test sections of a given split (not small by count, no share asked for),
    stage costs spread over the rows (nothing concentrated): no warnings."""
    _, report = written
    assert report["warnings"] == []


def test_small_split_fires_on_a_made_split_far_from_the_asked_share(tuned: tuple) -> None:
    result, data = tuned
    made = data._replace(split="made", test_fraction=0.14)
    (warning,) = summarize(result, made)["warnings"]
    assert warning["kind"] == "small_split" and "was asked for" in warning["message"]


def test_a_start_up_curvature_error_makes_the_cost_concentrated(tuned: tuple) -> None:
    """Sections started with kappa 0.02 1/m off the desired one: the closed loops' first
    rows hold most of J (as the motorway drive of issue 21 did)."""
    result, _ = tuned
    longer = random_sections(12, 2, duration_s=(20.0, 25.0))
    start = [dataclasses.replace(s, x0=s.x0 + np.array([0.0, 0.0, 0.02, 0.0])) for s in longer]
    cfps = {"dcfp_planner": result.dcfp.as_planner_parameters(decay=1.0)}
    cfps["tuned_planner"] = scaled_like(result.tuned_cfp, result.dcfp)
    for sections, fires in ((longer, False), (start, True)):
        runs = {"train": {p: closed_loops(sections, cfp) for p, cfp in cfps.items()}}
        warnings = closed_loop_warnings(
            TuningData(sections, [], "memory", "none", 0.0), {"train": sections}, runs, result.dcfp
        )
        kinds = [w["kind"] for w in warnings]
        assert ("cost_concentrated" in kinds) == fires
    assert any("DCFP planner" in w["message"] and "at t = 0.0-" in w["message"] for w in warnings)


def test_the_markdown_gives_warnings_shares_and_the_interval(
    written: tuple, tmp_path: Path
) -> None:
    out, report = written
    text = (out / "report.md").read_text()
    assert json.loads((out / "report.json").read_text())["test_change"] == report["test_change"]
    low, high = report["test_change"]["ci95"]
    assert f"95 % interval {100 * low:+.2f} to {100 * high:+.2f} %" in text
    shares = text[text.index("## Where J comes from") : text.index("## Driving dynamics")]
    for split in ("train", "test"):
        for row in report["costs"][split]["sections"]:
            cells = (
                row["name"],
                row["steps"],
                f"{100 * row['dcfp_planner_share']:.1f} %",
                f"{100 * row['tuned_planner_share']:.1f} %",
                f"{100 * row['relative_change']:+.2f} %",
            )
            assert "| " + " | ".join(map(str, cells)) + " |" in shares
    assert "## Warnings" not in text
    warned = {**report, "warnings": [{"kind": "small_split", "message": "made up"}]}
    write_markdown(tmp_path / "warned.md", warned)
    assert "## Warnings\n\n- small_split: made up\n" in (tmp_path / "warned.md").read_text()


def test_extrapolation_figures_given_to_the_report_facts_reach_the_warnings(tuned: tuple) -> None:
    _, data = tuned
    beyond = [SectionBeyondView(s.name, 0.3, 31 * s.steps) for s in data.test]
    assert [w.kind for w in report_warnings(warning_facts(data))] == []
    facts = warning_facts(data, extrapolation=beyond)
    assert [w.kind for w in report_warnings(facts)] == ["extrapolated"]


@pytest.mark.slow
def test_on_the_sample_bags_only_small_split_fires(tmp_path: Path) -> None:
    """``make tune``'s data (the bags, split here with the paper's share, seed 1): one
    test section, so small_split; J is spread over the rows, so no cost_concentrated."""
    bags = Path(__file__).resolve().parents[3] / "bags"
    data = load_tuning_data([bags], None, 1)
    dcfp = paper_dcfp("A")
    settings = DESettings(seed=1, popsize=2, maxiter=2, tol=0.0)
    result = tune(data.train, dcfp, settings, InProcessBackend(data.train, dcfp))
    report = write_outputs(tmp_path, result, data, plots=False)
    assert [w["kind"] for w in report["warnings"]] == ["small_split"]
    assert "1 section (fewer than 3)" in report["warnings"][0]["message"]
    assert report["test_change"]["sections"] == 1 and report["test_change"]["ci95"] is None


def test_the_sections_own_extrapolation_reaches_the_warnings(tuned: tuple) -> None:
    """Sections prepared with their horizon_outside_m: the report reads it itself; more
    than 10 % of the horizon points beyond the view fires extrapolated, less does not."""
    import dataclasses

    import numpy as np

    _, data = tuned

    def beyond(share: float) -> list:
        out = []
        for s in [*data.train, *data.test]:
            outside = np.zeros((s.steps, s.horizon_steps + 1))
            outside[:, : round(share * (s.horizon_steps + 1))] = 5.0  # metres beyond the view
            out.append(dataclasses.replace(s, horizon_outside_m=outside))
        return out

    for share, kinds in ((0.3, ["extrapolated"]), (0.05, [])):
        sections = beyond(share)
        moved = data._replace(train=sections[: len(data.train)], test=sections[len(data.train) :])
        assert [w.kind for w in report_warnings(warning_facts(moved))] == kinds
