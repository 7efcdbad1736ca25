"""Limits on the driving-dynamics figures: parsing (one-line errors naming the valid
names), pooling of the kernels' ride sums, the total relative violation."""

from __future__ import annotations

import numpy as np
import pytest
from lat_sim.closed_loop.driving_dynamics import SectionDynamics, driving_dynamics
from lat_sim.closed_loop.ride_limits import (
    LIMIT_NAMES,
    RideLimit,
    check_limits,
    figures_from_sums,
    figures_of_dynamics,
    parse_limit,
    sums_of_drive,
    total_violation,
)


def test_a_limit_is_name_equals_value() -> None:
    assert parse_limit("lateral_jerk_rms=0.25") == RideLimit("lateral_jerk_rms", 0.25)
    assert parse_limit(" offset_peak = 1e-1") == RideLimit("offset_peak", 0.1)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("jerk=1", "unknown figure 'jerk'; valid names: lateral_acceleration_rms, "),
        ("lateral_jerk_rms", "give NAME=VALUE with NAME one of lateral_acceleration_rms"),
        ("=1", "give NAME=VALUE"),
        ("offset_peak=x", "'x' is not a number"),
        ("offset_peak=0", "must be a finite number > 0 m"),
        ("offset_peak=inf", "must be a finite number > 0 m"),
        ("offset_peak=nan", "must be a finite number > 0 m"),
    ],
)
def test_a_bad_limit_is_one_line_naming_the_problem(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=None) as info:
        parse_limit(text)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert repr(text) in str(info.value)


def test_each_figure_once_in_canonical_order() -> None:
    limits = [RideLimit("offset_peak", 1.0), RideLimit("lateral_acceleration_rms", 2.0)]
    assert [limit.name for limit in check_limits(limits)] == [
        "lateral_acceleration_rms",
        "offset_peak",
    ]
    with pytest.raises(ValueError, match="--limit offset_peak is given twice"):
        check_limits([RideLimit("offset_peak", 1.0), RideLimit("offset_peak", 2.0)])


def drive(name: str, rng: np.random.Generator, rows: int, ts: float) -> SectionDynamics:
    values = rng.normal(size=(7, rows))
    return SectionDynamics(name, ts, np.arange(rows) * ts, *values)


def test_pooled_sums_are_the_pooled_figures() -> None:
    rng = np.random.default_rng(1)
    drives = [drive("a", rng, 50, 0.05), drive("b", rng, 80, 0.1)]
    sums = np.array([[sums_of_drive(d, 0.8) for d in drives]])  # (1, S, 6)
    got = figures_from_sums(sums, np.array([50, 80]), np.array([0.05, 0.1]))[0]
    want = figures_of_dynamics(driving_dynamics(drives, offset_limit_m=0.8))
    np.testing.assert_allclose(got, [want[name] for name in LIMIT_NAMES], rtol=1e-12)
    assert want["time_outside_offset"] > 0.0


def test_total_violation_sums_the_relative_excess() -> None:
    limits = [RideLimit("lateral_jerk_rms", 0.5), RideLimit("offset_peak", 0.2)]
    figures = np.zeros((3, 6))
    figures[:, 2] = [0.4, 0.75, 0.5]  # jerk rms: held, 50 % over, on the limit
    figures[:, 4] = [0.1, 0.3, np.nan]  # offset peak: held, 50 % over, diverged
    np.testing.assert_allclose(total_violation(figures, limits), [0.0, 1.0, np.inf])
