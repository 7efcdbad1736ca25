"""The saved state of an optimizer, as plain arrays: what goes into ``checkpoint.npz``.

Shared by the adapters of both optimizers (:mod:`lat_tuner.search.scipy_de_state`,
:mod:`lat_tuner.search.cmaes_state`); imports nothing internal.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

from numpy.typing import NDArray


class SolverState(NamedTuple):
    """An optimizer's saved attributes as plain arrays.

    ``arrays``: attribute -> array; ``kinds``: attribute -> how to turn the
    array back into the attribute's type (each adapter names its kinds);
    ``rng_state``: the random generator's state as a JSON-able dict;
    ``library_version``: the release of the library the state was taken from
    (scipy for DE, cmaes for CMA-ES): a state does not carry over to another.
    """

    arrays: dict[str, NDArray[Any]]
    kinds: dict[str, str]
    rng_state: Mapping[str, Any]
    library_version: str
