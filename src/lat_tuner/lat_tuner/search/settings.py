"""Settings of the two searches: differential evolution (scipy's names and
meaning) and CMA-ES (the ``cmaes`` package).

Each is one frozen value, validated when made: a bad setting is refused before
any candidate is evaluated, with the valid range in the message. ``optimizer``
(a class attribute, not a field) names the search a settings value is for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from lat_tuner.errors import SettingsError
from lat_tuner.search.feasibility import judged_by_tol

STRATEGIES = (
    "best1bin",
    "best1exp",
    "rand1bin",
    "rand1exp",
    "rand2bin",
    "rand2exp",
    "randtobest1bin",
    "randtobest1exp",
    "currenttobest1bin",
    "currenttobest1exp",
    "best2exp",
    "best2bin",
)
INITS = ("latinhypercube", "random", "sobol", "halton")


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class DESettings:
    """Differential evolution settings.

    ``popsize``: population = popsize x the number of search variables (5).
    ``maxiter``: generations at most. ``tol``, ``atol``: stop when the standard
    deviation of the population's costs is <= atol + tol * |mean cost|.
    ``mutation``: the differential weight F, a number in [0, 2), or a pair
    (min, max) in [0, 2) to draw F anew each generation (dithering).
    ``recombination``: crossover probability in [0, 1]. ``init``: how the first
    population is drawn. ``seed``: of the search's random generator (numpy
    ``default_rng``); the whole search is a function of the settings and the
    objective. No gradient polish: the search ends with the best member.
    """

    optimizer: ClassVar[str] = "de"  # the name in --optimizer, checkpoints and reports
    label: ClassVar[str] = "DE"  # short, for progress bars and tables
    full_name: ClassVar[str] = "differential evolution"
    method: ClassVar[str] = (  # what the search is, as the report says it
        "differential evolution: scipy's DifferentialEvolutionSolver stepped a "
        "generation at a time (vectorized, deferred updating, no polish)"
    )

    seed: int = 0
    popsize: int = 15
    maxiter: int = 100
    tol: float = 0.01
    atol: float = 0.0
    strategy: str = "best1bin"
    mutation: float | tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    init: str = "latinhypercube"

    def __post_init__(self) -> None:
        _check_common(self)
        if not _is_int(self.popsize) or self.popsize < 1:
            raise SettingsError(f"popsize must be an integer >= 1, got {self.popsize!r}")
        if self.strategy not in STRATEGIES:
            raise SettingsError(f"strategy {self.strategy!r} is not one of {', '.join(STRATEGIES)}")
        mutation = self.mutation
        if isinstance(mutation, (list, tuple)):
            if len(mutation) != 2 or not all(_is_real(m) and 0 <= m < 2 for m in mutation):
                raise SettingsError(
                    f"mutation must be a number in [0, 2) or a pair (min, max) in [0, 2), "
                    f"got {mutation!r}"
                )
            if mutation[0] > mutation[1]:
                raise SettingsError(f"mutation (min, max) needs min <= max, got {mutation!r}")
            object.__setattr__(self, "mutation", (float(mutation[0]), float(mutation[1])))
        elif not _is_real(mutation) or not 0 <= mutation < 2:
            raise SettingsError(
                f"mutation must be a number in [0, 2) or a pair (min, max) in [0, 2), "
                f"got {mutation!r}"
            )
        else:
            object.__setattr__(self, "mutation", float(mutation))
        if not _is_real(self.recombination) or not 0 <= self.recombination <= 1:
            raise SettingsError(
                f"recombination must be a number in [0, 1], got {self.recombination!r}"
            )
        if self.init not in INITS:
            raise SettingsError(f"init {self.init!r} is not one of {', '.join(INITS)}")


def _check_common(settings: DESettings | CMAESSettings) -> None:
    """seed, maxiter, tol and atol: the same meaning and range for both searches."""
    if not _is_int(settings.seed) or settings.seed < 0:
        raise SettingsError(f"seed must be an integer >= 0, got {settings.seed!r}")
    if not _is_int(settings.maxiter) or settings.maxiter < 1:
        raise SettingsError(f"maxiter must be an integer >= 1, got {settings.maxiter!r}")
    for name in ("tol", "atol"):
        value = getattr(settings, name)
        if not _is_real(value) or value < 0:
            raise SettingsError(f"{name} must be a finite number >= 0, got {value!r}")


def spread_converged(
    costs: NDArray[np.float64], settings: DESettings | CMAESSettings
) -> tuple[bool, float]:
    """The stopping rule of both searches on one generation's costs (scipy's DE rule):
    std <= atol + tol |mean|; and the convergence figure tol / (std / |mean|).

    A generation with a diverged candidate (cost the largest float: its mean
    and spread overflow to inf) has not converged, though inf <= inf holds
    (scipy's own ``converged()`` says it has, and would end the search). With limits
    only the feasible candidates are judged (:func:`lat_tuner.search.feasibility.
    judged_by_tol`); a generation without one has not converged."""
    costs = judged_by_tol(costs)
    if costs.size == 0:
        return False, 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        mean, spread = float(np.mean(costs)), float(np.std(costs))
        converged = math.isfinite(spread) and spread <= settings.atol + settings.tol * abs(mean)
        relative = spread / abs(mean) if mean != 0 else math.inf
        convergence = settings.tol / (relative + np.finfo(float).eps)
    return bool(converged), float(convergence)


CMAES_SEED_LIMIT = 2**32  # cmaes seeds numpy's RandomState: 0 <= seed < 2**32


@dataclass(frozen=True)
class CMAESSettings:
    """CMA-ES settings (``cmaes.CMA`` over the box, the box as its bounds).

    ``popsize``: population = popsize x the number of search variables (5),
    as for DE; None: cmaes's default 4 + floor(3 ln 5) = 8. ``maxiter``:
    generations at most. ``tol``, ``atol``: stop when the standard deviation
    of a generation's costs is <= atol + tol * |mean cost| (DE's rule), or
    when cmaes's own ``should_stop`` says so. ``sigma0``: the initial step
    size as a share of each variable's range (the initial covariance is the
    box's widths squared, so 0.2 is 3.2 decades of a weight and 0.1 of beta).
    ``seed``: of cmaes's random generator (numpy ``RandomState``), in
    [0, 2**32). The search starts with its mean at the start point (the DCFP,
    beta = 1) and ends with the best candidate it evaluated.
    """

    optimizer: ClassVar[str] = "cmaes"  # the name in --optimizer, checkpoints and reports
    label: ClassVar[str] = "CMA-ES"
    full_name: ClassVar[str] = "CMA-ES"
    method: ClassVar[str] = (
        "CMA-ES: cmaes.CMA asked for a whole population per generation, evaluated at once, "
        "with the box as its bounds; the result is the best candidate evaluated"
    )

    seed: int = 0
    popsize: int | None = None
    maxiter: int = 100
    tol: float = 0.01
    atol: float = 0.0
    sigma0: float = 0.2

    def __post_init__(self) -> None:
        _check_common(self)
        if self.seed >= CMAES_SEED_LIMIT:
            raise SettingsError(
                f"seed must be < 2**32 for CMA-ES (numpy RandomState), got {self.seed!r}"
            )
        if self.popsize is not None and (not _is_int(self.popsize) or self.popsize < 1):
            raise SettingsError(f"popsize must be an integer >= 1, got {self.popsize!r}")
        if not _is_real(self.sigma0) or not 0 < self.sigma0 <= 1:
            raise SettingsError(f"sigma0 must be a number in (0, 1], got {self.sigma0!r}")
        object.__setattr__(self, "sigma0", float(self.sigma0))
        for name in ("tol", "atol"):
            object.__setattr__(self, name, float(getattr(self, name)))


SearchSettings = DESettings | CMAESSettings
SETTINGS_TYPES: tuple[type[DESettings], type[CMAESSettings]] = (DESettings, CMAESSettings)
OPTIMIZER_NAMES: tuple[str, ...] = tuple(t.optimizer for t in SETTINGS_TYPES)
FULL_NAMES: dict[str, str] = {t.optimizer: t.full_name for t in SETTINGS_TYPES}
