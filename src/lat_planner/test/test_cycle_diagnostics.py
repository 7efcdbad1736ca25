"""The diagnostics summary: the level of a window by the documented thresholds."""

from __future__ import annotations

import pytest
from lat_planner.cycle_diagnostics import CycleWindow, Level, classify_window


@pytest.mark.parametrize(
    ("planned", "skipped", "longest", "missing", "idle_ok", "level"),
    [
        (10, 0, 0.01, (), False, Level.OK),
        (9, 1, 0.01, (), False, Level.OK),  # 90 %: OK
        (8, 2, 0.01, (), False, Level.WARN),  # 80 %
        (5, 5, 0.01, (), False, Level.WARN),  # 50 %: WARN
        (4, 6, 0.01, (), False, Level.ERROR),  # below 50 %
        (10, 0, 0.1, (), False, Level.WARN),  # a cycle of Ts
        (10, 0, 0.01, ("odom",), False, Level.ERROR),  # an input missing all window
        (0, 0, 0.0, (), False, Level.ERROR),  # timer mode: no cycle at all
        (0, 0, 0.0, (), True, Level.OK),  # lockstep: idle
    ],
)
def test_thresholds(
    planned: int, skipped: int, longest: float, missing: tuple, idle_ok: bool, level: Level
) -> None:
    got, message = classify_window(planned, skipped, longest, 0.1, missing, idle_ok)
    assert got is level, message
    assert "\n" not in message


def test_window_summary_counts_reasons_times_and_sources() -> None:
    window = CycleWindow(started_ns=0)
    for _ in range(9):
        window.add_arrival("odom")
        window.add_plan(0.001, 0.002, "constant_speed", "vehicle_frame")
    window.add_skip("lane_stale", 0.0005)
    window.add_arrival("lane_model")
    level, message, values = window.summary(
        1_000_000_000, 0.1, ("odom", "lane_model"), {"odom": 0.01}, idle_is_ok=False
    )
    got = dict(values)
    assert level is Level.OK, message
    assert got["cycles_planned"] == "9" and got["skipped_lane_stale"] == "1"
    assert float(got["cycle_time_max_s"]) == 0.002 and float(got["solve_time_p50_s"]) == 0.001
    assert got["odom_rate_hz"] == "9.00" and got["odom_age_s"] == "0.0100"
    assert got["speed_sources"] == "constant_speed: 9"
    assert got["lane_sources"] == "vehicle_frame: 9"
    level, message, _ = CycleWindow(0).summary(10**9, 0.1, ("odom",), {}, idle_is_ok=False)
    assert level is Level.ERROR and "no odom" in message
