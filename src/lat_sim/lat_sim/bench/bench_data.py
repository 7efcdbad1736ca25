"""The benchmarks' own data: seeded synthetic sections with frozen generator settings.

Figures of different commits are comparable only on the same data, so the
benchmarks do not take the generator's defaults (which follow the lane model
as it evolves): every setting of ``lat_sim.data.synthetic.random_sections``
is written out here, and test_bench_data holds a fingerprint of the sections,
so that a change of the generator itself fails a test instead of silently
moving the figures. The values are those the benchmarks used up to issue 12
(the generator's defaults then), so the earlier figures in BENCHMARKS.md were
measured on these very sections.

- :func:`evaluator_sections`: 15-25 s sections for the evaluator figures;
- :func:`paper_stream`: an endless seeded stream of 20-60 s sections, cut into
  the paper's 795 s of training data (:func:`paper_size_sections`) or into
  pieces of it (:func:`paper_size_pieces`, to stream data sets that are not
  held whole).
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import count

import numpy as np

from lat_sim.closed_loop.section import PreparedSection
from lat_sim.data.synthetic import LaneEstimateNoise, random_sections

# Lane-estimate error of the bench data (LaneEstimateNoise's defaults up to issue 12).
NOISE = LaneEstimateNoise(
    offset_m=0.08,
    heading_rad=2e-3,
    curvature_1pm=1e-4,
    curvature_slope_1pm2=2e-6,
    correlation_time_s=1.0,
)
SPEED_KMH = (40.0, 100.0)
SAMPLE_TIME_S = 0.1
HORIZON_STEPS = 30
BOUNDED_U = 2e-3  # kappa_ddot bound of the bounded figures, 1/(m s^2): ~38 % of steps active
EVALUATOR_DURATION_S = (15.0, 25.0)
PAPER_DURATION_S = (20.0, 60.0)
PAPER_TRAIN_S = 795.0  # the paper's training data
PAPER_SEED = 42
_BATCH = 8  # sections per seed of the paper stream


def _sections(
    seed: int, count_: int, duration_s: tuple[float, float], u_bound: float
) -> list[PreparedSection]:
    return random_sections(
        seed,
        count_,
        duration_s=duration_s,
        speed_kmh=SPEED_KMH,
        noise=NOISE,
        sample_time_s=SAMPLE_TIME_S,
        horizon_steps=HORIZON_STEPS,
        u_bound=u_bound,
    )


def evaluator_sections(seed: int, count_: int, u_bound: float = np.inf) -> list[PreparedSection]:
    """``count_`` sections of 15-25 s (the evaluator figures' data)."""
    return _sections(seed, count_, EVALUATOR_DURATION_S, u_bound)


def paper_stream(seed: int = PAPER_SEED) -> Iterator[PreparedSection]:
    """Endless 20-60 s sections: batches of 8 from seeds ``seed``, ``seed + 1``, ..."""
    for batch in count():
        yield from _sections(seed + batch, _BATCH, PAPER_DURATION_S, np.inf)


def _duration(section: PreparedSection) -> float:
    return (section.steps - 1) * section.ts


def paper_size_sections(multiple: int, seed: int = PAPER_SEED) -> list[PreparedSection]:
    """The first ``multiple`` x 795 s of :func:`paper_stream` (at least that much)."""
    sections: list[PreparedSection] = []
    total = 0.0
    for section in paper_stream(seed):
        if total >= multiple * PAPER_TRAIN_S:
            break
        sections.append(section)
        total += _duration(section)
    return sections


def paper_size_pieces(
    multiple: int, piece_multiple: int = 1, seed: int = PAPER_SEED
) -> Iterator[list[PreparedSection]]:
    """``multiple`` x 795 s of :func:`paper_stream` in pieces of ``piece_multiple`` x
    795 s (at least), made one at a time so that only one piece is held."""
    if multiple < 1 or piece_multiple < 1:
        raise ValueError(f"multiples must be >= 1, got {multiple} and {piece_multiple}")
    stream = paper_stream(seed)
    total = 0.0
    while total < multiple * PAPER_TRAIN_S:
        piece: list[PreparedSection] = []
        target = min(total + piece_multiple * PAPER_TRAIN_S, multiple * PAPER_TRAIN_S)
        while total < target:
            section = next(stream)
            piece.append(section)
            total += _duration(section)
        yield piece
