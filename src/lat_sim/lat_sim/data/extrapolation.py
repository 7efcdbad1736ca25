"""How much of the planned horizons lies beyond the lane estimates' view.

A lane estimate ends at its view range (or where ``prepare`` stopped reading a lane
that turns back, :mod:`lat_planner.lane_geometry`); a horizon that reaches farther
plans, from there on, against the reader's continuation of the estimate (its fitted
cubic, for at most ``LaneReaderOptions.max_continuation_m`` beyond the last point;
``prepare`` cuts a row whose horizon needs more: ``lane_too_short``). Prepared
sections carry, per row and horizon point, how far the point lies beyond the
estimate's last point (``PreparedSection.horizon_outside_m``, > 0 beyond). This
module sums that up per section and over sections: the share of horizon points
beyond the view and the largest distance extrapolated, for ``prepare.json`` and for
the tuner's report, which warns ``extrapolated`` when the share exceeds
:data:`EXTRAPOLATED_SHARE`.

Points before the estimate's first point (the few metres between the vehicle and
where a camera's lane starts, continued for at most ``max_backward_m``) are counted
apart (``before_view_points``): every row starts there on a camera's lane, and the
fit's first piece reads those metres well (:mod:`lat_planner.lane_geometry`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from lat_sim.closed_loop.section import PreparedSection

__all__ = [
    "EXTRAPOLATED_SHARE",
    "ExtrapolationSummary",
    "SectionExtrapolation",
    "extrapolation_summary",
    "section_extrapolation",
]

#: The share of horizon points beyond the view above which a report warns
#: ``extrapolated`` (issue 21): beyond a tenth, the continuation is a visible part of J.
EXTRAPOLATED_SHARE = 0.10


class SectionExtrapolation(NamedTuple):
    """One section's horizon points against its lane estimates' view.

    Attributes:
        name: the section.
        horizon_points: rows x (N + 1).
        beyond_view_points: points beyond the last point of their row's estimate.
        before_view_points: points before its first point.
        max_beyond_view_m: the largest distance beyond the last point, m (0 if none).
    """

    name: str
    horizon_points: int
    beyond_view_points: int
    before_view_points: int
    max_beyond_view_m: float

    @property
    def beyond_view_share(self) -> float:
        """beyond_view_points / horizon_points."""
        return self.beyond_view_points / self.horizon_points

    def as_dict(self) -> dict[str, object]:
        return self._asdict() | {"beyond_view_share": self.beyond_view_share}


class ExtrapolationSummary(NamedTuple):
    """Sections' horizon points against the view, each and over all of them.

    Attributes:
        sections: each section that carries ``horizon_outside_m``.
        unknown: the names of the sections that do not (prepared before it was
            written, or synthetic): they are in no figure.
    """

    sections: list[SectionExtrapolation]
    unknown: list[str]

    @property
    def horizon_points(self) -> int:
        return sum(s.horizon_points for s in self.sections)

    @property
    def beyond_view_points(self) -> int:
        return sum(s.beyond_view_points for s in self.sections)

    @property
    def beyond_view_share(self) -> float | None:
        """The share over all known sections' points (None if no section is known)."""
        points = self.horizon_points
        return self.beyond_view_points / points if points else None

    @property
    def max_beyond_view_m(self) -> float | None:
        return max((s.max_beyond_view_m for s in self.sections), default=None)

    def as_dict(self) -> dict[str, object]:
        """For JSON: the overall figures, each section's, and the unknown sections."""
        return {
            "horizon_points": self.horizon_points,
            "beyond_view_points": self.beyond_view_points,
            "beyond_view_share": self.beyond_view_share,
            "max_beyond_view_m": self.max_beyond_view_m,
            "warning_share": EXTRAPOLATED_SHARE,
            "sections": [s.as_dict() for s in self.sections],
            "unknown_sections": list(self.unknown),
        }


def section_extrapolation(section: PreparedSection) -> SectionExtrapolation | None:
    """The section's figures, or None if it does not carry ``horizon_outside_m``."""
    outside = section.horizon_outside_m
    if outside is None:
        return None
    beyond = outside > 0.0
    return SectionExtrapolation(
        name=section.name,
        horizon_points=int(outside.size),
        beyond_view_points=int(np.count_nonzero(beyond)),
        before_view_points=int(np.count_nonzero(outside < 0.0)),
        max_beyond_view_m=float(outside.max(initial=0.0)),
    )


def extrapolation_summary(sections: Sequence[PreparedSection]) -> ExtrapolationSummary:
    """The figures of ``sections``, each and over all (a pure function of the sections)."""
    known: list[SectionExtrapolation] = []
    unknown: list[str] = []
    for section in sections:
        figures = section_extrapolation(section)
        if figures is None:
            unknown.append(section.name)
        else:
            known.append(figures)
    return ExtrapolationSummary(known, unknown)
