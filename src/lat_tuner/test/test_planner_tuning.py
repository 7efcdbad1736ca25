"""The search over a planner node's parameters (lat_tuner.planner_tuning) with workers
that need no ROS: the baseline first, budget + 1 trials, the same trials for the same
seed and workers, failed candidates recorded with their reason, three crashes in a row
stop it, and a resume after a kill keeps every trial told."""

from __future__ import annotations

import math
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluation import Evaluation, SectionCost
from lat_sim.closed_loop.ride_limits import LIMIT_NAMES, RideLimit
from lat_sim.planners.converters import is_known_output_type
from lat_sim.planners.failures import CandidateFailedError, NodeCrashedError
from lat_sim.planners.spec import DeclaredParameter, ParameterKind, parse_spec, search_space
from lat_tuner.errors import TunerError
from lat_tuner.planner_tuning import JOURNAL, distributions, open_study, run_search

DCFP = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)
SECTIONS = [SimpleNamespace(name="a", steps=100), SimpleNamespace(name="b", steps=50)]
SPEC = parse_spec(
    {
        "planner": {
            "command": ["my_planner"],
            "node": "fake",
            "inputs": {"odometry": "odom", "lane": "lane"},
            "output": {"topic": "cmd", "type": "geometry_msgs/msg/TwistStamped"},
            "parameters": {"gain": {"min": 0.1, "max": 10.0, "scale": "log"}, "points": {}},
        }
    },
    "fake.yaml",
    is_known_output_type,
)


class FakeWorker:
    """J = (log10 gain - 0.5)^2 + (points - 3)^2 / 10 + 1 per section; ``fail`` decides."""

    def __init__(self, fail: Any = None, state: list[float] | None = None) -> None:
        self.spec = SPEC
        self.fail = fail
        self.calls: list[dict[str, Any]] = []
        self.lock = threading.Lock()

    def declared_parameters(self) -> dict[str, DeclaredParameter]:
        return {
            "gain": DeclaredParameter("gain", ParameterKind.DOUBLE, 1.0),
            "points": DeclaredParameter("points", ParameterKind.INTEGER, 1, 1.0, 5.0),
        }

    def state_warning(self, sections: Any, dcfp: Any) -> str | None:
        return None

    def evaluate_with_figures(
        self, sections: Any, dcfp: Any, values: Any = None
    ) -> tuple[Evaluation, dict[str, float]]:
        """J, and each figure ``gain`` times its place (lateral_jerk_rms = 3 gain)."""
        evaluation = self.evaluate(sections, dcfp, values)
        gain = dict(values or {"gain": 1.0})["gain"]
        return evaluation, {name: gain * (i + 1) for i, name in enumerate(LIMIT_NAMES)}

    def evaluate(self, sections: Any, dcfp: Any, values: Any = None) -> Evaluation:
        values = dict(values or {"gain": 1.0, "points": 1})
        with self.lock:
            self.calls.append(values)
        if self.fail is not None:
            self.fail(values)
        j = (math.log10(values["gain"]) - 0.5) ** 2 + (values["points"] - 3) ** 2 / 10
        costs = [SectionCost(s.name, s.steps, j + 1.0) for s in sections]
        return Evaluation(sum(c.cost for c in costs), costs, 0.0)


def test_the_baseline_comes_first_then_budget_trials_in_the_box(tmp_path: Path) -> None:
    worker = FakeWorker()
    seen: list[tuple[int, int]] = []
    search = run_search(
        SPEC, [worker], SECTIONS, DCFP, 12, 3, tmp_path,
        on_trial=lambda t, done, total: seen.append((done, total)),
    )  # fmt: skip
    assert len(search.trials) == 13 and seen[-1] == (13, 13)
    baseline = search.trials[0]
    assert baseline.baseline and baseline.values == {"gain": 1.0, "points": 1}
    assert search.baseline is baseline and search.best.cost <= baseline.cost  # type: ignore[operator]  # set: done
    for trial in search.trials:
        assert 0.1 <= trial.values["gain"] <= 10.0
        assert isinstance(trial.values["points"], int) and 1 <= trial.values["points"] <= 5
        assert len(trial.section_costs) == 2
    assert (tmp_path / JOURNAL).is_file()


def test_the_same_seed_and_workers_give_the_same_trials(tmp_path: Path) -> None:
    runs = []
    for name in ("one", "two"):
        search = run_search(
            SPEC, [FakeWorker(), FakeWorker()], SECTIONS, DCFP, 8, 5, tmp_path / name
        )
        runs.append([(t.values, t.cost) for t in search.trials])
    assert runs[0] == runs[1]
    other = run_search(SPEC, [FakeWorker(), FakeWorker()], SECTIONS, DCFP, 8, 6, tmp_path / "x")
    assert [(t.values, t.cost) for t in other.trials] != runs[0]


def test_workers_share_each_batch(tmp_path: Path) -> None:
    workers = [FakeWorker(), FakeWorker()]
    run_search(SPEC, workers, SECTIONS, DCFP, 5, 1, tmp_path)
    # 6 trials, 3 on each worker
    assert len(workers[0].calls) == 3 and len(workers[1].calls) == 3


def test_a_failed_candidate_counts_and_keeps_its_reason(tmp_path: Path) -> None:
    def refuse_large(values: dict[str, Any]) -> None:
        if values["gain"] > 3.0:
            raise CandidateFailedError("node fake refused gain: too large")

    search = run_search(SPEC, [FakeWorker(refuse_large)], SECTIONS, DCFP, 15, 2, tmp_path)
    failed = [t for t in search.trials if t.cost is None]
    assert failed and all(t.error == "node fake refused gain: too large" for t in failed)
    assert len(search.trials) == 16


def test_three_crashes_in_a_row_stop_the_run_and_resume_continues(tmp_path: Path) -> None:
    crashing = {"on": True}

    def crash(values: dict[str, Any]) -> None:
        if crashing["on"] and values != {"gain": 1.0, "points": 1}:
            raise NodeCrashedError("the planner node's process ended (exit 3)")

    with pytest.raises(TunerError, match=r"crashed on 3 candidates in a row.*--resume"):
        run_search(SPEC, [FakeWorker(crash)], SECTIONS, DCFP, 10, 2, tmp_path)
    crashing["on"] = False
    search = run_search(SPEC, [FakeWorker(crash)], SECTIONS, DCFP, 10, 2, tmp_path, resume=True)
    assert len(search.trials) == 11
    assert [t.error for t in search.trials[1:4]] == [
        "the planner node's process ended (exit 3)"
    ] * 3
    assert all(t.cost is not None for t in search.trials[4:])


def test_a_journal_is_refused_without_resume_and_required_with_it(tmp_path: Path) -> None:
    run_search(SPEC, [FakeWorker()], SECTIONS, DCFP, 2, 1, tmp_path)
    with pytest.raises(TunerError, match="continue it with --resume"):
        open_study(tmp_path, 1, resume=False)
    with pytest.raises(TunerError, match="is not there"):
        open_study(tmp_path / "none", 1, resume=True)


def test_trials_in_flight_when_killed_are_marked_failed_on_resume(tmp_path: Path) -> None:
    study = open_study(tmp_path, 1, resume=False)
    space = distributions(search_space(SPEC, FakeWorker().declared_parameters()))
    study.ask(space)  # asked, never told: a kill -9 mid-candidate
    resumed = open_study(tmp_path, 1, resume=True)
    (trial,) = resumed.trials
    assert trial.state.name == "FAIL" and trial.user_attrs["error"].startswith("in flight")


def test_defaults_outside_the_ranges_are_refused(tmp_path: Path) -> None:
    worker = FakeWorker()
    worker.declared_parameters = lambda: {  # type: ignore[method-assign]  # a node's other defaults
        "gain": DeclaredParameter("gain", ParameterKind.DOUBLE, 50.0),
        "points": DeclaredParameter("points", ParameterKind.INTEGER, 1, 1.0, 5.0),
    }
    with pytest.raises(TunerError, match=r"defaults are outside the spec's ranges: gain=50\.0"):
        run_search(SPEC, [worker], SECTIONS, DCFP, 2, 1, tmp_path)


def test_limits_rank_the_candidates_that_hold_them_first(tmp_path: Path) -> None:
    # J is lowest at gain 10**0.5 = 3.16; lateral_jerk_rms = 3 gain <= 3 holds for gain <= 1
    limit = RideLimit("lateral_jerk_rms", 3.0)
    search = run_search(SPEC, [FakeWorker()], SECTIONS, DCFP, 15, 2, tmp_path, limits=[limit])
    best = search.best
    assert search.limits_held and best.violation == 0.0 and best.values["gain"] <= 1.0
    held = [t.cost for t in search.trials if t.violation == 0.0 and t.cost is not None]
    assert best.cost == min(held)
    broken = [t for t in search.trials if t.violation]
    assert broken and all(t.figures["lateral_jerk_rms"] > 3.0 for t in broken)


def test_no_candidate_holding_the_limits_gives_the_least_violation(tmp_path: Path) -> None:
    limit = RideLimit("lateral_jerk_rms", 0.01)  # 3 gain >= 0.3 always
    search = run_search(SPEC, [FakeWorker()], SECTIONS, DCFP, 6, 2, tmp_path, limits=[limit])
    assert not search.limits_held
    violations = [t.violation for t in search.trials if t.violation is not None]
    assert search.best.violation == min(violations) > 0
