"""The planner's diagnostics summary over a window of cycles (design section 4); no ROS.

The node publishes one summary about once a second on ``/diagnostics`` (the
per-cycle status goes to ``~/cycle_status``). Its level, by documented
thresholds (:func:`classify_window`):

* OK: at least ``OK_FRACTION`` (90 %) of the window's cycles planned and its
  longest cycle shorter than Ts;
* WARN: at least ``ERROR_FRACTION`` (50 %) planned, or a cycle of Ts or more;
* ERROR: fewer than 50 % planned, or a required input missing for the whole
  window.

A window without cycles is OK ("idle") in lock-step mode (no replay is running)
and ERROR in timer mode (the timer runs, so no cycle means no clock).
"""

from __future__ import annotations

import enum
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from lat_planner.stamps_and_frames import NS_PER_S

OK_FRACTION = 0.9
ERROR_FRACTION = 0.5


class Level(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2


def classify_window(
    planned: int,
    skipped: int,
    longest_cycle_s: float,
    sample_time_s: float,
    missing_inputs: tuple[str, ...] = (),
    idle_is_ok: bool = False,
) -> tuple[Level, str]:
    """The level of a window and a one-line message (module docstring's thresholds).
    ``missing_inputs``: required inputs of which nothing arrived in the window."""
    cycles = planned + skipped
    if missing_inputs:
        return Level.ERROR, f"no {', '.join(missing_inputs)} for the whole window"
    if cycles == 0:
        if idle_is_ok:
            return Level.OK, "idle: no cycle in the window"
        return Level.ERROR, "no cycle in the window"
    fraction = planned / cycles
    text = f"{planned} of {cycles} cycles planned ({100.0 * fraction:.0f} %)"
    if fraction < ERROR_FRACTION:
        return Level.ERROR, f"{text}, fewer than {100 * ERROR_FRACTION:.0f} %"
    slow = longest_cycle_s >= sample_time_s
    if fraction < OK_FRACTION or slow:
        why = f"longest cycle {longest_cycle_s:.4f} s >= Ts" if slow else "below 90 %"
        return Level.WARN, f"{text}; {why}"
    return Level.OK, text


def _p50_max(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    return float(np.median(values)), float(max(values))


@dataclass
class CycleWindow:
    """What happened since the last summary: cycles, their times and sources, inputs."""

    started_ns: int
    planned: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    solve_times_s: list[float] = field(default_factory=list)
    cycle_times_s: list[float] = field(default_factory=list)
    speed_sources: Counter[str] = field(default_factory=Counter)
    lane_sources: Counter[str] = field(default_factory=Counter)
    arrivals: Counter[str] = field(default_factory=Counter)

    def add_plan(self, solve_s: float, cycle_s: float, speed_source: str, lane_source: str) -> None:
        self.planned += 1
        self.solve_times_s.append(solve_s)
        self.cycle_times_s.append(cycle_s)
        self.speed_sources[speed_source] += 1
        self.lane_sources[lane_source] += 1

    def add_skip(self, reason: str, cycle_s: float) -> None:
        self.skipped[reason] += 1
        self.cycle_times_s.append(cycle_s)

    def add_arrival(self, topic: str) -> None:
        self.arrivals[topic] += 1

    def summary(
        self,
        now_ns: int,
        sample_time_s: float,
        required_inputs: tuple[str, ...],
        input_ages_s: dict[str, float],
        idle_is_ok: bool,
    ) -> tuple[Level, str, list[tuple[str, str]]]:
        """Level, message and key/values of the window ending at ``now_ns``."""
        duration_s = max((now_ns - self.started_ns) / NS_PER_S, 1e-9)
        missing = tuple(t for t in required_inputs if self.arrivals[t] == 0)
        solve = _p50_max(self.solve_times_s)
        cycle = _p50_max(self.cycle_times_s)
        skipped = sum(self.skipped.values())
        level, message = classify_window(
            self.planned, skipped, cycle[1] if self.cycle_times_s else 0.0, sample_time_s,
            missing, idle_is_ok,
        )  # fmt: skip
        values = [
            ("window_s", f"{duration_s:.3f}"),
            ("cycles_planned", str(self.planned)),
            ("cycles_skipped", str(skipped)),
            *((f"skipped_{reason}", str(n)) for reason, n in sorted(self.skipped.items())),
            ("solve_time_p50_s", repr(solve[0])),
            ("solve_time_max_s", repr(solve[1])),
            ("cycle_time_p50_s", repr(cycle[0])),
            ("cycle_time_max_s", repr(cycle[1])),
            *((f"{t}_age_s", f"{age:.4f}") for t, age in sorted(input_ages_s.items())),
            *((f"{t}_rate_hz", f"{n / duration_s:.2f}") for t, n in sorted(self.arrivals.items())),
            ("speed_sources", _counts(self.speed_sources)),
            ("lane_sources", _counts(self.lane_sources)),
        ]
        return level, message, values


def _counts(counter: Counter[str]) -> str:
    return ", ".join(f"{k}: {n}" for k, n in sorted(counter.items())) or "none"
