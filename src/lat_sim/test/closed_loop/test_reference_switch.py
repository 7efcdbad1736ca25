import numpy as np
import pytest
from lat_sim.closed_loop.reference_switch import planner_initial_state, reference_switch_offset


def left_normal(heading: float) -> np.ndarray:
    return np.array([-np.sin(heading), np.cos(heading)])


@pytest.mark.parametrize("b", [0.3, -0.25, 1.2])
@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5])
def test_estimate_shifted_left_by_b_gives_minus_b_on_a_straight(b: float, heading: float) -> None:
    direction = np.array([np.cos(heading), np.sin(heading)])
    true_lane = np.arange(-10.0, 80.0, 2.0)[:, None] * direction[None, :]
    estimate = true_lane + b * left_normal(heading)
    vehicle_point = true_lane[5]  # the true-centreline point at the vehicle
    assert reference_switch_offset(vehicle_point, estimate) == pytest.approx(-b, abs=1e-12)


def test_estimate_shifted_left_on_a_curve() -> None:
    radius, b = 300.0, 0.4
    angle = np.linspace(-0.1, 0.4, 400)
    # Left turn about the origin: the centre of curvature is on the left.
    true_lane = radius * np.column_stack([np.sin(angle), 1.0 - np.cos(angle)])
    estimate = (radius - b) * np.column_stack([np.sin(angle), np.zeros_like(angle)])
    estimate[:, 1] = radius - (radius - b) * np.cos(angle)
    point = true_lane[100]
    # Chord error of the polyline is below 2e-5 m at this spacing.
    assert reference_switch_offset(point, estimate) == pytest.approx(-b, abs=2e-5)


def test_point_beyond_the_lane_ends_uses_extended_segments() -> None:
    lane = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert reference_switch_offset([-5.0, 1.5], lane) == pytest.approx(1.5)
    assert reference_switch_offset([15.0, -0.5], lane) == pytest.approx(-0.5)


def test_bad_lane_shapes_are_rejected() -> None:
    with pytest.raises(ValueError, match="shape"):
        reference_switch_offset([0, 0], np.zeros((1, 2)))
    with pytest.raises(ValueError, match="repeated"):
        reference_switch_offset([0, 0], np.zeros((3, 2)))


def test_planner_initial_state_adds_offset_to_d_only() -> None:
    sim = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(planner_initial_state(sim, -0.25), [-0.15, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(sim, [0.1, 0.2, 0.3, 0.4])
