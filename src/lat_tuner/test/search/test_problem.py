import numpy as np
import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search.problem import (
    BOUNDS,
    cfp_from_variables,
    cfp_rows,
    initial_variables,
    scaled_like,
)


def test_start_is_the_dcfp_scaled_to_unit_input_weight_and_beta_one() -> None:
    dcfp = paper_dcfp("A")
    x0 = initial_variables(dcfp)
    cfp = cfp_from_variables(x0)
    assert cfp.w_curvature_accel == 1.0 and cfp.decay == 1.0
    np.testing.assert_allclose(
        np.array(cfp.as_tuple()[:4]) * dcfp.w_curvature_accel, dcfp.as_tuple()[:4], rtol=1e-12
    )
    assert all(lo <= v <= hi for v, (lo, hi) in zip(x0, BOUNDS, strict=True))


def test_a_dcfp_weight_below_the_box_starts_at_the_lower_bound() -> None:
    x0 = initial_variables(DesiredCostFunctionParameters(1e-20, 1.0, 1.0, 1e12, 1.0))
    assert x0[0] == -8.0 and x0[3] == 8.0


def test_rows_fix_the_input_weight_to_one() -> None:
    rows = cfp_rows([[0.0, 1.0, 2.0, -3.0, 0.9], [8.0, -8.0, 0.0, 0.0, 0.5]])
    np.testing.assert_allclose(rows[0], [1.0, 10.0, 100.0, 1e-3, 1.0, 0.9])
    np.testing.assert_allclose(rows[1], [1e8, 1e-8, 1.0, 1.0, 1.0, 0.5])


def test_scaled_like_matches_the_dcfp_input_weight() -> None:
    dcfp = paper_dcfp("C")
    scaled = scaled_like(cfp_from_variables([1, 2, 3, 4, 0.97]), dcfp)
    assert scaled.w_curvature_accel == pytest.approx(dcfp.w_curvature_accel)
    assert scaled.w_lateral_offset == pytest.approx(10.0 * dcfp.w_curvature_accel)


def test_scaled_like_keeps_weights_inside_the_planner_ranges() -> None:
    """At the corner of the box (1e8) times set J's w_kappa_ddot (8.46e4) the scaled
    weights would leave the planner's range (1e12): the normalised CFP is kept."""
    corner = cfp_from_variables([8.0, 0.0, 0.0, 0.0, 1.0])
    assert scaled_like(corner, paper_dcfp("J")) == corner
