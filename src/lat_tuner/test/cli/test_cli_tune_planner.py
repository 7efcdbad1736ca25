"""``tune --planner`` on its command line (lat_tuner.cli.tune_planner), without ROS: each
option reaches the code it names, the options of the CFP search are refused by name,
and --budget goes with --planner only. The end-to-end tuning of a real node is in
test_tune_planner_node.py."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from lat_sim.closed_loop.evaluation import Evaluation, SectionCost
from lat_sim.closed_loop.ride_limits import LIMIT_NAMES
from lat_sim.planners.spec import Scale, SearchParameter
from lat_tuner.cli import tune as tune_cli
from lat_tuner.cli import tune_planner
from lat_tuner.planner_tuning import PlannerSearch, Trial

BAGS = Path(__file__).resolve().parents[4] / "bags"


@pytest.fixture
def spies(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """Every stage of main_planner recorded, none run (no node, no search)."""
    seen: dict[str, Any] = {}

    def start_sessions(spec: Any, workers: int, settle_s: float, into: list[Any]) -> None:
        seen["sessions"] = (spec, workers, settle_s)

    def run_search(
        spec: Any,
        sessions: Any,
        train: Any,
        dcfp: Any,
        budget: int,
        seed: int,
        folder: Path,
        resume: bool = False,
        on_trial: Any = None,
        limits: Any = (),
    ) -> PlannerSearch:
        seen["search"] = {"spec": spec, "train": train, "dcfp": dcfp, "budget": budget,
                          "seed": seed, "folder": folder, "resume": resume,
                          "progress": on_trial, "limits": limits}  # fmt: skip
        space = [SearchParameter("gain", 0.1, 10.0, Scale.LOG, False, 1.0)]
        trials = [Trial(0, {"gain": 1.0}, 2.0, baseline=True), Trial(1, {"gain": 2.0}, 1.0)]
        if on_trial is not None:
            on_trial(trials[-1], 2, 2)
        return PlannerSearch(space, trials, {"gain": 1.0}, 0.1)

    def final_costs(sessions: Any, data: Any, dcfp: Any, baseline: Any, tuned: Any) -> Any:
        seen["final"] = (baseline, tuned, data)
        e = Evaluation(2.0, [SectionCost("s", 10, 2.0)], 0.0)
        f = Evaluation(1.0, [SectionCost("s", 10, 1.0)], 0.0)
        figures = {name: 0.1 for name in LIMIT_NAMES}
        return {"train": ((e, figures), (f, figures)), "test": None}

    def write(out: Path, spec: Any, search: Any, report: Any, plots: bool) -> None:
        seen["write"] = {"out": out, "plots": plots, "report": report}

    def load(paths: Any, test_fraction: Any, seed: int) -> Any:
        seen["load"] = (list(paths), test_fraction, seed)
        from lat_tuner.data import TuningData

        return TuningData([], [], "bags", "made", test_fraction)

    import lat_tuner.planner_report as report_module
    import lat_tuner.planner_tuning as tuning_module

    monkeypatch.setattr(tune_planner, "start_sessions", start_sessions)
    monkeypatch.setattr(tuning_module, "run_search", run_search)
    monkeypatch.setattr(tune_planner, "_final_costs", final_costs)
    monkeypatch.setattr(report_module, "write_planner_outputs", write)
    monkeypatch.setattr(tune_planner, "load_tuning_data", load)
    return seen


def _tune(tmp_path: Path, *extra: str) -> int:
    args = ["--planner", "pure_pursuit_example", "--data", str(BAGS / "comma2k19_example1"),
            "--dcfp", "A", "--budget", "2", "--out", str(tmp_path / "out"), *extra]  # fmt: skip
    return tune_cli.main(args)


def test_planner_spec_and_budget_reach_the_search(tmp_path: Path, spies: dict[str, Any]) -> None:
    assert _tune(tmp_path, "--quiet") == 0
    search = spies["search"]
    assert search["spec"].node == "pure_pursuit" and search["budget"] == 2
    assert search["folder"] == tmp_path / "out"
    assert search["dcfp"].w_lateral_offset == 14.9  # set A


@pytest.mark.parametrize(
    ("option", "key", "expected"),
    [
        (["--seed", "7"], ("search", "seed"), 7),
        (["--resume"], ("search", "resume"), True),
        (["--workers", "3"], ("sessions", 1), 3),
        (["--settle", "1.5"], ("sessions", 2), 1.5),
        (["--no-plots"], ("write", "plots"), False),
        (["--test-fraction", "0.3"], ("load", 1), 0.3),
        (["--seed", "4"], ("load", 2), 4),
        (["--limit", "lateral_jerk_rms=0.5"], ("search", "limits"), (("lateral_jerk_rms", 0.5),)),
    ],
)
def test_each_option_reaches_the_code_it_names(
    tmp_path: Path, spies: dict[str, Any], option: list[str], key: tuple[str, Any], expected: Any
) -> None:
    assert _tune(tmp_path, "--quiet", *option) == 0
    assert spies[key[0]][key[1]] == expected


def test_data_reaches_the_loader(tmp_path: Path, spies: dict[str, Any]) -> None:
    assert _tune(tmp_path, "--quiet") == 0
    assert spies["load"][0] == [BAGS / "comma2k19_example1"]


def test_quiet_leaves_out_the_progress_bar(
    tmp_path: Path, spies: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _tune(tmp_path) == 0
    assert "trial" in capsys.readouterr().err
    assert _tune(tmp_path, "--quiet") == 0
    assert "trial" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "option",
    [
        ["--backend", "ros"], ["--optimizer", "de"], ["--speed-bands", "40,80"],
        ["--validate-ros"], ["--maxiter", "3"], ["--popsize", "4"], ["--sigma0", "0.3"],
["--scheduler", "tcp://x:1"],
    ],
)  # fmt: skip
def test_the_cfp_search_options_are_refused_by_name(
    tmp_path: Path, spies: dict[str, Any], option: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stop:
        _tune(tmp_path, *option)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{option[0]} cannot go with --planner" in err
    assert "search" not in spies


def test_budget_needs_planner_and_planner_needs_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "o")
    with pytest.raises(SystemExit) as stop:
        tune_cli.main(["--data", "bags", "--dcfp", "A", "--out", out, "--budget", "3"])
    assert stop.value.code == 2 and "--budget goes with --planner" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        tune_cli.main(["--data", "bags", "--dcfp", "A", "--out", out, "--planner", "lat_planner"])
    assert stop.value.code == 2 and "--planner needs --budget" in capsys.readouterr().err


def test_a_bad_spec_is_one_line_per_problem(
    tmp_path: Path, spies: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_text("planner:\n  command: [x]\n  node: 9\n  inputs: {}\n  output: {}\n")
    with pytest.raises(SystemExit) as stop:
        tune_cli.main(["--planner", str(spec), "--data", "bags", "--dcfp", "A", "--budget",
                       "2", "--out", str(tmp_path / "o")])  # fmt: skip
    assert stop.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    # node, inputs.odometry, inputs.lane, output.topic, output.type
    assert len(lines) == 5 and all(line.startswith("lat_tuner tune: error: ") for line in lines)
    assert "search" not in spies


def test_the_report_names_the_node_and_its_parameters(
    tmp_path: Path, spies: dict[str, Any]
) -> None:
    assert _tune(tmp_path, "--quiet") == 0
    report = spies["write"]["report"]
    assert report["planner"]["node"] == "pure_pursuit"
    assert report["planner"]["parameters"][0] == {
        "name": "gain", "min": 0.1, "max": 10.0, "scale": "log", "type": "double",
        "default": 1.0, "tuned": 2.0,
    }  # fmt: skip
    assert report["costs"]["train"]["baseline"] == 2.0
    assert report["costs"]["train"]["tuned_planner"] == 1.0
    assert report["test_change"]["relative"] is None  # no test set
