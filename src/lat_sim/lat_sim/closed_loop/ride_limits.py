"""Comfort and safety limits on the driving dynamics of a closed loop (issue 23); no ROS.

A limit is an upper bound ``NAME <= VALUE`` on one of the report's driving-dynamics
figures (:mod:`lat_sim.closed_loop.driving_dynamics`) of the *simulated* drive, pooled
over the rows of a split (the rows J counts, so ``--settle`` applies):

==========================  ======  ==================================================
name                        unit    figure
==========================  ======  ==================================================
lateral_acceleration_rms    m/s^2   ``sqrt(mean(a_lat^2))``
lateral_acceleration_peak   m/s^2   ``max |a_lat|``
lateral_jerk_rms            m/s^3   ``sqrt(mean(j_lat^2))``
lateral_jerk_peak           m/s^3   ``max |j_lat|``
offset_peak                 m       ``max |d|``
time_outside_offset         s       ``Ts * #{k : |d_k| > offset_limit_m}``
==========================  ======  ==================================================

The evaluators do not keep the rows of every candidate: per (candidate, section) they
return the six *ride sums* (:data:`RIDE_SUMS`: sums of squares and maxima), from which
:func:`figures_from_sums` pools the figures exactly as the report pools the rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_sim.closed_loop.driving_dynamics import DrivingDynamics, SectionDynamics

LIMIT_UNITS = {
    "lateral_acceleration_rms": "m/s^2",
    "lateral_acceleration_peak": "m/s^2",
    "lateral_jerk_rms": "m/s^3",
    "lateral_jerk_peak": "m/s^3",
    "offset_peak": "m",
    "time_outside_offset": "s",
}
LIMIT_NAMES = tuple(LIMIT_UNITS)

# Columns of the per-(candidate, section) ride sums the kernels return (pair_kernel's order).
RIDE_SUMS = (
    "sum_sq_lateral_acceleration",
    "max_abs_lateral_acceleration",
    "sum_sq_lateral_jerk",
    "max_abs_lateral_jerk",
    "max_abs_lateral_offset",
    "rows_outside_offset",
)


class RideLimit(NamedTuple):
    """An upper limit: the figure ``name`` (one of :data:`LIMIT_NAMES`) at most ``value``."""

    name: str
    value: float

    def as_text(self) -> str:
        return f"{self.name}={self.value:g}"


def parse_limit(text: str) -> RideLimit:
    """``NAME=VALUE`` (``--limit``) to a :class:`RideLimit`; ValueError naming the valid names."""
    name, sep, value_text = text.partition("=")
    name = name.strip()
    valid = ", ".join(LIMIT_NAMES)
    if not sep or not name:
        raise ValueError(f"limit {text!r}: give NAME=VALUE with NAME one of {valid}")
    if name not in LIMIT_UNITS:
        raise ValueError(f"limit {text!r}: unknown figure {name!r}; valid names: {valid}")
    try:
        value = float(value_text)
    except ValueError:
        raise ValueError(f"limit {text!r}: {value_text.strip()!r} is not a number") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(
            f"limit {text!r}: the limit must be a finite number > 0 {LIMIT_UNITS[name]}"
        )
    return RideLimit(name, value)


def check_limits(limits: Sequence[RideLimit]) -> tuple[RideLimit, ...]:
    """The limits in a canonical order (that of :data:`LIMIT_NAMES`); each name once."""
    names = [limit.name for limit in limits]
    for name in names:
        if name not in LIMIT_UNITS:
            raise ValueError(f"unknown limit {name!r}; valid names: {', '.join(LIMIT_NAMES)}")
        if names.count(name) > 1:
            raise ValueError(f"--limit {name} is given twice; give each figure once")
    return tuple(sorted(limits, key=lambda limit: LIMIT_NAMES.index(limit.name)))


def figures_from_sums(
    ride: NDArray[np.float64], rows: NDArray[np.int64], ts: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The figures (columns in :data:`LIMIT_NAMES` order) of each candidate, pooled over the
    sections: ``ride`` (P, S, 6) ride sums, ``rows`` (S,) the rows each section's sums
    count, ``ts`` (S,) its sample time (s)."""
    ride = np.asarray(ride, dtype=np.float64)
    total_rows = float(np.sum(rows))
    with np.errstate(over="ignore", invalid="ignore"):
        return np.stack(
            [
                np.sqrt(ride[:, :, 0].sum(axis=1) / total_rows),
                ride[:, :, 1].max(axis=1),
                np.sqrt(ride[:, :, 2].sum(axis=1) / total_rows),
                ride[:, :, 3].max(axis=1),
                ride[:, :, 4].max(axis=1),
                ride[:, :, 5] @ np.asarray(ts, dtype=np.float64),
            ],
            axis=1,
        )


def sums_of_drive(drive: SectionDynamics, offset_limit_m: float) -> NDArray[np.float64]:
    """The six ride sums of one section's driving-dynamics rows (the reference evaluator's
    form of what the kernels accumulate)."""
    a_lat, j_lat = drive.lateral_accel_mps2, drive.lateral_jerk_mps3
    offset = np.abs(drive.lateral_offset_m)
    return np.array(
        [
            np.sum(np.square(a_lat)),
            np.max(np.abs(a_lat)),
            np.sum(np.square(j_lat)),
            np.max(np.abs(j_lat)),
            np.max(offset),
            float(np.count_nonzero(offset > offset_limit_m)),
        ]
    )


def figures_of_dynamics(dynamics: DrivingDynamics) -> dict[str, float]:
    """The limited figures as the report's driving-dynamics block gives them."""
    return {
        "lateral_acceleration_rms": dynamics.lateral_acceleration_mps2.rms,
        "lateral_acceleration_peak": dynamics.lateral_acceleration_mps2.peak_abs,
        "lateral_jerk_rms": dynamics.lateral_jerk_mps3.rms,
        "lateral_jerk_peak": dynamics.lateral_jerk_mps3.peak_abs,
        "offset_peak": dynamics.peak_abs_lateral_offset_m,
        "time_outside_offset": dynamics.time_outside_offset_s,
    }


def total_violation(
    figures: NDArray[np.float64], limits: Sequence[RideLimit]
) -> NDArray[np.float64]:
    """Each candidate's total relative violation ``sum_i max(0, figure_i / limit_i - 1)``
    (0: every limit held); ``figures`` (P, 6) in :data:`LIMIT_NAMES` order. A figure that
    is not a number (a diverged loop) violates by +inf."""
    figures = np.atleast_2d(np.asarray(figures, dtype=np.float64))
    out = np.zeros(figures.shape[0])
    with np.errstate(over="ignore", invalid="ignore"):
        for limit in limits:
            column = figures[:, LIMIT_NAMES.index(limit.name)]
            excess = np.where(np.isnan(column), np.inf, column / limit.value - 1.0)
            out += np.maximum(excess, 0.0)
    return out
