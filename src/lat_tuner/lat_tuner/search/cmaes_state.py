"""The one place that touches the state of ``cmaes.CMA`` (CMA-ES, the ``cmaes`` package).

``cmaes.CMA`` keeps its state in private attributes and pickles itself
without its random generator, so neither pickling nor its public properties
can resume a killed search exactly. This module builds the optimizer over the
tuner's box, and captures and restores its complete state, like
:mod:`lat_tuner.search.scipy_de_state` does for scipy's DE solver:

- every attribute of the optimizer's ``__dict__`` is in exactly one of the
  tables ``STATE`` (changes while searching: saved, and restored into a fresh
  optimizer), ``CONFIGURATION`` (fixed by the constructor's arguments: saved,
  and on restore compared with what the fresh optimizer was built with) and
  ``NOT_SAVED`` (empty for cmaes 0.13.1: it holds nothing that cannot be
  saved), each with the reason;
- the random generator (a numpy ``RandomState``) is saved as its
  ``get_state(legacy=False)``, the cached Gaussian included;
- ``RUN`` lists what the search loop keeps besides the optimizer (the last
  generation's candidates and costs, the best candidate so far);
- an attribute in no table (a cmaes release that adds state) is refused when
  capturing, and the adapter is pinned to the release it was written against
  (:data:`CMAES_VERSION`, also pinned in requirements.txt): another release
  is refused when an optimizer is built (``test_cmaes_state.py`` enumerates
  ``__dict__``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import version
from typing import Any

import numpy as np
from cmaes import CMA
from numpy.typing import NDArray

from lat_tuner.errors import CheckpointError, SolverVersionError, TunerError
from lat_tuner.search.settings import CMAESSettings
from lat_tuner.search.state import SolverState

_PACKAGE = "cmaes"  # the distribution whose version a checkpoint records

CMAES_VERSION = "0.13.1"
MT19937_KEY_LENGTH = 624

# Attribute -> why it is saved and restored.
STATE: dict[str, str] = {
    "_mean": "the distribution's mean, (n,)",
    "_sigma": "the step size (a numpy float once a generation was told)",
    "_C": "the covariance matrix, (n, n); symmetrised by each eigendecomposition",
    "_p_sigma": "the evolution path of the step size, (n,)",
    "_pc": "the evolution path of the covariance, (n,)",
    "_B": "cached eigenvectors of C (None until asked for): the next ask samples with them",
    "_D": "cached square roots of C's eigenvalues (None until asked for)",
    "_g": "the generation count (tell increments it)",
    "_rng": "the numpy RandomState, saved as get_state(legacy=False)",
    "_funhist_values": (
        "best and worst costs of the last generations, (2 funhist_term,), for should_stop; "
        "NaN until tell fills an entry (make_run sets np.empty's leftovers to NaN)"
    ),
    "_Emean": "learning-rate adaptation: moving average of the mean's steps (unused here)",
    "_ESigma": "learning-rate adaptation: moving average of the covariance's steps (unused)",
    "_Vmean": "learning-rate adaptation: moving variance of the mean's steps (unused here)",
    "_VSigma": "learning-rate adaptation: moving variance of the covariance's steps (unused)",
    "_eta_mean": "learning-rate adaptation: the mean's learning rate (unused here)",
    "_eta_Sigma": "learning-rate adaptation: the covariance's learning rate (unused here)",
}

# Attribute -> why it is configuration: saved, and must equal the fresh optimizer's.
CONFIGURATION: dict[str, str] = {
    "_n_dim": "derived from the mean: the number of search variables",
    "_popsize": "constructor argument population_size",
    "_mu": "derived from the population size: members recombined",
    "_mu_eff": "derived from the recombination weights",
    "_cc": "learning rate of the covariance path, derived from n and mu_eff",
    "_c1": "rank-one learning rate, derived from n and mu_eff",
    "_cmu": "rank-mu learning rate, derived from n and mu_eff",
    "_c_sigma": "learning rate of the step-size path, derived from n and mu_eff",
    "_d_sigma": "damping of the step size, derived from n and mu_eff",
    "_cm": "learning rate of the mean (1)",
    "_chi_n": "E||N(0, I)||, derived from n",
    "_weights": "recombination weights, (popsize,), derived from the population size",
    "_bounds": "constructor argument bounds: the box, (n, 2)",
    "_n_max_resampling": "constructor argument (100): samples drawn before clipping",
    "_lr_adapt": "constructor argument (False)",
    "_alpha": "learning-rate adaptation constant",
    "_beta_mean": "learning-rate adaptation constant",
    "_beta_Sigma": "learning-rate adaptation constant",
    "_gamma": "learning-rate adaptation constant",
    "_tolx": "should_stop: 1e-12 x the initial sigma",
    "_tolxup": "should_stop constant",
    "_tolfun": "should_stop constant",
    "_tolconditioncov": "should_stop constant",
    "_funhist_term": "should_stop: generations of cost history, derived from n and popsize",
}

# Attribute -> why it is not saved (none: every attribute of cmaes 0.13.1 is plain data).
NOT_SAVED: dict[str, str] = {}

# What the search loop keeps besides the optimizer (saved like STATE).
RUN: dict[str, str] = {
    "population": "the last generation's candidates in ask order, (popsize, n)",
    "costs": "their costs, (popsize,) (a diverged candidate: the largest float)",
    "best_variables": "the best candidate evaluated so far, (n,)",
    "best_cost": "its cost",
}

KNOWN = STATE.keys() | CONFIGURATION.keys() | NOT_SAVED.keys()
_RNG = "_rng"


@dataclass
class CMAESRun:
    """The optimizer and what the search loop keeps between two generations."""

    optimizer: CMA
    population: NDArray[np.float64]
    costs: NDArray[np.float64]
    best_variables: NDArray[np.float64]
    best_cost: float


def check_cmaes_version() -> None:
    """Refuse a cmaes release other than the one the tables were written for."""
    installed = version(_PACKAGE)
    if installed != CMAES_VERSION:
        raise SolverVersionError(
            f"lat_tuner.search.cmaes_state was written against cmaes {CMAES_VERSION} "
            f"(the private state of cmaes.CMA); cmaes {installed} is installed: install the "
            "pinned requirements.txt, or check the optimizer's attributes again "
            "(test_cmaes_state.py) and update CMAES_VERSION"
        )


def make_run(
    bounds: Sequence[tuple[float, float]], x0: NDArray[np.float64], settings: CMAESSettings
) -> CMAESRun:
    """A fresh search: ``cmaes.CMA`` with its mean at ``x0``, the box as its bounds.

    The initial covariance is diag(width^2) of the box, so that ``sigma0`` is a
    share of each variable's range; seeded with ``settings.seed``.
    """
    check_cmaes_version()
    box = np.array(bounds, dtype=np.float64)
    mean = np.array(x0, dtype=np.float64)
    n = len(mean)
    widths = box[:, 1] - box[:, 0]
    popsize = None if settings.popsize is None else settings.popsize * n
    try:
        optimizer = CMA(
            mean=mean,
            sigma=settings.sigma0,
            bounds=box,
            seed=settings.seed,
            population_size=popsize,
            cov=np.diag(widths**2),
        )
    except (AssertionError, ValueError) as err:  # cmaes checks its arguments with assert
        raise TunerError(f"CMA-ES refused its arguments: {err or 'invalid argument'}") from err
    # np.empty's leftover bytes, made NaN so that the state (and the checkpoint) is a
    # function of the settings alone; should_stop reads an entry only after tell wrote it.
    optimizer._funhist_values.fill(np.nan)
    return CMAESRun(
        optimizer,
        np.empty((0, n)),
        np.empty(0),
        mean.copy(),
        math.inf,
    )


def _encode(name: str, value: object) -> tuple[str, NDArray[Any]]:
    if isinstance(value, np.ndarray):
        return "array", value.copy()
    if value is None:
        return "none", np.zeros(0)
    if isinstance(value, np.generic):  # keeps its numpy type: arithmetic stays the same
        return "numpy", np.asarray(value)
    for kind, python_type in (("bool", bool), ("int", int), ("float", float)):
        if isinstance(value, python_type):
            return kind, np.asarray(value)
    raise TunerError(f"CMA-ES attribute {name} holds a {type(value).__name__}: not savable")


def _decode(kind: str, array: NDArray[Any]) -> object:
    if kind == "array":
        return array.copy()
    if kind == "none":
        return None
    if array.ndim != 0:
        raise ValueError(f"a scalar was saved with shape {array.shape}")
    if kind == "numpy":
        return array[()]
    if kind == "bool" and array.dtype.kind == "b":
        return bool(array)
    if kind == "int" and array.dtype.kind in "iu":
        return int(array)
    if kind == "float" and array.dtype.kind == "f":
        return float(array)
    raise ValueError(f"kind {kind!r} does not fit a {array.dtype} value")


def unknown_attributes(optimizer: CMA) -> list[str]:
    """Attributes of ``optimizer`` that none of the three tables lists."""
    return sorted(set(vars(optimizer)) - KNOWN)


def rng_state(rng: np.random.RandomState) -> dict[str, Any]:
    """The generator's complete state as JSON-able values (key as a list)."""
    state = rng.get_state(legacy=False)
    return {
        "bit_generator": state["bit_generator"],
        "state": {"key": state["state"]["key"].tolist(), "pos": int(state["state"]["pos"])},
        "has_gauss": int(state["has_gauss"]),
        "gauss": float(state["gauss"]),
    }


def capture(run: CMAESRun) -> SolverState:
    """Every STATE, CONFIGURATION and RUN value of ``run``, copied."""
    optimizer = run.optimizer
    unknown = unknown_attributes(optimizer)
    if unknown:
        raise SolverVersionError(
            f"cmaes {version(_PACKAGE)}'s CMA has attributes that lat_tuner.search.cmaes_state "
            f"does not know: {', '.join(unknown)}"
        )
    attributes = vars(optimizer)
    arrays: dict[str, NDArray[Any]] = {}
    kinds: dict[str, str] = {}
    for name in (*STATE, *CONFIGURATION):
        if name != _RNG:
            kinds[name], arrays[name] = _encode(name, attributes[name])
    run_values = {
        "population": run.population,
        "costs": run.costs,
        "best_variables": run.best_variables,
        "best_cost": float(run.best_cost),
    }
    for name, value in run_values.items():
        kinds[name], arrays[name] = _encode(name, value)
    return SolverState(arrays, kinds, rng_state(optimizer._rng), version(_PACKAGE))


def _same(a: object, b: object) -> bool:
    """Equal values of equal kind (arrays: shape, dtype kind and every element)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return False
        return (
            a.shape == b.shape
            and a.dtype.kind == b.dtype.kind
            and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
        )
    if a is None or b is None:
        return a is None and b is None
    if type(a) is not type(b):
        return False
    nan_both = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    return bool(a == b) or nan_both


def _vector(value: object, shape: tuple[int, ...], finite: bool = True) -> str | None:
    if not isinstance(value, np.ndarray) or value.dtype.kind != "f":
        return "is not a float array"
    if value.shape != shape:
        return f"has shape {value.shape}, this search needs {shape}"
    if finite and not np.all(np.isfinite(value)):
        return "is not finite"
    return None


def _inside(value: NDArray[np.float64], box: NDArray[np.float64]) -> bool:
    return bool(np.all((value >= box[:, 0]) & (value <= box[:, 1])))


def _check_value(name: str, value: object, fresh: CMA) -> str | None:
    """Why ``value`` cannot be the state ``name`` of the fresh optimizer (None: it can)."""
    n, popsize = fresh.dim, fresh.population_size
    box = fresh._bounds
    if name in ("_mean", "best_variables"):
        return _vector(value, (n,)) or (
            None if isinstance(value, np.ndarray) and _inside(value, box) else "is outside the box"
        )
    if name == "population":
        return _vector(value, (popsize, n)) or (
            None if isinstance(value, np.ndarray) and _inside(value, box) else "is outside the box"
        )
    if name == "costs":
        problem = _vector(value, (popsize,), finite=False)
        # With no problem, value is a float array (the isinstance tells mypy so).
        if problem is not None or not isinstance(value, np.ndarray):
            return problem
        return None if not np.any(np.isnan(value)) else "holds NaN"
    if name in ("_p_sigma", "_pc"):
        return _vector(value, (n,))
    if name == "_C":
        return _vector(value, (n, n))
    if name in ("_B", "_D"):
        return None if value is None else _vector(value, (n, n) if name == "_B" else (n,))
    if name == "_funhist_values":  # NaN: not written by tell yet
        return _vector(value, fresh._funhist_values.shape, finite=False)
    if name == "_Emean":
        return _vector(value, (n, 1))
    if name == "_ESigma":
        return _vector(value, (n * n, 1))
    if name in ("_sigma", "best_cost", "_Vmean", "_VSigma", "_eta_mean", "_eta_Sigma"):
        if not isinstance(value, (float, np.floating)) or math.isnan(value):
            return f"is {value!r}, not a number"
        if name == "_sigma" and not (math.isfinite(value) and value > 0):
            return f"is {value!r}, not a step size > 0"
        return None
    if name == "_g":
        if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
            return None
        return f"is {value!r}, not a generation count >= 1"
    raise KeyError(name)  # pragma: no cover - every STATE and RUN entry is handled above


def _checked_rng_state(state: object, where: str) -> dict[str, Any]:
    """The saved generator state as RandomState.set_state takes it, or CheckpointError."""
    try:
        if not isinstance(state, Mapping) or state.get("bit_generator") != "MT19937":
            raise ValueError("not an MT19937 state")
        key = np.asarray(state["state"]["key"])
        if key.shape != (MT19937_KEY_LENGTH,) or key.dtype.kind not in "iu":
            raise ValueError(f"the key is not {MT19937_KEY_LENGTH} integers")
        if np.any(key < 0) or np.any(key >= 2**32):
            raise ValueError("the key is not 32-bit")
        pos, has_gauss, gauss = state["state"]["pos"], state["has_gauss"], state["gauss"]
        if not isinstance(pos, int) or not 0 <= pos <= MT19937_KEY_LENGTH:
            raise ValueError(f"pos {pos!r} is not in [0, {MT19937_KEY_LENGTH}]")
        if has_gauss not in (0, 1) or not isinstance(gauss, (int, float)):
            raise ValueError("the cached Gaussian is damaged")
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"{where}: the random generator state is damaged: {err}") from err
    return {
        "bit_generator": "MT19937",
        "state": {"key": key.astype(np.uint32), "pos": pos},
        "has_gauss": int(has_gauss),
        "gauss": float(gauss),
    }


def restore(run: CMAESRun, state: SolverState, source: str) -> None:
    """Put ``state`` into ``run``, a freshly made run of the same search.

    ``source`` names the file in the messages. Checks everything before it
    changes anything: a damaged or foreign state raises
    :class:`CheckpointError` and leaves ``run`` as it was.
    """
    where = f"checkpoint {source}"
    installed = version(_PACKAGE)
    if state.library_version != installed:
        raise CheckpointError(
            f"{where} was written with cmaes {state.library_version}, this is cmaes "
            f"{installed}: its optimizer state does not carry over; start without --resume"
        )
    optimizer = run.optimizer
    attributes = vars(optimizer)
    values: dict[str, object] = {}
    for name in (*STATE, *CONFIGURATION, *RUN):
        if name == _RNG:
            continue
        if name not in state.arrays or name not in state.kinds:
            raise CheckpointError(f"{where} lacks the CMA-ES value {name}")
        try:
            values[name] = _decode(state.kinds[name], state.arrays[name])
        except ValueError as err:
            raise CheckpointError(f"{where}: CMA-ES value {name}: {err}") from err
    for name in CONFIGURATION:
        if not _same(values[name], attributes[name]):
            raise CheckpointError(
                f"{where} is of another search: CMA-ES {name} is {values[name]!r}, "
                f"this search has {attributes[name]!r}"
            )
    for name in (*STATE, *RUN):
        if name == _RNG:
            continue
        problem = _check_value(name, values[name], optimizer)
        if problem is not None:
            raise CheckpointError(f"{where}: CMA-ES {name} {problem}")
    if (values["_B"] is None) != (values["_D"] is None):
        raise CheckpointError(f"{where}: CMA-ES _B and _D are not both cached or both unset")
    rng = _checked_rng_state(state.rng_state, where)
    try:
        optimizer._rng.set_state(rng)
    except (TypeError, ValueError) as err:  # pragma: no cover - checked above
        raise CheckpointError(f"{where}: the random generator state is damaged: {err}") from err
    for name in STATE:
        if name != _RNG:
            setattr(optimizer, name, values[name])
    run.population = values["population"]  # type: ignore[assignment]  # checked by _check_value above
    run.costs = values["costs"]  # type: ignore[assignment]  # checked by _check_value above
    run.best_variables = values["best_variables"]  # type: ignore[assignment]  # checked by _check_value above
    run.best_cost = float(values["best_cost"])  # type: ignore[arg-type]  # checked by _check_value above
