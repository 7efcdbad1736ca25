"""``lat_sim play`` as a library (lat_sim.ros.play.PlayNode) against the installed
planner in a namespace: a raw bag's own odometry and lane models, open loop,
get a plan at (nearly) every Ts step, of the planner's horizon, finite but for the
last point's input; two plays are identical (design section 5, determinism); the
longitudinal plan from the recorded speeds, by hand."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]
COMMA_BAG = ROOT / "bags" / "comma2k19_example1"
NAMESPACE = "/play_test"
NAMESPACE_20 = "/play_test20"
TS = 0.1
STEPS = 300  # steps of the coverage test (30 s of the drive)
DETERMINISM_STEPS = 100
PLANNED_FRACTION = 0.95


@pytest.fixture(scope="module")
def play():
    pytest.importorskip("rclpy")
    from lat_sim.ros import play

    return play


@pytest.fixture(scope="module")
def planners(session_domain_id: int) -> Iterator[dict[str, object]]:
    """The installed planner with its defaults (N = 30) and one with N = 20, each in a
    namespace of its own on the session's domain; started together."""
    pytest.importorskip("rclpy")
    from lat_planner.ros.launch import start_planner

    started = {
        NAMESPACE: start_planner(namespace=NAMESPACE, domain_id=session_domain_id),
        NAMESPACE_20: start_planner(
            namespace=NAMESPACE_20, parameters={"horizon_steps": "20"}, domain_id=session_domain_id
        ),
    }
    yield started
    for process in started.values():
        process.close()


@pytest.fixture(scope="module")
def players(play, planners: dict[str, object], session_domain_id: int) -> Iterator[dict]:
    """A PlayNode in each planner's namespace, connected to it."""
    import rclpy
    from lat_sim.ros import sim_node

    context = sim_node.init_context(domain_id=session_domain_id)
    nodes = {}
    try:
        for namespace, process in planners.items():
            node = play.PlayNode(context=context, namespace=namespace)
            nodes[namespace] = node
            try:
                node.wait_for_planner(30.0)
            except sim_node.ReplayError as err:
                pytest.fail(f"{err}; planner: {process.poll()} {process.exit_reason()}")
        yield nodes
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def check_trajectories(result, horizon_steps: int) -> None:
    assert len(result.trajectories) == result.planned
    stamps = np.array(sorted(result.trajectories))
    assert np.all(np.diff(stamps) > 0)
    for stamp, curvature in result.trajectories.items():
        assert curvature.shape == (horizon_steps + 1, 3), stamp
        assert np.isfinite(curvature[:, :2]).all() and np.isfinite(curvature[:-1, 2]).all(), stamp
        assert np.isnan(curvature[-1, 2]), stamp  # the last point has a state, no input


@pytest.mark.slow
def test_play_plans_nearly_every_step(players: dict) -> None:
    result = players[NAMESPACE].play(COMMA_BAG, 30, TS, max_steps=STEPS)
    assert result.steps == STEPS
    assert result.planned + sum(result.skipped.values()) == STEPS
    assert result.planned >= PLANNED_FRACTION * STEPS, result.skipped
    check_trajectories(result, 30)
    summary = result.as_json()
    assert summary == {
        "steps": STEPS,
        "planned": result.planned,
        "planned_fraction": result.planned / STEPS,
        "skipped": result.skipped,
    }
    # One step every Ts of the drive: the stamps are the newest odometry at each grid time.
    stamps = np.array(sorted(result.trajectories)) * 1e-9
    assert np.median(np.diff(stamps)) == pytest.approx(TS, abs=0.02)


@pytest.mark.slow
def test_a_planner_with_horizon_20_answers_a_play_for_20(players: dict) -> None:
    result = players[NAMESPACE_20].play(COMMA_BAG, 20, TS, max_steps=50)
    assert result.steps == 50
    assert result.planned >= PLANNED_FRACTION * 50, result.skipped
    check_trajectories(result, 20)


@pytest.mark.slow
def test_two_plays_are_identical(players: dict) -> None:
    # design section 5, determinism. The second play starts before the first one's last
    # plan, so the planner's previous plan cannot reach into it (kappa_dot from none).
    first = players[NAMESPACE].play(COMMA_BAG, 30, TS, max_steps=DETERMINISM_STEPS)
    second = players[NAMESPACE].play(COMMA_BAG, 30, TS, max_steps=DETERMINISM_STEPS)
    assert (first.steps, first.planned, first.skipped) == (
        second.steps,
        second.planned,
        second.skipped,
    )
    assert first.planned >= PLANNED_FRACTION * DETERMINISM_STEPS
    assert first.trajectories.keys() == second.trajectories.keys()
    for stamp, curvature in first.trajectories.items():
        assert np.array_equal(curvature, second.trajectories[stamp], equal_nan=True), stamp


def drive(stamps_ns: list[int], speeds_mps: list[float]):
    from lat_sim.data.bag_types import OdometryTrack, RawDrive

    zeros = np.zeros(len(stamps_ns))
    track = OdometryTrack(
        np.array(stamps_ns, dtype=np.int64), zeros, zeros, zeros, np.array(speeds_mps), zeros
    )
    return RawDrive(track)


def test_planned_speeds_follow_the_recorded_future_by_hand(play) -> None:
    # Odometry at 0, 1, 2 s with 10, 20, 16 m/s: linear between, held after the last.
    recorded = drive([0, 1_000_000_000, 2_000_000_000], [10.0, 20.0, 16.0])
    arc, speeds = play.planned_speeds(recorded, 500_000_000, 4, 0.5)
    # t = 0.5, 1.0, 1.5, 2.0, 2.5 s
    np.testing.assert_allclose(speeds, [15.0, 20.0, 18.0, 16.0, 16.0], rtol=1e-15)
    # s_tau = sum of v_j Ts for j < tau: 0, 7.5, 7.5 + 10, 17.5 + 9, 26.5 + 8
    np.testing.assert_allclose(arc, [0.0, 7.5, 17.5, 26.5, 34.5], rtol=1e-15)


def test_planned_speeds_at_bag_scale_stamps(play) -> None:
    # The same drive 1.5e9 s after the epoch, as the bags' stamps are.
    t0 = 1_533_214_408_547_498_000
    recorded = drive([t0, t0 + 1_000_000_000, t0 + 2_000_000_000], [10.0, 20.0, 16.0])
    arc, speeds = play.planned_speeds(recorded, t0 + 500_000_000, 4, 0.5)
    # Stamps are converted to float64 (256 ns resolution at 1.5e18 ns): 1e-6 relative.
    np.testing.assert_allclose(speeds, [15.0, 20.0, 18.0, 16.0, 16.0], rtol=1e-6)
    np.testing.assert_allclose(arc, [0.0, 7.5, 17.5, 26.5, 34.5], rtol=1e-6)
    assert arc.shape == speeds.shape == (5,)


def test_a_planner_waiting_for_accel_is_refused_with_the_reason(play, planner: object) -> None:
    """The session's planner runs with wait_for_accel true (for lock-step replays); a raw
    bag has no accel, so play says so at once instead of timing out at every step."""
    import rclpy
    from lat_sim.ros import sim_node

    context = sim_node.init_context()
    try:
        node = play.PlayNode(context=context)
        node.wait_for_planner(30.0)
        with pytest.raises(
            sim_node.ReplayError, match=r"wait_for_accel true.*wait_for_accel:=false"
        ):
            node.play(COMMA_BAG, 30, TS, max_steps=3)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
