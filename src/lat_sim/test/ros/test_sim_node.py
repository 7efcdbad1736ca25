"""The lock-step sim node against the installed planner (on loopback): the same
cost as the offline evaluator (design section 5, "ROS == offline", 1e-3 relative
in J), identical replays, a killed planner named by its step; and the node's
small helpers (parameters the data needs, centreline, recorder)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.synthetic import random_sections

pytestmark = pytest.mark.ros

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)
STEPS = 120  # rows per replay in the determinism and kill tests
ROS_EQUALS_OFFLINE_RTOL = 1e-3  # design section 5: ROS == offline, relative in J


@pytest.fixture(scope="module")
def sim_node():
    from lat_sim.ros import sim_node

    return sim_node


BAGS = Path(__file__).resolve().parents[4] / "bags"
# Measured here (whole bags, set A): ROS vs offline J 2.5e-5 (synthetic_highway),
# 2.2e-4 (udacity_hmb1), 2.0e-4 (comma2k19_example1): the planner projects the
# vehicle onto the estimate and reads the reference from its foot, offline uses the
# precomputed delta_d and the centreline point's foot (README, "ROS == offline").


@pytest.mark.slow
@pytest.mark.parametrize("bag", ["synthetic_highway", "udacity_hmb1", "comma2k19_example1"])
def test_replay_cost_equals_the_offline_evaluator(sim: object, sim_node, bag: str) -> None:
    from lat_sim.data.inputs import load_drive_sections

    sections = [s.first_rows(200) for s in load_drive_sections([BAGS / bag])[:2]]
    cfp = SET_A.as_planner_parameters()
    got = sim_node.replay(sim, sections, SET_A)
    want = evaluate_reference(sections, cfp, SET_A)
    assert [(s.name, s.steps) for s in got.sections] == [(s.name, s.steps) for s in want.sections]
    for g, w in zip(got.sections, want.sections, strict=True):
        assert g.cost == pytest.approx(w.cost, rel=ROS_EQUALS_OFFLINE_RTOL)
        assert g.cost != w.cost  # the geometric projection is really used, not delta_d


def test_sections_without_geometry_are_refused_in_one_line(sim: object, sim_node) -> None:
    sections = random_sections(71, 1, duration_s=(6.0, 6.0))
    with pytest.raises(sim_node.ReplayError, match=r"has no geometry .* replay the bag itself"):
        sim_node.replay(sim, sections, SET_A)


def test_the_vehicle_is_placed_off_the_centreline_by_d(sim_node, comma_section) -> None:
    geometry = comma_section.geometry
    state = np.array([0.4, float(comma_section.ref_true[5, 0]) + 0.01, 1e-3, 2e-5])
    motion, accel, arc, speeds = sim_node.vehicle_inputs(comma_section, 5, state)
    x, y, heading = geometry.centre_pose[5]
    left = np.array([-np.sin(heading), np.cos(heading)])
    np.testing.assert_allclose([motion.x_m, motion.y_m], np.array([x, y]) + 0.4 * left, atol=1e-12)
    assert motion.yaw_rad == state[1] and motion.stamp_ns == geometry.row_stamps[5]
    assert motion.yaw_rate_radps / motion.speed_mps == pytest.approx(1e-3, rel=1e-15)
    # kappa_dot = (alpha - a kappa) / v, as the planner reads it (frenet_state).
    kappa_dot = (accel.yaw_acceleration_radps2 - accel.longitudinal_mps2 * 1e-3) / speeds[0]
    assert kappa_dot == pytest.approx(2e-5, rel=1e-9)
    assert arc.shape == speeds.shape == (comma_section.horizon_steps + 1,)
    np.testing.assert_allclose(np.diff(arc), comma_section.v_plan[5] * comma_section.ts)
    assert speeds[-1] == geometry.v_plan_last[5]


def test_two_replays_are_identical(sim: object, comma_section: PreparedSection) -> None:
    # Determinism (design section 5): same data and parameters, identical results.
    first = sim.run_section(comma_section, max_steps=STEPS, first_retry_s=0.5)
    second = sim.run_section(comma_section, max_steps=STEPS, first_retry_s=0.5)
    assert first.trajectories.shape == (STEPS - 1, comma_section.horizon_steps + 1, 3)
    assert np.array_equal(first.trajectories, second.trajectories, equal_nan=True)
    assert np.array_equal(first.result.states, second.result.states)


def test_killed_planner_stops_the_replay_naming_the_step(
    default_params: Path, comma_section: PreparedSection, session_domain_id: int, sim_node
) -> None:
    import rclpy
    from lat_planner.ros.launch import start_planner

    # A domain of its own, so this planner never answers the shared one's steps.
    domain = session_domain_id + 103
    process = start_planner(default_params, domain_id=domain)
    context = sim_node.init_context(domain_id=domain)
    try:
        node = sim_node.SimNode(context=context)
        node.wait_for_planner(30.0)

        def kill_at_30(k: int, _m: int) -> None:
            if k == 30:
                process.popen.kill()
                process.popen.wait(10)

        with pytest.raises(sim_node.ReplayError, match=r"step 30 \(stamp \d+\.\d{9}\): no answer"):
            node.run_section(
                comma_section, timeout_s=1.5, max_steps=STEPS, on_step=kill_at_30, first_retry_s=0.5
            )
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.close()


def test_planner_parameters_are_the_sections_and_must_agree(sim_node) -> None:
    bounded = random_sections(72, 1, duration_s=(6.0, 6.0), u_bound=2e-3)
    free = random_sections(73, 1, duration_s=(6.0, 6.0))
    assert sim_node.planner_parameters_for(bounded) == {
        "horizon_steps": 30,
        "sample_time": 0.1,
        "u_min": -2e-3,
        "u_max": 2e-3,
    }
    with pytest.raises(sim_node.ReplayError, match="need different planner settings"):
        sim_node.planner_parameters_for(bounded + free)


def test_centreline_is_the_sections_true_centre_in_odom(sim_node, comma_section) -> None:
    path = sim_node.centreline_path(comma_section, 5)
    assert path.header.frame_id == "odom" and len(path.poses) == comma_section.steps
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
    np.testing.assert_array_equal(xy, comma_section.geometry.centre_pose[:, :2])


def test_recorder_writes_an_mcap_bag_once(tmp_path: Path, sim_node) -> None:
    from nav_msgs.msg import Path as PathMsg
    from rosbags.rosbag2 import Reader

    recorder = sim_node.Recorder()
    recorder.add("/lat_sim/centreline", "nav_msgs/msg/Path", 7, PathMsg())
    recorder.add_tf(8, 1.0, 2.0, 0.5)
    out = recorder.write(tmp_path / "bag")
    with Reader(out) as reader:
        assert [(c.topic, c.msgcount) for c in reader.connections] == [
            ("/lat_sim/centreline", 1),
            ("/tf", 1),
        ]
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        (conn, _, data), *_ = [m for m in reader.messages() if m[0].topic == "/tf"]
        transform = store.deserialize_cdr(data, conn.msgtype).transforms[0]
        assert (transform.header.frame_id, transform.child_frame_id) == ("odom", "base_link")
        assert transform.transform.translation.x == 1.0
    with pytest.raises(sim_node.ReplayError, match="exists already, not overwriting"):
        recorder.write(out)


def test_lane_messages_are_the_recorded_estimates_serialized_once(
    sim: object, sim_node, comma_section
) -> None:
    from lat_planner.ros.topics import encode_path
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import deserialize_message

    geometry = comma_section.geometry
    data = sim._lane_message(geometry, 3)
    assert sim._lane_message(geometry, 3) is data  # kept for the next replay of the section
    points = geometry.lane(3)
    want = encode_path(int(geometry.lane_stamps[3]), points[:, :2], points[:, 2])
    got = deserialize_message(data, PathMsg)
    assert got.header == want.header and got.poses == want.poses
