import math

import numpy as np
import pytest
from lat_planner.errors import ParameterError
from lat_planner.weights import (
    CostFunctionParameters,
    DesiredCostFunctionParameters,
    SpeedScheduledCFP,
)


def test_horizon_weights_decay_geometrically() -> None:
    cfp = CostFunctionParameters(1.0, 2.0, 3.0, 4.0, 5.0, decay=0.9)
    state, inputs = cfp.horizon_weights(30)
    assert state.shape == (31, 4)
    assert inputs.shape == (30,)
    np.testing.assert_allclose(state[0], [1, 2, 3, 4])
    np.testing.assert_allclose(state[30], 0.9**30 * np.array([1, 2, 3, 4]))
    np.testing.assert_allclose(inputs, 5.0 * 0.9 ** np.arange(30))


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ((0.0, 1, 1, 1, 1, 1), "w_lateral_offset must be finite and > 0"),
        ((1, -1.0, 1, 1, 1, 1), "w_heading must be finite and > 0"),
        ((1, 1, math.nan, 1, 1, 1), "w_curvature must be finite"),
        ((1, 1, 1, math.inf, 1, 1), "w_curvature_rate must be finite"),
        ((1, 1, 1, 1, 0.0, 1), "w_curvature_accel must be finite and > 0"),
        ((1, 1, 1, 1, 1, 0.0), r"decay must be in \(0, 1\]"),
        ((1, 1, 1, 1, 1, 1.5), r"decay must be in \(0, 1\]"),
        ((1, 1, 1, 1, "2", 1), "w_curvature_accel must be a number"),
    ],
)
def test_invalid_cfp_is_rejected_with_the_field_name(values: tuple, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        CostFunctionParameters(*values)


def test_sequence_lengths_are_checked() -> None:
    with pytest.raises(ParameterError, match="a CFP has 6 values"):
        CostFunctionParameters.from_sequence([1, 2, 3, 4, 5])
    with pytest.raises(ParameterError, match="a DCFP has 5 values"):
        DesiredCostFunctionParameters.from_sequence([1, 2, 3, 4, 5, 6])


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_dcfp_weights_are_positive_as_the_paper_defines_them(bad: float) -> None:
    # Paper eq. 13: w in R_{>0}^5; a zero weight used to tune fully and then fail
    # when the report built the DCFP's own planner.
    with pytest.raises(ParameterError, match="DCFP w_heading must be finite and > 0"):
        DesiredCostFunctionParameters(1, bad, 1, 1, 1)


def test_dcfp_as_planner_parameters_keeps_weights() -> None:
    dcfp = DesiredCostFunctionParameters(1, 2, 3, 4, 5)
    assert dcfp.as_planner_parameters().as_tuple() == (1, 2, 3, 4, 5, 1.0)


# --- speed-scheduled weights (beyond the paper) ---

BREAKPOINTS = (10.0, 20.0, 30.0)


def scheduled(**changes: object) -> SpeedScheduledCFP:
    values = {
        "speed_breakpoints": BREAKPOINTS,
        "w_lateral_offset": (1.0, 10.0, 100.0),
        "w_heading": (2.0, 2.0, 2.0),
        "w_curvature": (3.0, 30.0, 3.0),
        "w_curvature_rate": (4.0, 8.0, 16.0),
        "w_curvature_accel": 5.0,
        "decay": 0.9,
    }
    return SpeedScheduledCFP(**{**values, **changes})


def test_scheduled_weights_are_log_linear_between_breakpoints_and_clamped_outside() -> None:
    cfp = scheduled()
    speeds = np.array([0.0, 10.0, 15.0, 20.0, 25.0, 30.0, 50.0])
    w = cfp.state_weights_at(speeds)
    # w_d: 1 -> 10 -> 100 is log-linear: 10^(v/10 - 1), clamped to 1 and 100 outside.
    np.testing.assert_allclose(w[:, 0], [1.0, 1.0, 10**0.5, 10.0, 10**1.5, 100.0, 100.0])
    np.testing.assert_allclose(w[:, 1], 2.0)
    np.testing.assert_allclose(w[:, 2], [3.0, 3.0, math.sqrt(90.0), 30.0, math.sqrt(90.0), 3, 3])
    # A weight of breakpoint i enters only speeds in (b_{i-1}, b_{i+1}).
    changed = scheduled(w_curvature_rate=(4.0, 8.0, 1e6))
    same = changed.state_weights_at(np.array([0.0, 12.0, 20.0])) == cfp.state_weights_at(
        np.array([0.0, 12.0, 20.0])
    )
    assert same.all()


def test_scheduled_horizon_weights_use_each_steps_speed_and_decay() -> None:
    cfp = scheduled()
    speeds = np.array([10.0, 15.0, 20.0, 30.0])
    state, inputs = cfp.horizon_weights(4, speeds)
    assert state.shape == (5, 4) and inputs.shape == (4,)
    at_steps = cfp.state_weights_at(np.append(speeds, speeds[-1]))  # tau = N: step N-1's
    np.testing.assert_allclose(state, (0.9 ** np.arange(5))[:, None] * at_steps, rtol=1e-15)
    np.testing.assert_allclose(inputs, 5.0 * 0.9 ** np.arange(4))
    with pytest.raises(ParameterError, match="need the horizon's planned speeds"):
        cfp.horizon_weights(4)
    with pytest.raises(ParameterError, match=r"need 4 planned speeds, got \(3,\)"):
        cfp.horizon_weights(4, speeds[:3])


def test_a_constant_schedule_is_the_constant_cfp_at_every_speed() -> None:
    cfp = CostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3, decay=0.95)
    constant = SpeedScheduledCFP.constant(cfp, BREAKPOINTS)
    speeds = np.linspace(5.0, 35.0, 30)
    got, _ = constant.horizon_weights(30, speeds)
    want, _ = cfp.horizon_weights(30)
    np.testing.assert_allclose(got, want, rtol=1e-15)
    at = constant.at_speed(17.0)
    np.testing.assert_allclose(at.as_tuple(), cfp.as_tuple(), rtol=1e-15)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"speed_breakpoints": (10.0,), "w_lateral_offset": (1.0,)}, "at least 2 speeds"),
        ({"speed_breakpoints": (10.0, 10.0, 30.0)}, r"must increase: \[0\]=10.0, \[1\]=10.0"),
        ({"speed_breakpoints": (10.0, math.nan, 30.0)}, r"speed_breakpoints\[1\] must be"),
        ({"speed_breakpoints": (-1.0, 20.0, 30.0)}, r"speed_breakpoints\[0\] must be"),
        ({"w_heading": (1.0, 2.0)}, "w_heading needs one value per speed breakpoint"),
        ({"w_curvature": (1.0, 0.0, 1.0)}, r"w_curvature\[1\] must be finite and > 0"),
        ({"w_curvature_accel": 0.0}, "w_curvature_accel must be finite and > 0"),
        ({"decay": 2.0}, r"decay must be in \(0, 1\]"),
    ],
)
def test_a_bad_schedule_is_refused_naming_the_field(changes: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        scheduled(**changes)


def test_the_cfp_columns_are_the_order_of_a_cfp_row() -> None:
    """The kernels, the fast evaluator and the search's rows index a CFP row by the
    named columns of lat_planner.weights: they are the order of as_tuple()."""
    from dataclasses import fields

    from lat_planner.weights import (
        CFP_COLUMNS,
        CFP_WIDTH,
        DECAY,
        W_D,
        W_KAPPA,
        W_KAPPA_DDOT,
        W_KAPPA_DOT,
        W_THETA,
    )

    assert CFP_COLUMNS == tuple(f.name for f in fields(CostFunctionParameters))
    assert (W_D, W_THETA, W_KAPPA, W_KAPPA_DOT, W_KAPPA_DDOT, DECAY) == tuple(range(CFP_WIDTH))
    row = CostFunctionParameters(1.0, 2.0, 3.0, 4.0, 5.0, 0.5).as_tuple()
    assert row[W_KAPPA_DDOT] == 5.0 and row[DECAY] == 0.5 and len(row) == CFP_WIDTH
