"""The share of horizon points beyond the lane estimates' view, per section and overall
(lat_sim.data.extrapolation), and the report's ``extrapolated`` warning."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.extrapolation import (
    EXTRAPOLATED_SHARE,
    extrapolation_summary,
    section_extrapolation,
)
from lat_sim.data.synthetic import Road, SpeedProfile, synthetic_section

ROAD = Road.from_segments([(3000.0, 0.0, 0.0)])


def section(name: str, beyond_per_row: int, rows: int = 10, n: int = 9) -> PreparedSection:
    """A section whose every row has its last ``beyond_per_row`` of N + 1 = 10 points
    beyond the view (1 m, 2 m, ... beyond) and its first point 3 m before it."""
    base = synthetic_section(name, ROAD, SpeedProfile(20.0), rows, horizon_steps=n)
    outside = np.zeros((rows, n + 1))
    outside[:, 0] = -3.0
    if beyond_per_row:
        outside[:, -beyond_per_row:] = np.arange(1.0, beyond_per_row + 1)
    return replace(base, horizon_outside_m=outside)


def test_a_section_counts_its_points_beyond_and_before_the_view() -> None:
    figures = section_extrapolation(section("a", 3))
    assert figures is not None
    assert (figures.horizon_points, figures.beyond_view_points) == (100, 30)
    assert figures.before_view_points == 10
    assert figures.beyond_view_share == pytest.approx(0.3)
    assert figures.max_beyond_view_m == 3.0


def test_the_overall_share_is_over_all_points_and_unknown_sections_are_named() -> None:
    plain = synthetic_section("old", ROAD, SpeedProfile(20.0), 10, horizon_steps=9)
    summary = extrapolation_summary([section("a", 3), section("b", 0, rows=30), plain])
    assert summary.unknown == ["old"]
    assert summary.horizon_points == 400 and summary.beyond_view_points == 30
    assert summary.beyond_view_share == pytest.approx(30 / 400)
    assert summary.max_beyond_view_m == 3.0
    as_dict = summary.as_dict()
    assert [s["name"] for s in as_dict["sections"]] == ["a", "b"]
    assert as_dict["sections"][0]["beyond_view_share"] == pytest.approx(0.3)
    assert as_dict["unknown_sections"] == ["old"] and as_dict["warning_share"] == 0.1


def test_the_share_the_warning_threshold_reads() -> None:
    """The figures the ``extrapolated`` warning (lat_tuner.report_warnings, one rule)
    and prepare's line compare with EXTRAPOLATED_SHARE."""
    assert EXTRAPOLATED_SHARE == 0.10
    exactly = extrapolation_summary([section("a", 1)])
    assert exactly.beyond_view_share == pytest.approx(0.1)
    over = extrapolation_summary([section("a", 2), section("b", 1)])
    assert over.beyond_view_share == pytest.approx(0.15) and over.max_beyond_view_m == 2.0
    assert [s.beyond_view_share for s in over.sections] == pytest.approx([0.2, 0.1])


def test_no_known_section_gives_no_figures() -> None:
    plain = synthetic_section("old", ROAD, SpeedProfile(20.0), 10, horizon_steps=9)
    summary = extrapolation_summary([plain])
    assert summary.beyond_view_share is None and summary.max_beyond_view_m is None
