import numpy as np
import pytest
from lat_sim.data.synthetic import (
    LaneEstimateNoise,
    Road,
    SpeedProfile,
    minimum_radius_m,
    random_sections,
    synthetic_section,
)
from scipy.integrate import quad


def test_road_heading_integrates_curvature() -> None:
    road = Road.from_segments(
        [(100.0, 0.0, 0.0), (80.0, 0.0, 0.004), (200.0, 0.004, 0.004), (80.0, 0.004, -0.001)],
        heading0=0.3,
    )
    for s in (0.0, 50.0, 130.0, 250.0, 420.0, 600.0):
        expected = (
            0.3 + quad(lambda x: float(road.curvature(x)), 0.0, s, points=[100, 180, 380, 460])[0]
        )
        assert float(road.heading(s)) == pytest.approx(expected, abs=1e-12)
    assert float(road.curvature_slope(120.0)) == pytest.approx(0.004 / 80.0)
    assert float(road.curvature_slope(600.0)) == 0.0
    with pytest.raises(ValueError, match="continuous"):
        Road.from_segments([(10.0, 0.0, 0.001), (10.0, 0.002, 0.002)])


def test_exact_estimate_equals_truth_at_the_vehicle() -> None:
    road = Road.from_segments([(150.0, 0.0, 0.002), (3000.0, 0.002, 0.002)])
    section = synthetic_section("exact", road, SpeedProfile(20.0, 2.0, 20.0), 100)
    np.testing.assert_allclose(section.ref_plan[:, 0, :], section.ref_true, atol=1e-15)
    np.testing.assert_array_equal(section.delta_d, 0.0)
    # The planned speeds are the recorded future speeds.
    np.testing.assert_allclose(section.v_plan[:-1, 1], section.v_sim[1:], rtol=1e-14)


def test_noise_is_seeded_correlated_and_grows_with_look_ahead() -> None:
    road = Road.from_segments([(20000.0, 0.0, 0.0)])
    kwargs = {"noise": LaneEstimateNoise(), "seed": 11}
    a = synthetic_section("n", road, SpeedProfile(25.0), 3000, **kwargs)
    b = synthetic_section("n", road, SpeedProfile(25.0), 3000, **kwargs)
    np.testing.assert_array_equal(a.ref_plan, b.ref_plan)
    error = a.ref_plan[..., 0] - road.heading(0.0)  # a straight: true heading is constant
    spread = np.std(error, axis=0)
    assert spread[30] > 3 * spread[0]
    lag1 = np.corrcoef(a.delta_d[:-1], a.delta_d[1:])[0, 1]
    assert lag1 > 0.8
    assert np.std(a.delta_d) == pytest.approx(LaneEstimateNoise().offset_m, rel=0.3)


def test_random_sections_are_deterministic_and_in_range() -> None:
    first = random_sections(5, 4)
    again = random_sections(5, 4)
    for x, y in zip(first, again, strict=True):
        for name, value in x.arrays().items():
            np.testing.assert_array_equal(value, getattr(y, name), err_msg=name)
    for section in first:
        assert 6.0 <= (section.steps - 1) * section.ts <= 60.0 + 1e-9
        assert 40 / 3.6 - 1.0 < section.v_sim.min() and section.v_sim.max() < 100 / 3.6 * 1.11
        limit = 1.0 / minimum_radius_m(section.v_sim.max())
        assert np.abs(section.ref_true[:, 1]).max() <= limit * 1.0001
