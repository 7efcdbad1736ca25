"""What a search returns, the same for DE and CMA-ES."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lat_tuner.search.checkpoint import Generation


class SearchOutcome(NamedTuple):
    """The best candidate and its cost, the counts, the stop reason and the history."""

    variables: NDArray[np.float64]
    cost: float
    generations: int
    evaluations: int  # candidate evaluations (objective rows), all generations
    converged: bool
    message: str
    history: list[Generation]
    elapsed_s: float
