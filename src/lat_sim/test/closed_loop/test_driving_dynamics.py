"""Driving dynamics of a closed loop (lat_sim.closed_loop.driving_dynamics): the formulas
on hand-computed drives, the rows they cover, the pooled statistics, and the recipe the
README gives for recomputing them from what a ROS replay publishes."""

import math

import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.driving_dynamics import (
    OFFSET_LIMIT_M,
    SectionDynamics,
    driving_dynamics,
    lateral_acceleration,
    lateral_jerk,
    longitudinal_acceleration,
    p95_abs,
    rms,
    section_dynamics,
    time_outside,
)
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult, simulate_section
from lat_sim.data.synthetic import Road, SpeedProfile, synthetic_section

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


def constant_section(speeds: np.ndarray, kappa: float, kappa_dot: float = 0.0) -> PreparedSection:
    """A section of len(speeds) rows with a true reference of constant kappa, kappa_dot."""
    m = speeds.shape[0]
    return PreparedSection(
        name="hand",
        t=10.0 + 0.1 * np.arange(m),
        v_plan=np.repeat(speeds[:, None], 3, axis=1),
        ref_plan=np.zeros((m, 4, 3)),
        delta_d=np.zeros(m),
        v_sim=speeds,
        ref_true=np.column_stack([np.zeros(m), np.full(m, kappa), np.full(m, kappa_dot)]),
        x0=np.zeros(4),
        ts=0.1,
        u_min=-np.inf,
        u_max=np.inf,
    )


def run_with(states: np.ndarray, section: PreparedSection) -> ClosedLoopResult:
    return ClosedLoopResult(states, np.zeros(states.shape[0] - 1), section.desired_states())


def test_on_a_constant_speed_arc_the_lateral_acceleration_is_v_squared_kappa() -> None:
    section = constant_section(np.full(6, 25.0), 1.0 / 500.0)
    states = section.desired_states()
    states[:, 2] = 1.0 / 400.0  # the simulated drive turns tighter than the centre
    drive = section_dynamics(section, run_with(states, section))
    np.testing.assert_array_equal(drive.accel_mps2, 0.0)
    np.testing.assert_allclose(drive.desired_lateral_accel_mps2, 625.0 / 500.0, rtol=1e-15)
    np.testing.assert_allclose(drive.lateral_accel_mps2, 625.0 / 400.0, rtol=1e-15)
    np.testing.assert_array_equal(drive.lateral_jerk_mps3, 0.0)
    figures = driving_dynamics([drive])
    assert figures.lateral_acceleration_mps2.rms == pytest.approx(1.5625, rel=1e-15)
    assert figures.lateral_acceleration_mps2.desired_p95_abs == pytest.approx(1.25, rel=1e-15)
    assert figures.lateral_acceleration_mps2.error_rms == pytest.approx(0.3125, rel=1e-12)
    assert figures.lateral_jerk_mps3.error_p95_abs == 0.0


def test_a_known_acceleration_gives_the_2_v_a_kappa_term() -> None:
    speeds = 20.0 + 1.5 * 0.1 * np.arange(11)  # a = 1.5 m/s^2
    kappa, kappa_dot = 2e-3, 1e-4
    section = constant_section(speeds, kappa, kappa_dot)
    drive = section_dynamics(section, run_with(section.desired_states(), section))
    np.testing.assert_allclose(drive.accel_mps2, 1.5, rtol=1e-12)
    v = speeds[:-1]
    want = 2.0 * v * 1.5 * kappa + v**2 * kappa_dot
    np.testing.assert_allclose(drive.desired_lateral_jerk_mps3, want, rtol=1e-12)
    # At row 0: 2 * 20 * 1.5 * 2e-3 + 400 * 1e-4 = 0.12 + 0.04.
    assert drive.lateral_jerk_mps3[0] == pytest.approx(0.16, rel=1e-12)
    # With kappa_dot = 0 only the speed change is left: 2 v a kappa.
    only_speed = lateral_jerk(np.array([20.0]), np.array([1.5]), np.array([kappa]), np.zeros(1))
    assert only_speed[0] == pytest.approx(0.12, rel=1e-15)


def test_the_acceleration_is_the_forward_difference_over_ts() -> None:
    np.testing.assert_allclose(
        longitudinal_acceleration(np.array([10.0, 10.2, 10.1]), 0.1), [2.0, -1.0], rtol=1e-12
    )
    with pytest.raises(ValueError, match=r">= 2 speeds and Ts > 0"):
        longitudinal_acceleration(np.array([10.0]), 0.1)


def test_time_outside_counts_the_rows_beyond_the_limit_strictly() -> None:
    offset = np.array([0.0, 0.2, 0.31, 0.5, -0.4, 0.3, -0.3, -0.29, -0.300001])
    assert time_outside(offset, 0.3, 0.1) == pytest.approx(0.4, rel=1e-15)
    assert time_outside(offset, 0.6, 0.1) == 0.0
    with pytest.raises(ValueError, match=r"offset limit must be > 0 m"):
        time_outside(offset, 0.0, 0.1)


def test_the_rows_are_the_steps_of_the_loop_and_the_last_row_is_left_out() -> None:
    section = constant_section(np.full(5, 20.0), 0.0)
    states = np.zeros((5, 4))
    states[:, 0] = [0.1, -0.35, 0.4, 0.2, 9.0]  # row M-1 has a state but no step
    states[4, 2] = 1.0
    drive = section_dynamics(section, run_with(states, section))
    assert drive.rows == 4 and drive.t_s[-1] == section.t[3]
    figures = driving_dynamics([drive])
    assert figures.peak_abs_lateral_offset_m == 0.4
    assert figures.time_outside_offset_s == pytest.approx(0.2, rel=1e-15)
    assert figures.lateral_acceleration_mps2.rms == 0.0
    assert (figures.rows, figures.duration_s) == (4, pytest.approx(0.4, rel=1e-15))
    assert figures.offset_limit_m == OFFSET_LIMIT_M


def test_the_statistics_pool_the_rows_of_all_sections() -> None:
    assert rms(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5), rel=1e-15)
    assert p95_abs(-np.arange(101.0)) == 95.0  # linear interpolation of order statistics
    assert p95_abs(np.array([0.0, 10.0])) == pytest.approx(9.5, rel=1e-15)

    def drive(values: list[float], offsets: list[float]) -> SectionDynamics:
        x = np.array(values)
        zeros = np.zeros_like(x)
        return SectionDynamics("s", 0.1, zeros, zeros, zeros, np.array(offsets), x, 2 * x, zeros, x)

    figures = driving_dynamics([drive([3.0], [0.5]), drive([-4.0, 0.0], [0.0, -0.2])])
    assert figures.rows == 3
    assert figures.lateral_acceleration_mps2.rms == pytest.approx(math.sqrt(25.0 / 3.0), rel=1e-15)
    assert figures.lateral_acceleration_mps2.desired_rms == 0.0
    # jerk: simulated 2x, desired x -> error x
    assert figures.lateral_jerk_mps3.error_rms == pytest.approx(math.sqrt(25.0 / 3.0), rel=1e-15)
    assert figures.lateral_jerk_mps3.desired_p95_abs == pytest.approx(
        np.percentile([3.0, 4.0, 0.0], 95), rel=1e-15
    )
    assert figures.peak_abs_lateral_offset_m == 0.5
    assert figures.time_outside_offset_s == pytest.approx(0.1, rel=1e-15)
    with pytest.raises(ValueError, match=r"at least one section"):
        driving_dynamics([])


def test_a_closed_loop_on_a_perfectly_estimated_arc_drives_its_lateral_acceleration() -> None:
    road = Road.from_segments([(4000.0, 1.0 / 500.0, 1.0 / 500.0)])
    section = synthetic_section("arc", road, SpeedProfile(25.0), 201)
    drive = section_dynamics(section, simulate_section(section, SET_A.as_planner_parameters()))
    # Settling on the arc (test_simulation: the receding-horizon fixed point), the
    # simulated drive approaches the centre's lateral acceleration, 1.25 m/s^2.
    np.testing.assert_allclose(drive.lateral_accel_mps2[100:], 1.25, rtol=1e-4)
    assert abs(drive.lateral_accel_mps2[-1] - 1.25) < abs(drive.lateral_accel_mps2[100] - 1.25)
    np.testing.assert_allclose(drive.desired_lateral_accel_mps2, 1.25, rtol=1e-12)
    assert lateral_acceleration(np.array([25.0]), np.array([1.0 / 500.0]))[0] == 1.25


def test_a_closed_loop_that_does_not_fit_its_section_is_refused() -> None:
    section = constant_section(np.full(5, 20.0), 0.0)
    with pytest.raises(ValueError, match=r"'hand' has 5 rows; its closed loop has states"):
        section_dynamics(section, run_with(np.zeros((6, 4)), constant_section(np.ones(6), 0.0)))


def test_prepared_sections_hold_the_speeds_the_replay_publishes(comma_section) -> None:
    # v_sim[k] is the planned speed of tau = 0 (the replay's odometry speed) and
    # v_sim[k+1] that of tau = 1 (its accel is their difference over Ts).
    assert np.array_equal(comma_section.v_sim, comma_section.v_plan[:, 0])
    assert np.array_equal(comma_section.v_sim[1:], comma_section.v_plan[:-1, 1])


@pytest.mark.ros
def test_the_replays_odometry_and_accel_recompute_the_figures(comma_section) -> None:
    """README's recipe: a_lat = v omega and j_lat = v alpha + a omega from the sim's
    odom and accel of step k; kappa = omega / v as the planner reads it (the first
    point of its ~/trajectory)."""
    from lat_sim.ros.sim_node import vehicle_inputs

    section = comma_section.first_rows(60)
    result = simulate_section(section, SET_A.as_planner_parameters())
    drive = section_dynamics(section, result)
    for k in range(drive.rows):
        motion, accel, _, _ = vehicle_inputs(section, k, result.states[k])
        v, omega = motion.speed_mps, motion.yaw_rate_radps
        a, alpha = accel.longitudinal_mps2, accel.yaw_acceleration_radps2
        assert a == pytest.approx(drive.accel_mps2[k], rel=1e-12, abs=1e-12)
        assert v * omega == pytest.approx(drive.lateral_accel_mps2[k], rel=1e-12, abs=1e-15)
        assert v * alpha + a * omega == pytest.approx(
            drive.lateral_jerk_mps3[k], rel=1e-9, abs=1e-12
        )
        kappa, kappa_dot = omega / v, (alpha - a * omega / v) / v
        assert lateral_jerk(v, a, kappa, kappa_dot) == pytest.approx(
            drive.lateral_jerk_mps3[k], rel=1e-9, abs=1e-12
        )
