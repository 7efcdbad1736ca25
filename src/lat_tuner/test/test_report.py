"""What a tuning leaves behind: the params file, report.json's content, report.md."""

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from lat_planner.planner_parameters import PlannerParameters
from lat_planner.weights import CostFunctionParameters
from lat_sim.closed_loop.driving_dynamics import driving_dynamics, section_dynamics
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.simulation import ClosedLoopResult, simulate_section
from lat_sim.data.synthetic import random_sections
from lat_sim.output_files import OutputFolderError
from lat_tuner.backends.base import InProcessBackend
from lat_tuner.data import TuningData, fingerprint
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.report import (
    PLANNER_NODE,
    add_ros_validation,
    state_deviations,
    summarize,
    write_markdown,
    write_outputs,
    write_params_file,
)
from lat_tuner.search import CMAESSettings, DESettings
from lat_tuner.search.problem import scaled_like
from lat_tuner.tune import TuneResult, tune

from lat_tuner import report as report_module


@pytest.fixture(scope="module")
def report_data() -> tuple[list, list]:
    """Three training and two test sections with noisy lane estimates, shorter than
    ``small_data``: the report's reference (OSQP) closed loops, of both planners on every
    section, are most of these tests' time, and nothing here depends on the lengths."""
    sections = random_sections(11, 5, duration_s=(4.0, 6.0))
    return sections[:3], sections[3:]


@pytest.fixture(scope="module")
def tuned(report_data: tuple) -> tuple[TuneResult, TuningData]:
    train, test = report_data
    dcfp = paper_dcfp("C")
    settings = DESettings(seed=4, popsize=2, maxiter=3, tol=0.0)
    result = tune(train, dcfp, settings, InProcessBackend(train, dcfp))
    return result, TuningData(train, test, "memory", "given")


def test_the_params_file_loads_as_the_planners_parameters(
    tmp_path: Path, report_data: tuple
) -> None:
    cfp = CostFunctionParameters(2.0, 3e4, 5e5, 7e4, 9e3, 0.93)
    path = tmp_path / "tuned.yaml"
    write_params_file(path, cfp, report_data[0])
    loaded = yaml.safe_load(path.read_text())[PLANNER_NODE]["ros__parameters"]
    parameters = PlannerParameters(**loaded)  # validates every range
    assert parameters.cost_function_parameters() == cfp
    first = report_data[0][0]
    assert (parameters.horizon_steps, parameters.sample_time) == (first.horizon_steps, first.ts)


def test_state_deviations_are_mean_and_max_absolute_errors() -> None:
    desired = np.zeros((3, 4))
    states = np.array([[1.0, -2.0, 0.0, 0.5], [-3.0, 0.0, 0.0, 0.5], [2.0, 1.0, 0.0, -0.5]])
    runs = [
        ClosedLoopResult(states, np.zeros(2), desired),
        ClosedLoopResult(-states, np.zeros(2), desired),
    ]
    deviations = state_deviations(runs)
    assert deviations["d"] == {"mean_abs": 2.0, "max_abs": 3.0}
    assert deviations["theta"] == {"mean_abs": 1.0, "max_abs": 2.0}
    assert deviations["kappa"] == {"mean_abs": 0.0, "max_abs": 0.0}
    assert deviations["kappa_dot"]["mean_abs"] == 0.5


def test_the_summary_holds_the_costs_of_both_planners(tuned: tuple) -> None:
    result, data = tuned
    report = summarize(result, data)
    dcfp = result.dcfp
    tuned_cfp = scaled_like(result.tuned_cfp, dcfp)
    for label, sections in (("train", data.train), ("test", data.test)):
        costs = report["costs"][label]
        before = evaluate(sections, dcfp.as_planner_parameters(decay=1.0), dcfp, "fast").total_cost
        after = evaluate(sections, tuned_cfp, dcfp, "fast").total_cost
        assert (costs["dcfp_planner"], costs["tuned_planner"]) == (before, after)
        assert costs["relative_change"] == pytest.approx((after - before) / before, rel=1e-12)
    # The tuned planner's train cost is what the search found (fast == search's cost).
    assert report["costs"]["train"]["tuned_planner"] == pytest.approx(result.outcome.cost, rel=1e-9)
    assert report["seed"] == 4 and report["optimizer"]["settings"]["popsize"] == 2
    assert report["optimizer"]["generations"] == len(report["history"]) == 3
    assert report["data"]["train_fingerprint"] == fingerprint(data.train)
    assert report["data"]["test_fingerprint"] == fingerprint(data.test)
    assert report["tuned_cfp"]["w_curvature_accel"] == pytest.approx(dcfp.w_curvature_accel)
    json.dumps(report)  # all of it is JSON


@pytest.fixture(scope="module")
def written_without_plots(
    tmp_path_factory: pytest.TempPathFactory, tuned: tuple
) -> tuple[Path, dict]:
    result, data = tuned
    out = tmp_path_factory.mktemp("report_without_plots")
    return out, write_outputs(out, result, data, plots=False)


def test_the_outputs_are_written_and_the_markdown_tells_the_run(
    tmp_path: Path, written_without_plots: tuple
) -> None:
    out, report = written_without_plots
    assert json.loads((out / "report.json").read_text()) == json.loads(json.dumps(report))
    assert set(report["deviations"]) == {"dcfp_planner", "tuned_planner"}
    text = (out / "report.md").read_text()
    assert text.startswith("# Tuning report")
    assert "## Closed-loop cost J" in text and "## Deviation from the desired states" in text
    assert "3 generations, 40 candidate evaluations" in text and "seed 4" in text
    write_markdown(tmp_path / "again.md", report)
    assert (tmp_path / "again.md").read_text() == text


DYNAMICS_FIELDS = {
    "rows",
    "duration_s",
    "lateral_acceleration_mps2",
    "lateral_jerk_mps3",
    "peak_abs_lateral_offset_m",
    "time_outside_offset_s",
    "offset_limit_m",
}
SIGNAL_FIELDS = {
    "rms", "p95_abs", "error_rms", "error_p95_abs", "desired_rms", "desired_p95_abs", "peak_abs"
}  # fmt: skip


def flat(figures: dict, prefix: str = "") -> dict[str, object]:
    """A nested report block as one level of ``a.b.c`` keys (for pytest.approx)."""
    out: dict[str, object] = {}
    for key, value in figures.items():
        if isinstance(value, dict):
            out.update(flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory, tuned: tuple) -> tuple[Path, dict]:
    result, data = tuned
    out = tmp_path_factory.mktemp("report")
    return out, write_outputs(out, result, data, plots=True)


def test_the_report_carries_the_driving_dynamics_of_both_planners_on_train_and_test(
    written: tuple, tuned: tuple
) -> None:
    out, report = written
    result, data = tuned
    dynamics = json.loads((out / "report.json").read_text())["driving_dynamics"]
    assert dynamics["definitions"]["offset_limit_m"] == 0.3
    cfps = {
        "dcfp_planner": result.dcfp.as_planner_parameters(decay=1.0),
        "tuned_planner": scaled_like(result.tuned_cfp, result.dcfp),
    }
    for split, sections in (("train", data.train), ("test", data.test)):
        figures = dynamics[split]
        assert [s["name"] for s in figures["sections"]] == [s.name for s in sections]
        for planner, cfp in cfps.items():
            got = figures[planner]
            assert set(got) == DYNAMICS_FIELDS
            assert set(got["lateral_acceleration_mps2"]) == SIGNAL_FIELDS
            assert set(got["lateral_jerk_mps3"]) == SIGNAL_FIELDS
            # The same closed loop (here with OSQP, the report's with the structured
            # solver: plans equal to 1e-9), the same figures, computed independently.
            drives = [section_dynamics(s, simulate_section(s, cfp)) for s in sections]
            expected = json.loads(json.dumps(driving_dynamics(drives).as_json()))
            assert flat(got) == pytest.approx(flat(expected), rel=1e-9, abs=1e-12)
            assert got["rows"] == sum(s.steps - 1 for s in sections)
            assert got["duration_s"] == pytest.approx(report["data"][f"{split}_duration_s"])
            first = figures["sections"][0][planner]
            expected = json.loads(json.dumps(driving_dynamics(drives[:1]).as_json()))
            assert flat(first) == pytest.approx(flat(expected), rel=1e-9, abs=1e-12)
    # The planners drive differently; the desired drive is the same for both.
    a, b = dynamics["test"]["dcfp_planner"], dynamics["test"]["tuned_planner"]
    assert a["lateral_jerk_mps3"]["rms"] != b["lateral_jerk_mps3"]["rms"]
    assert a["lateral_jerk_mps3"]["desired_rms"] == b["lateral_jerk_mps3"]["desired_rms"]


def test_the_markdown_gives_the_driving_dynamics_and_the_plot(written: tuple, tuned: tuple) -> None:
    out, report = written
    text = (out / "report.md").read_text()
    section = text[text.index("## Driving dynamics") : text.index("## Run")]
    for label in ("a_lat RMS", "a_lat error p95 abs", "j_lat p95 abs", "j_lat error RMS"):
        assert section.count(f"| {label}, ") == 2  # train and test
    assert section.count("| peak abs lateral offset, m |") == 2
    assert section.count("| time outside +-0.3 m, s |") == 2
    tuned_p95 = report["driving_dynamics"]["test"]["tuned_planner"]["lateral_jerk_mps3"]["p95_abs"]
    assert f"| {tuned_p95:.4g} |" in section
    longest = max(tuned[1].test, key=lambda s: s.steps).name
    assert report["driving_dynamics"]["plot"] == {
        "file": "driving_dynamics.png",
        "split": "test",
        "section": longest,
    }
    assert (out / "driving_dynamics.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "![driving_dynamics.png](driving_dynamics.png)" in text


def test_without_a_test_set_the_longest_train_section_is_plotted_and_the_report_says_so(
    tmp_path: Path, tuned: tuple
) -> None:
    result, data = tuned
    report = write_outputs(tmp_path, result, data._replace(test=[]), plots=True)
    dynamics = report["driving_dynamics"]
    assert dynamics["test"] is None and set(dynamics["train"]["tuned_planner"]) == DYNAMICS_FIELDS
    longest = max(data.train, key=lambda s: s.steps).name
    assert dynamics["plot"] == {
        "file": "driving_dynamics.png",
        "split": "train",
        "section": longest,
    }
    assert report["plots"] == ["driving_dynamics.png"] and "deviations" not in report
    text = (tmp_path / "report.md").read_text()
    assert "- test: no test set (--test-fraction 0)" in text
    assert "(no test set: the longest train section)" in text
    assert (tmp_path / "driving_dynamics.png").is_file()


def test_a_ros_validation_keeps_the_driving_dynamics(tmp_path: Path, written: tuple) -> None:
    _, report = written
    validation = {
        "node": "/lat_planner",
        "sections": 2,
        "steps": 10,
        "ros_cost": 1.0,
        "offline_cost": 1.0,
        "relative_difference": 0.0,
        "contract_rtol": 1e-3,
    }
    add_ros_validation(tmp_path, dict(report), validation)
    again = json.loads((tmp_path / "report.json").read_text())
    assert again["driving_dynamics"] == json.loads(json.dumps(report["driving_dynamics"]))
    text = (tmp_path / "report.md").read_text()
    assert "## Driving dynamics" in text and "## Validation through a planner node" in text


def test_the_report_names_the_optimizer_and_its_evaluations(
    tmp_path: Path, tuned: tuple, written_without_plots: tuple
) -> None:
    _, data = tuned
    _, de = written_without_plots  # write_outputs of the DE tuning
    assert de["optimizer"]["name"] == "de" and de["optimizer"]["evaluations"] == 40
    assert de["optimizer"]["method"].startswith("differential evolution")
    train = data.train
    dcfp = paper_dcfp("C")
    settings = CMAESSettings(seed=4, popsize=1, maxiter=2, tol=0.0)
    cmaes = tune(train, dcfp, settings, InProcessBackend(train, dcfp))
    report = write_outputs(tmp_path / "cmaes", cmaes, data, plots=False)
    assert report["optimizer"]["name"] == "cmaes" and report["optimizer"]["evaluations"] == 10
    assert report["optimizer"]["method"].startswith("CMA-ES")
    assert report["optimizer"]["settings"]["sigma0"] == settings.sigma0
    assert [g["evaluations"] for g in report["history"]] == [5, 10]
    text = (tmp_path / "cmaes" / "report.md").read_text()
    assert "cmaes: 2 generations, 10 candidate evaluations" in text


def test_the_outputs_are_one_set_a_failure_leaves_the_old_one_byte_for_byte(
    tmp_path: Path, tuned: tuple, monkeypatch: pytest.MonkeyPatch
) -> None:
    """tuned.yaml, the plots, report.json and report.md replace the last set together
    (lat_sim.output_files.file_set): a full disk at report.md, the last file, leaves every
    file of the set before as it was; a new set drops the old set's plots it lacks."""
    result, data = tuned
    first = write_outputs(tmp_path, result, data, plots=True)
    (tmp_path / "checkpoint.npz").write_bytes(b"not the report's")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert len(first["plots"]) == 2 and set(first["plots"]) <= set(before)

    def full_disk(path: Path, report: dict) -> None:
        raise OutputFolderError(f"cannot write {path}: {os.strerror(errno.ENOSPC)}")

    with monkeypatch.context() as patch:
        patch.setattr(report_module, "write_markdown", full_disk)
        with pytest.raises(OSError, match=rf"^cannot write {tmp_path}/report\.md: No space"):
            write_outputs(tmp_path, result, data._replace(test=[]), plots=True)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    again = write_outputs(tmp_path, result, data._replace(test=[]), plots=True)
    assert again["plots"] == ["driving_dynamics.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["checkpoint.npz", "driving_dynamics.png", "report.json", "report.md", "tuned.yaml"]
    )  # the old test-section plot went with its set; nothing staged is left
