"""The paper's protocol over several draws, summarised (issue 21, item 4).

A draw is one run of the protocol (every DCFP set tuned on train, judged on test) on one
split seed, or one dataset seed, of the same data model. A single draw's mean test change
is one sample of what the method gains: :func:`summarize_draws` gives the mean over draws
and its spread, so that a headline is read against it (issue 21 measured -19.9 % on one
draw and a mean of -14.4 % with a standard deviation of 7.9 points over six).

Definitions (the keys of ``experiment.json``'s ``summary``; changes are fractions, -0.1 is
-10 %):

- a draw's test change: the mean over its sets of each set's relative test change
  (``sum J_test(tuned) / sum J_test(DCFP) - 1``, as in report.json), the figure the paper
  gives as -4.13 % over its sets A-J;
- ``mean_test_change``: the mean of the draws' test changes;
- ``sd_test_change``: their sample standard deviation (ddof = 1; None for one draw), the
  spread between draws, not the standard error of the mean;
- ``improved_draws``: the draws whose test change is below 0;
- ``sets``: per set, the mean, sample standard deviation and count of improved draws of
  its own change, over the draws that hold it.

Several optimizers are summarised one at a time (one call per optimizer's changes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from lat_tuner.paper_sets import PAPER_RELATIVE_CHANGES_PERCENT

PAPER_MEAN_CHANGE_PERCENT = -4.13  # the paper's mean over A-J (7 of 10 improved)


class SetSummary(NamedTuple):
    """One set's change over the draws that hold it."""

    mean_test_change: float
    sd_test_change: float | None
    improved_draws: int
    draws: int


class DrawSummary(NamedTuple):
    """``experiment.json``'s ``summary`` (see the module docstring)."""

    draws: int
    mean_test_change: float
    sd_test_change: float | None
    improved_draws: int
    draw_test_changes: list[float]  # each draw's mean over its sets, in draw order
    improved_sets_per_draw: list[int]
    sets: dict[str, SetSummary]

    def as_json(self) -> dict[str, object]:
        return self._asdict() | {"sets": {n: s._asdict() for n, s in self.sets.items()}}


def _spread(values: Sequence[float]) -> float | None:
    """Sample standard deviation (ddof = 1), None for fewer than two values."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def summarize_draws(draws: Sequence[Mapping[str, float]]) -> DrawSummary:
    """The summary over draws, each draw given as set name -> its relative test change
    (fractions). Raises ValueError naming the draw and set of a non-finite change, or an
    empty draw."""
    if not draws:
        raise ValueError("a summary over draws needs at least one draw, got none")
    for index, draw in enumerate(draws):
        if not draw:
            raise ValueError(f"draw {index} holds no set")
        for name, change in draw.items():
            if not math.isfinite(change):
                raise ValueError(f"draw {index}, set {name}: test change is {change!r}")
    means = [float(np.mean(list(draw.values()))) for draw in draws]
    names = list(dict.fromkeys(name for draw in draws for name in draw))
    sets: dict[str, SetSummary] = {}
    for name in names:
        changes = [float(draw[name]) for draw in draws if name in draw]
        sets[name] = SetSummary(
            float(np.mean(changes)), _spread(changes), sum(c < 0 for c in changes), len(changes)
        )
    return DrawSummary(
        len(draws),
        float(np.mean(means)),
        _spread(means),
        sum(m < 0 for m in means),
        means,
        [sum(c < 0 for c in draw.values()) for draw in draws],
        sets,
    )


def _percent(value: float) -> str:
    return f"{100 * value:+.2f} %"


def _points(value: float | None) -> str:
    return "" if value is None else f"{100 * value:.2f} points"


def summary_markdown(summary: DrawSummary) -> str:
    """The summary as markdown: the headline beside the paper's, and a per-set table
    with the paper's change where the set is one of the paper's."""
    spread = (
        ""
        if summary.sd_test_change is None
        else f", standard deviation {_points(summary.sd_test_change)}"
    )
    lines = [
        f"Over {summary.draws} draws: mean test change "
        f"{_percent(summary.mean_test_change)}{spread}; "
        f"{summary.improved_draws} of {summary.draws} draws improved "
        f"(the paper, one draw: {PAPER_MEAN_CHANGE_PERCENT:+.2f} %, 7 of 10 sets improved).",
        "",
        "| set | mean test change | standard deviation | improved draws | paper's change |",
        "|---|---|---|---|---|",
    ]
    for name, figures in summary.sets.items():
        paper = PAPER_RELATIVE_CHANGES_PERCENT.get(name)
        lines.append(
            f"| {name} | {_percent(figures.mean_test_change)} | "
            f"{_points(figures.sd_test_change)} | "
            f"{figures.improved_draws} of {figures.draws} | "
            + ("" if paper is None else f"{paper:+.2f} %")
            + " |"
        )
    return "\n".join(lines)
