"""The relative test change of the tuned planner with a 95 % interval (issue 21, item 4).

The change is the ratio of summed test costs (eq. 11 summed over sections) minus 1,
``sum_s J_s(tuned) / sum_s J_s(DCFP) - 1``: ``costs.test.relative_change`` of report.json.
Its interval comes from a paired bootstrap over whole test sections
(``scipy.stats.bootstrap`` with ``paired=True``): every resample draws sections with
replacement and takes the same sections for both planners, so what the two planners share
(a hard section is hard for both) does not widen the interval. Sections, not rows, are the
units because the rows of a section are strongly correlated (one road, one lane estimate
error), and the split puts whole sections into test.

Method: the percentile interval. With the handful of test sections a tuning has (one to
about ten), BCa's acceleration rests on as many leave-one-out values and its bias
correction on the share of resamples below the estimate, both coarse; the percentile
interval stays inside the range of the resampled ratios and is what one can check by hand
(``np.percentile`` of the ratios of resampled sums). It is a statement about these
sections: it does not see what the drives have in common (the same roads, one car).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.stats import bootstrap

CONFIDENCE = 0.95
# scipy's default. Over 20 seeds the ends moved by up to 0.4 points for 10-30 made-up
# sections, not at all for 4 (their few distinct resamples all occur): the seed is recorded.
RESAMPLES = 9999
METHOD = "percentile"
MIN_SECTIONS = 2  # one section has no spread to resample


class ChangeInterval(NamedTuple):
    """report.json's ``test_change``: the relative change and its 95 % interval."""

    relative: float | None  # None: no test set
    ci95: tuple[float, float] | None  # None: fewer than MIN_SECTIONS test sections
    method: str
    resamples: int
    sections: int
    seed: int

    def as_json(self) -> dict[str, object]:
        return {
            "relative": self.relative,
            "ci95": None if self.ci95 is None else list(self.ci95),
            "method": f"paired bootstrap over whole test sections, {self.method} interval",
            "resamples": self.resamples,
            "sections": self.sections,
            "seed": self.seed,
        }


def ratio_of_sums_change(
    before: NDArray[np.float64], after: NDArray[np.float64], axis: int = -1
) -> NDArray[np.float64]:
    """``sum(after) / sum(before) - 1`` along ``axis``: the relative change of a summed J."""
    return np.sum(after, axis=axis) / np.sum(before, axis=axis) - 1.0


def relative_change(before: float, after: float) -> float:
    """(after - before) / before, NaN for a zero ``before``: report.json's
    ``costs.<split>.relative_change``, written once here."""
    return (after - before) / before if before else float("nan")


def paired_change_interval(
    before: Sequence[float],
    after: Sequence[float],
    seed: int,
    resamples: int = RESAMPLES,
) -> ChangeInterval:
    """The relative change of summed J from per-section costs (``before``: the DCFP
    planner's J_s, ``after``: the tuned planner's, same sections in the same order) and
    its paired-bootstrap percentile interval (seeded with ``seed``; None with fewer than
    two sections). ``relative`` is :func:`relative_change` of the sums, so it equals
    ``costs.test.relative_change``."""
    a = np.asarray(before, dtype=float)
    b = np.asarray(after, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(
            f"per-section costs of both planners must be two lists of one length, got "
            f"{a.shape} and {b.shape}"
        )
    count = int(a.size)
    if count == 0:
        return ChangeInterval(None, None, METHOD, resamples, 0, seed)
    relative = relative_change(float(sum(before)), float(sum(after)))
    if count < MIN_SECTIONS:
        return ChangeInterval(relative, None, METHOD, resamples, count, seed)
    if np.allclose(b / a, b[0] / a[0], rtol=0.0, atol=1e-15):
        # Every section changed by the same ratio: every resample gives it (scipy would
        # call the distribution degenerate and answer NaN).
        return ChangeInterval(relative, (relative, relative), METHOD, resamples, count, seed)
    result = bootstrap(
        (a, b),
        ratio_of_sums_change,
        paired=True,
        vectorized=True,
        n_resamples=resamples,
        confidence_level=CONFIDENCE,
        method=METHOD,
        rng=np.random.default_rng(seed),
    )
    low, high = result.confidence_interval
    return ChangeInterval(relative, (float(low), float(high)), METHOD, resamples, count, seed)
