"""The lock-step replay benchmark (lat_sim.bench.ros_replay): a planner of its
own, a few steps of a sample bag, the metric ``lat_tuner bench`` reads."""

from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

BAG = Path(__file__).resolve().parents[4] / "bags" / "comma2k19_example1"


def test_replay_figures_of_a_few_steps(
    monkeypatch: pytest.MonkeyPatch, session_domain_id: int
) -> None:
    from lat_sim.bench.ros_replay import replay_figures

    # A domain of its own: the session's planner must not answer this replay too.
    monkeypatch.setenv("ROS_DOMAIN_ID", str(session_domain_id + 106))
    rows = {metric: (value, unit) for metric, value, unit in replay_figures(BAG, max_steps=11)}
    assert rows["ros_replay_steps"] == (10.0, "steps")
    assert rows["ros_replay_steps_per_s"][0] > 0 and rows["ros_replay_steps_per_s"][1] == "steps/s"


def test_stage_figures_time_both_processes(
    monkeypatch: pytest.MonkeyPatch, session_domain_id: int
) -> None:
    from lat_sim.bench.ros_replay import derived_rows, stage_figures, stage_rows

    monkeypatch.setenv("ROS_DOMAIN_ID", str(session_domain_id + 106))
    figures = stage_figures(BAG, qp_solver="riccati", max_steps=11)
    assert figures["steps"] == 10
    rows = {(process, name): (calls, ms) for process, name, calls, ms in stage_rows(figures)}
    # Per step about one planning cycle: more where the sim sent a step again (the planner
    # had planned it before the step's lane estimate or accel arrived), and the planner's
    # figures are read while its last cycle may still be counting (seen: 10 of 11).
    for stage in ("planning cycle", "planning_problem", "QP solve", "serialise trajectory"):
        calls, ms = rows[("planner", stage)]
        assert 0.5 <= calls <= 3.0 and ms > 0, stage
    assert rows[("sim", "step (plan)")][0] == 1.0
    assert rows[("sim", "publish (rclpy, DDS write)")][0] >= 3.0  # odom, accel, plan (+ lane)
    derived = dict(derived_rows(figures))
    # Wall time and busy time come from two processes' clocks: both measured, no order.
    assert derived["step, wall time"] > 0 and derived["planner: busy (all its callbacks)"] > 0


def test_the_floor_is_a_ping_pong_of_the_same_types(
    monkeypatch: pytest.MonkeyPatch, session_domain_id: int
) -> None:
    from lat_sim.bench.ros_replay import floor_figures

    monkeypatch.setenv("ROS_DOMAIN_ID", str(session_domain_id + 106))
    rows = floor_figures(modes=("raw",), executors=("events",), rounds=50)
    assert [(name, unit) for name, _, unit in rows] == [
        ("ros_floor_round_trips_per_s_raw_events", "1/s")
    ]
    assert rows[0][1] > 0


def test_its_executor_names_are_the_nodes() -> None:
    from lat_planner.ros import runtime
    from lat_sim.bench import ros_replay

    assert set(ros_replay.EXECUTORS) == set(runtime.EXECUTORS)  # kept apart: no rclpy import
