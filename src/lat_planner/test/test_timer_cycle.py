"""The timer-mode core: odometry history, lane frame transform, plan resampling, eq. 1 advance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lat_planner.frenet_state import InputError, VehicleMotion
from lat_planner.timer_cycle import (
    MIN_PROFILE_SPEED_MPS,
    OdometryHistory,
    advance_motion,
    constant_acceleration_plan,
    lane_in_odom_frame,
    resample_longitudinal_plan,
)
from lat_planner.vehicle_model import discrete_model

MS = 1_000_000
T0 = 1_700_000_000_000_000_000


def circle_motion(t_ns: int, radius: float = 150.0, speed: float = 20.0) -> VehicleMotion:
    """A vehicle driving counter-clockwise on a circle about the origin."""
    phi = speed * (t_ns - T0) / 1e9 / radius
    return VehicleMotion(
        t_ns,
        radius * math.sin(phi),
        radius * (1 - math.cos(phi)),
        phi,
        speed,
        speed / radius,
    )


def history_of(stamps: list[int], span_s: float = 1.0) -> OdometryHistory:
    history = OdometryHistory(span_s)
    for t in stamps:
        assert history.add(circle_motion(t))
    return history


def test_history_keeps_its_span_and_refuses_older_stamps() -> None:
    history = history_of([T0 + 20 * MS * i for i in range(100)], span_s=0.5)
    stamps = [m.stamp_ns for m in history._motions]
    assert stamps[-1] - stamps[0] <= 500 * MS and len(history) == 26
    assert not history.add(circle_motion(T0))  # older than the newest: not kept
    assert history.newest is not None and history.newest.stamp_ns == T0 + 99 * 20 * MS


def test_pose_between_messages_is_interpolated_and_outside_refused() -> None:
    history = history_of([T0, T0 + 20 * MS])
    pose = history.pose_at(T0 + 5 * MS)
    a, b = circle_motion(T0), circle_motion(T0 + 20 * MS)
    assert pose.x_m == pytest.approx(0.75 * a.x_m + 0.25 * b.x_m, abs=1e-12)
    assert pose.yaw_rad == pytest.approx(0.75 * a.yaw_rad + 0.25 * b.yaw_rad, abs=1e-15)
    with pytest.raises(InputError, match=r"no odometry pose at stamp .*odom_history"):
        history.pose_at(T0 + 21 * MS)


def test_yaw_interpolates_across_pi() -> None:
    history = OdometryHistory(1.0)
    history.add(VehicleMotion(T0, 0.0, 0.0, math.pi - 0.01, 10.0, 0.0))
    history.add(VehicleMotion(T0 + 10 * MS, 0.0, 0.0, -math.pi + 0.01, 10.0, 0.0))
    yaw = history.pose_at(T0 + 5 * MS).yaw_rad
    assert math.cos(yaw) == pytest.approx(-1.0) and abs(math.sin(yaw)) < 1e-12


def test_a_lane_seen_from_the_vehicle_lands_on_the_circle() -> None:
    # The camera's view of the circle's centre line from the pose at stamp T0 + 30 ms.
    radius, stamp = 150.0, T0 + 30 * MS
    history = history_of([T0 + 20 * MS * i for i in range(5)])
    pose = circle_motion(stamp)
    odom_points = np.array(
        [
            (radius * math.sin(p), radius * (1 - math.cos(p)))
            for p in pose.yaw_rad + np.linspace(-0.05, 0.3, 20)
        ]
    )
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    relative = odom_points - [pose.x_m, pose.y_m]
    vehicle_points = relative @ np.array([[c, -s], [s, c]])  # R^T p
    got = lane_in_odom_frame(vehicle_points, stamp, history)
    # Linear interpolation of the circle's pose over 20 ms: within a few mm.
    np.testing.assert_allclose(got, odom_points, atol=5e-3)
    exact = lane_in_odom_frame(vehicle_points, T0 + 20 * MS, history)  # at a message
    c, s = (
        math.cos(circle_motion(T0 + 20 * MS).yaw_rad),
        math.sin(circle_motion(T0 + 20 * MS).yaw_rad),
    )
    at = circle_motion(T0 + 20 * MS)
    np.testing.assert_allclose(
        exact, vehicle_points @ np.array([[c, -s], [s, c]]).T + [at.x_m, at.y_m], atol=1e-12
    )


def test_plan_resampling_rule() -> None:
    # Three points 0.5 s apart, constant acceleration 1 m/s^2: v = 10 + t, s = 10 t + t^2/2.
    t = np.array([0.0, 0.5, 1.0])
    plan = resample_longitudinal_plan(
        T0, t, 10 * t + t**2 / 2, 10 + t, T0 + 200 * MS, horizon_steps=10, sample_time_s=0.1
    )
    at = 0.2 + 0.1 * np.arange(11)
    inside = at <= 1.0
    np.testing.assert_allclose(plan.speed_mps[inside], 10 + at[inside], atol=1e-12)
    assert plan.stamp_ns == T0 + 200 * MS
    # After the last point: speed held, arc continued with it.
    np.testing.assert_allclose(plan.speed_mps[~inside], 11.0)
    np.testing.assert_allclose(plan.arc_length_m[~inside], 10.5 + 11.0 * (at[~inside] - 1.0))
    # Linear between points: within the chord error of s = t^2/2 (at most 1/32 m).
    assert np.max(np.abs(plan.arc_length_m[inside] - (10 * at + at**2 / 2)[inside])) < 0.032


def test_plan_resampling_with_one_point_and_before_the_plan() -> None:
    plan = resample_longitudinal_plan(T0, np.array([0.0]), np.array([5.0]), np.array([8.0]),
                                      T0 - 100 * MS, 3, 0.1)  # fmt: skip
    np.testing.assert_allclose(plan.speed_mps, 8.0)
    np.testing.assert_allclose(plan.arc_length_m, 5.0 + 8.0 * (np.arange(4) * 0.1 - 0.1))


@pytest.mark.parametrize(
    ("t", "s", "v", "match"),
    [
        ([], [], [], "one or more points"),
        ([0.0, 0.0], [0.0, 1.0], [1.0, 1.0], "increase"),
        ([0.0, 1.0], [1.0, 0.0], [1.0, 1.0], "positions decrease"),
        ([0.0, 1.0], [0.0, 1.0], [1.0, 0.0], "<= 0"),
        ([0.0, 1.0], [0.0, np.nan], [1.0, 1.0], "not finite"),
    ],
)
def test_bad_plans_are_refused(t: list, s: list, v: list, match: str) -> None:
    with pytest.raises(InputError, match=match):
        resample_longitudinal_plan(T0, np.array(t), np.array(s), np.array(v), T0, 3, 0.1)


def test_constant_acceleration_profile() -> None:
    plan = constant_acceleration_plan(T0, 20.0, -2.0, 30, 0.1)
    tau = np.arange(31) * 0.1
    np.testing.assert_allclose(plan.speed_mps, 20.0 - 2.0 * tau)
    np.testing.assert_allclose(plan.arc_length_m, 20.0 * tau - tau**2, atol=1e-12)
    stopping = constant_acceleration_plan(T0, 1.0, -2.0, 30, 0.1)
    assert stopping.speed_mps.min() == MIN_PROFILE_SPEED_MPS
    constant = constant_acceleration_plan(T0, 20.0, 0.0, 5, 0.1)
    np.testing.assert_allclose(constant.arc_length_m, 2.0 * np.arange(6), atol=1e-12)


def test_advance_is_eq_1_along_the_heading() -> None:
    motion = VehicleMotion(T0, 3.0, -1.0, 0.4, 20.0, 20.0 / 150.0)
    dt_ns = 37 * MS
    got = advance_motion(motion, 1e-4, 2e-4, T0 + dt_ns)
    model = discrete_model(20.0, dt_ns / 1e9)
    want = model.A @ [0.0, 0.0, 1 / 150.0, 1e-4] + model.B * 2e-4
    c, s = math.cos(0.4), math.sin(0.4)
    assert got.motion.stamp_ns == T0 + dt_ns
    assert got.motion.x_m == pytest.approx(3.0 + c * 20.0 * 0.037 - s * want[0], abs=1e-12)
    assert got.motion.y_m == pytest.approx(-1.0 + s * 20.0 * 0.037 + c * want[0], abs=1e-12)
    assert got.motion.yaw_rad == pytest.approx(0.4 + want[1], abs=1e-15)
    assert got.motion.curvature == pytest.approx(want[2], rel=1e-12)
    assert got.curvature_rate == pytest.approx(want[3], rel=1e-12)
    # On the circle (kappa constant) the advanced pose is the circle's within mm.
    on_circle = advance_motion(circle_motion(T0), 0.0, 0.0, T0 + 60 * MS).motion
    truth = circle_motion(T0 + 60 * MS)
    assert math.hypot(on_circle.x_m - truth.x_m, on_circle.y_m - truth.y_m) < 2e-3
    assert on_circle.yaw_rad == pytest.approx(truth.yaw_rad, abs=1e-12)
    assert advance_motion(motion, 1e-4, 0.0, T0).motion is motion


def test_the_previous_plans_input_is_held_over_its_step() -> None:
    from lat_planner.frenet_state import PreviousPlan

    plan = PreviousPlan(T0, 0.1, np.zeros(4), np.array([1.0, 2.0, 3.0]))
    assert plan.curvature_accel_at(T0) == 1.0
    assert plan.curvature_accel_at(T0 + 150 * MS) == 2.0
    assert plan.curvature_accel_at(T0 + 299 * MS) == 3.0
    assert plan.curvature_accel_at(T0 + 300 * MS) == 0.0  # beyond its inputs
    assert plan.curvature_accel_at(T0 - 1) == 0.0
    assert PreviousPlan(T0, 0.1, np.zeros(4)).curvature_accel_at(T0) == 0.0
