"""report.json's ``warnings``: what makes a tuning's result less than it looks (issue 21).

One function, :func:`report_warnings`, runs every check of :data:`CHECKS` over one
:class:`WarningFacts` and returns ``[ReportWarning(kind, message), ...]``. A check reads
only the facts it needs and says nothing when they are absent (None), so a report made
without closed loops (``write_summary``) runs the same checks with fewer facts. Adding a
kind is one function ``(facts) -> list[ReportWarning]`` appended to :data:`CHECKS`, and
a field of :class:`WarningFacts` for what it reads if that is new.

Kinds here:

- ``small_split``: the test set has fewer than 3 sections, or its share of the duration
  differs from the requested share by more than 5 points (a split by whole sections of a
  few drives cannot come close); silent when no test set was asked for.
- ``cost_concentrated``: in a split, for a planner, the fewest rows that hold more than
  half of the summed stage costs (the terms of eq. 11) are fewer than 5 % of its rows:
  the tuning then optimises those few rows (a start-up transient, one bad lane estimate).
- ``extrapolated``: more than 10 % of the horizon points of the sections lie beyond the
  lane estimate's view (the reference there follows the continuation rule, not a
  measurement); fed per section by whoever knows the figures.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from lat_sim.data.extrapolation import (
    EXTRAPOLATED_SHARE,  # one threshold: prepare's and the report's
)
from numpy.typing import NDArray

MIN_TEST_SECTIONS = 3
SHARE_TOLERANCE = 0.05  # 5 points of the duration
CONCENTRATED_ROW_SHARE = 0.05  # half of J in fewer than 5 % of the rows


class ReportWarning(NamedTuple):
    kind: str
    message: str

    def as_json(self) -> dict[str, str]:
        return {"kind": self.kind, "message": self.message}


class SplitFacts(NamedTuple):
    """What the split gave: test sections, their share of the duration, and the share
    asked for (None: the split was given as train/ and test/ folders; 0: no test set)."""

    test_sections: int
    test_share: float
    requested_share: float | None


class SectionStageCosts(NamedTuple):
    """One section's stage costs (eq. 11's terms per row k) of one planner's closed loop."""

    name: str
    t_s: NDArray[np.float64]  # time of row k from the section's first row, s
    costs: NDArray[np.float64]  # (M,)


class SectionBeyondView(NamedTuple):
    """Of one section's horizon points (rows times N+1), the share beyond the view: the
    two figures of lat_sim's ``SectionExtrapolation`` this check reads."""

    name: str
    share_beyond_view: float
    points: int


@dataclass(frozen=True)
class WarningFacts:
    """Everything the checks read; None where a report does not have it."""

    split: SplitFacts | None = None
    # split ("train", "test") -> planner ("DCFP planner", ...) -> its sections' stage costs
    stage_costs: Mapping[str, Mapping[str, Sequence[SectionStageCosts]]] | None = None
    extrapolation: Sequence[SectionBeyondView] | None = None


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" + ("" if count == 1 else "s")


def small_split(facts: WarningFacts) -> list[ReportWarning]:
    """``small_split``: fewer than 3 test sections, or a test share more than 5 points
    off the requested one."""
    split = facts.split
    if split is None or split.requested_share == 0.0:
        return []
    reasons = []
    if split.test_sections < MIN_TEST_SECTIONS:
        reasons.append(
            f"the test set has {_plural(split.test_sections, 'section')} "
            f"(fewer than {MIN_TEST_SECTIONS}): its J and test_change rest on "
            + ("it alone" if split.test_sections == 1 else "so few")
        )
    requested = split.requested_share
    if requested is not None and abs(split.test_share - requested) > SHARE_TOLERANCE:
        reasons.append(
            f"the test set holds {100 * split.test_share:.1f} % of the duration, "
            f"{100 * requested:.1f} % was asked for (whole sections cannot be split closer)"
        )
    if not reasons:
        return []
    return [ReportWarning("small_split", "; ".join(reasons) + "; give more or longer drives")]


class Concentration(NamedTuple):
    """The fewest rows that hold more than half of a set of stage costs, and where most
    of their cost lies: ``section`` from ``t_from_s`` to ``t_to_s`` (its own time)."""

    rows_holding_half: int
    rows: int
    section: str
    t_from_s: float
    t_to_s: float
    section_share_of_those: float  # of those rows' summed cost, the part in ``section``


def cost_concentration(sections: Sequence[SectionStageCosts]) -> Concentration | None:
    """The rows with the largest stage costs, taken largest first until their sum
    exceeds half of the total (None for no rows or a total that is not positive)."""
    if not sections:
        return None
    costs = np.concatenate([s.costs for s in sections])
    total = float(costs.sum())
    if costs.size == 0 or not np.isfinite(total) or total <= 0.0:
        return None
    order = np.argsort(-costs, kind="stable")
    cumulative = np.cumsum(costs[order])
    count = min(int(np.searchsorted(cumulative, 0.5 * total, side="right")) + 1, costs.size)
    owner = np.concatenate([np.full(s.costs.size, i) for i, s in enumerate(sections)])
    top = order[:count]
    by_section = np.bincount(owner[top], weights=costs[top], minlength=len(sections))
    main = int(np.argmax(by_section))
    times = np.concatenate([s.t_s for s in sections])[top[owner[top] == main]]
    return Concentration(
        count,
        int(costs.size),
        sections[main].name,
        float(times.min()),
        float(times.max()),
        float(by_section[main] / by_section.sum()),
    )


def cost_concentrated(facts: WarningFacts) -> list[ReportWarning]:
    """``cost_concentrated``: per split and planner, half of J in fewer than 5 % of rows."""
    if facts.stage_costs is None:
        return []
    out = []
    for split, planners in facts.stage_costs.items():
        for planner, sections in planners.items():
            found = cost_concentration(sections)
            if found is None or found.rows_holding_half >= CONCENTRATED_ROW_SHARE * found.rows:
                continue
            out.append(
                ReportWarning(
                    "cost_concentrated",
                    f"{split} J of the {planner}: {found.rows_holding_half} of {found.rows} "
                    f"rows ({100 * found.rows_holding_half / found.rows:.2g} %, limit "
                    f"{100 * CONCENTRATED_ROW_SHARE:g} %) hold more than half of it, "
                    f"{100 * found.section_share_of_those:.0f} % of that in section "
                    f"{found.section} at t = {found.t_from_s:.1f}-{found.t_to_s:.1f} s: "
                    "the tuning optimises those rows",
                )
            )
    return out


def extrapolated(facts: WarningFacts) -> list[ReportWarning]:
    """``extrapolated``: more than 10 % of all horizon points beyond the view (the
    sections over 10 % are named, the worst first)."""
    sections = facts.extrapolation
    if not sections:
        return []
    points = sum(s.points for s in sections)
    if points <= 0:
        return []
    share = sum(s.share_beyond_view * s.points for s in sections) / points
    if share <= EXTRAPOLATED_SHARE:
        return []
    worst = sorted(
        (s for s in sections if s.share_beyond_view > EXTRAPOLATED_SHARE),
        key=lambda s: -s.share_beyond_view,
    )
    named = ", ".join(f"{s.name} {100 * s.share_beyond_view:.0f} %" for s in worst[:3])
    more = f" and {len(worst) - 3} more" if len(worst) > 3 else ""
    return [
        ReportWarning(
            "extrapolated",
            f"{100 * share:.1f} % of the horizon points lie beyond the lane estimate's view "
            f"(limit {100 * EXTRAPOLATED_SHARE:g} %); there the reference is extrapolated, "
            f"not measured: {named}{more}",
        )
    ]


Check = Callable[[WarningFacts], list[ReportWarning]]
CHECKS: tuple[Check, ...] = (small_split, cost_concentrated, extrapolated)


def report_warnings(facts: WarningFacts, checks: Sequence[Check] = CHECKS) -> list[ReportWarning]:
    """Every check's warnings, in the order of ``checks``."""
    return [warning for check in checks for warning in check(facts)]
