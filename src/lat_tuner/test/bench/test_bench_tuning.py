"""lat_tuner bench: the paper-size data and the tuning figure (through the tuning API)."""

from pathlib import Path

import pytest
from lat_tuner.bench import tuning
from lat_tuner.search import DESettings


def test_paper_size_sections_are_795_s_of_20_to_60_s_sections() -> None:
    sections = tuning.paper_size_sections(1)
    durations = [(s.steps - 1) * s.ts for s in sections]
    assert tuning.PAPER_TRAIN_S <= sum(durations) < tuning.PAPER_TRAIN_S + 60.0
    assert all(19.9 <= d <= 60.1 for d in durations)
    again = tuning.paper_size_sections(1)
    assert [s.name for s in again] == [s.name for s in sections]


def test_the_tuning_figure_times_a_tuning(
    monkeypatch: pytest.MonkeyPatch, small_data: tuple
) -> None:
    seen: list[DESettings] = []

    def small_settings(**fields: object) -> DESettings:
        settings = DESettings(**{**fields, "maxiter": 2, "popsize": 1})  # type: ignore[arg-type]  # mypy cannot count ** of a dict
        seen.append(settings)
        return settings

    monkeypatch.setattr(tuning, "paper_size_sections", lambda multiple: small_data[0])
    monkeypatch.setattr(tuning, "DESettings", small_settings)
    figures = {name: (value, unit) for name, value, unit in tuning.tune_figures()}
    assert seen == [DESettings(seed=1, maxiter=2, popsize=1)]
    assert figures["tune_paper_size_generations"] == (2.0, "")
    assert figures["tune_paper_size_evaluations"] == (15.0, "candidates")
    wall, unit = figures["tune_paper_size_wall_s"]
    assert wall > 0 and unit == "s"


def test_memory_figures_are_named_as_the_design_says() -> None:
    names = [name for name, _, _ in tuning.memory_figures()]
    assert names == ["peak_memory_mib", "peak_memory_children_mib"]


def test_the_ros_replay_is_reported_for_both_solvers(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("lat_sim.bench.ros_replay")
    from lat_sim.bench import ros_replay

    calls: list[tuple[str, str]] = []

    def fake(qp_solver: str = "osqp", suffix: str = "", **_: object) -> list:
        calls.append((qp_solver, suffix))
        return [(f"ros_replay_steps_per_s{suffix}", 1.0, "steps/s")]

    monkeypatch.setattr(ros_replay, "replay_figures", fake)
    names = [name for name, _, _ in tuning.ros_figures()]
    assert calls == [("osqp", ""), ("riccati", "_riccati")]
    assert names == ["ros_replay_steps_per_s", "ros_replay_steps_per_s_riccati"]


def test_the_ros_backend_figure_replays_sections_with_geometry(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from lat_tuner.backends import ros_pairs

    seen: list[list] = []

    class FakeBackend:
        def __init__(self, sections: list, dcfp: object, workers: int) -> None:
            seen.append(list(sections))
            self.steps_per_candidate = sum(s.steps - 1 for s in sections)

        def costs(self, rows: object) -> None:
            pass

        def close(self) -> None:
            pass

    monkeypatch.setattr(ros_pairs, "RosBackend", FakeBackend)
    monkeypatch.chdir(Path(__file__).resolve().parents[4])  # the bag path is the workspace's
    figures = {name: value for name, value, _ in tuning.ros_backend_figures()}
    assert len(seen) == 2 and all(s.geometry is not None for s in seen[0])
    assert [s.steps - 1 for s in seen[0]] == [70, 70]
    assert set(figures) == {
        "ros_backend_replays_per_s_1pair",
        "ros_backend_steps_per_s_1pair",
        "ros_backend_replays_per_s_2pairs",
        "ros_backend_steps_per_s_2pairs",
    }
