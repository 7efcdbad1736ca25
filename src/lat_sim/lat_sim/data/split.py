"""Train/test split by whole sections with matching state distributions.

The paper split its 927 s into 795 s of training and 132 s of test data "such
that their state distributions match". Here: among seeded random assignments
of whole sections whose test share of the duration is within tolerance of
the target, the one with the smallest largest two-sample Kolmogorov-Smirnov
statistic (scipy ``ks_2samp``) over the states wins. The states compared are
the speed, the true curvature and curvature rate, and the reference switch
offset (the lane-estimate error at the vehicle); the orientation is left out
because its absolute value depends only on where the road points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Generic, NamedTuple, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray
from scipy.stats import ks_2samp

from lat_sim.closed_loop.section import PreparedSection
from lat_sim.errors import SimError

PAPER_TEST_FRACTION = 132.0 / 927.0
STATE_COLUMNS = ("speed_mps", "curvature_1pm", "curvature_rate_1pms", "delta_d_m")


class SplitError(SimError, ValueError):
    """The sections cannot be split as asked."""


class StateStatistic(NamedTuple):
    state: str
    ks_statistic: float
    p_value: float


class SplitMember(Protocol):
    """What the split reads of a section (a PreparedSection, or its SectionDigest)."""

    @property
    def name(self) -> str: ...
    @property
    def steps(self) -> int: ...
    @property
    def ts(self) -> float: ...
    @property
    def v_sim(self) -> NDArray[np.float64]: ...
    @property
    def ref_true(self) -> NDArray[np.float64]: ...
    @property
    def delta_d(self) -> NDArray[np.float64]: ...


Member = TypeVar("Member", bound=SplitMember)


@dataclass(frozen=True)
class SectionDigest:
    """The part of a section the split reads: ``prepare`` keeps this of each section it
    has written already, not the section (a long drive's sections would not fit)."""

    name: str
    steps: int
    ts: float
    v_sim: NDArray[np.float64]
    ref_true: NDArray[np.float64]
    delta_d: NDArray[np.float64]

    @classmethod
    def of(cls, section: PreparedSection) -> SectionDigest:
        return cls(
            section.name,
            section.steps,
            section.ts,
            section.v_sim.copy(),
            section.ref_true.copy(),
            section.delta_d.copy(),
        )


class Split(NamedTuple, Generic[Member]):
    train: list[Member]
    test: list[Member]
    statistics: list[StateStatistic]
    train_duration_s: float
    test_duration_s: float


def section_states(section: SplitMember) -> NDArray[np.float64]:
    """(M, 4) rows of the compared states (see STATE_COLUMNS)."""
    return np.column_stack(
        [section.v_sim, section.ref_true[:, 1], section.ref_true[:, 2], section.delta_d]
    )


def duration_s(section: SplitMember) -> float:
    return (section.steps - 1) * section.ts


def compare_states(
    train: Sequence[SplitMember], test: Sequence[SplitMember]
) -> list[StateStatistic]:
    """KS statistic and p-value per state between two sets of sections."""
    return _compare(
        np.vstack([section_states(s) for s in train]),
        np.vstack([section_states(s) for s in test]),
        method="auto",
    )


def _compare(a: NDArray[np.float64], b: NDArray[np.float64], method: str) -> list[StateStatistic]:
    out = []
    for i, name in enumerate(STATE_COLUMNS):
        result = ks_2samp(a[:, i], b[:, i], method=method)
        out.append(StateStatistic(name, float(result.statistic), float(result.pvalue)))
    return out


def split_sections(
    sections: Sequence[Member],
    test_fraction: float = PAPER_TEST_FRACTION,
    seed: int = 0,
    trials: int = 400,
    tolerance: float = 0.25,
) -> Split[Member]:
    """Best of ``trials`` seeded assignments (see the module docstring).

    ``tolerance`` is the allowed relative deviation of the test share from
    ``test_fraction``; if no assignment meets it, the closest share wins.
    """
    if len(sections) < 2:
        raise SplitError(f"a train/test split needs at least 2 sections, got {len(sections)}")
    if trials < 1:
        raise SplitError(f"trials must be >= 1, got {trials}")
    if not 0.0 < test_fraction < 1.0:
        raise SplitError(f"test fraction must be in (0, 1), got {test_fraction}")
    durations = np.array([duration_s(s) for s in sections])
    total = float(durations.sum())
    states = [section_states(s) for s in sections]
    rng = np.random.default_rng(seed)
    best_key: tuple[float, float] | None = None
    is_test = np.zeros(len(sections), dtype=bool)
    tried: set[bytes] = set()
    for _ in range(trials):
        order = rng.permutation(len(sections))
        # Fill the test set in random order up to about the target share.
        share = np.cumsum(durations[order]) / total
        count = np.searchsorted(share, test_fraction) + rng.integers(0, 2)
        candidate = np.zeros(len(sections), dtype=bool)
        candidate[order[: int(np.clip(count, 1, len(sections) - 1))]] = True
        deviation = abs(durations[candidate].sum() / total - test_fraction) / test_fraction
        excess = max(deviation - tolerance, 0.0)
        if best_key is not None and excess > best_key[0]:
            continue
        # An assignment drawn again has the key it had, and best_key has only fallen since:
        # it cannot win (few sections have few assignments: most trials repeat one).
        if candidate.tobytes() in tried:
            continue
        tried.add(candidate.tobytes())
        train_states = np.vstack([x for x, t in zip(states, candidate, strict=True) if not t])
        test_states = np.vstack([x for x, t in zip(states, candidate, strict=True) if t])
        # The asymptotic p-value is enough to rank; only the statistic counts.
        key = (
            excess,
            max(stat.ks_statistic for stat in _compare(train_states, test_states, "asymp")),
        )
        if best_key is None or key < best_key:
            best_key, is_test = key, candidate
    train = [s for s, t in zip(sections, is_test, strict=True) if not t]
    test = [s for s, t in zip(sections, is_test, strict=True) if t]
    return Split(
        train,
        test,
        compare_states(train, test),
        float(durations[~is_test].sum()),
        float(durations[is_test].sum()),
    )
