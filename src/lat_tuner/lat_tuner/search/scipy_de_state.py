"""The one place that touches scipy's private differential evolution solver.

``scipy.optimize.differential_evolution`` runs its whole loop in one call and
keeps its state to itself. Resuming a killed tuning exactly, generation for
generation, needs that state between two generations, and only the private
``DifferentialEvolutionSolver`` (what the public function loops over) holds
it. This module builds that solver, and captures and restores its complete
state:

- every attribute of the solver's ``__dict__`` is in exactly one of three
  tables: ``STATE`` (changes while solving: saved, and restored into a fresh
  solver), ``CONFIGURATION`` (fixed by the constructor's arguments: saved, and
  on restore compared with what the fresh solver was built with) and
  ``NOT_SAVED`` (objects the constructor rebuilds from its arguments: the
  objective and its wrappers), each with the reason;
- the random generator is saved as its ``bit_generator.state``;
- an attribute in no table (a scipy release that adds state) is refused when
  capturing, and the adapter is pinned to the scipy release it was written
  against (:data:`SCIPY_VERSION`, also pinned in requirements.txt): another
  release is refused when a solver is built, until the tables were checked
  again (``test_scipy_de_state.py`` enumerates ``__dict__``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
import scipy
from numpy.typing import NDArray
from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

from lat_tuner.errors import CheckpointError, SolverVersionError, TunerError
from lat_tuner.search.settings import DESettings
from lat_tuner.search.state import SolverState

SCIPY_VERSION = "1.17.1"


class Solver(Protocol):
    """What this package uses of scipy's private DifferentialEvolutionSolver (scipy has
    no type information: this names the attributes we rely on, for the type checker)."""

    population_energies: NDArray[np.float64]
    random_number_generator: np.random.Generator

    @property
    def x(self) -> NDArray[np.float64]: ...

    def __next__(self) -> tuple[NDArray[np.float64], float]: ...

    def __enter__(self) -> Solver: ...

    def __exit__(self, *exc_info: object) -> None: ...


_MANGLED = "_DifferentialEvolutionSolver__"

# Attribute -> why it is saved and restored.
STATE: dict[str, str] = {
    "population": "the members in the unit cube, (P, n)",
    "population_energies": "the members' costs, (P,); the best first",
    "feasible": "per member: satisfies the constraints, (P,)",
    "constraint_violation": "per member: excess constraint violation, (P, 1)",
    "_random_population_index": (
        "the index array shuffled in place (never reset) to pick each trial's "
        "partners: its order feeds the next shuffle"
    ),
    "scale": "the current differential weight F (redrawn each generation when dithering)",
    "_nfev": "objective calls so far, checked against maxfun",
    "random_number_generator": "the numpy Generator, saved as its bit_generator.state",
}

# Attribute -> why it is configuration: saved, and must equal the fresh solver's.
CONFIGURATION: dict[str, str] = {
    "strategy": "constructor argument",
    "polish": "constructor argument (always False here)",
    "_updating": "constructor argument ('deferred')",
    "vectorized": "constructor argument (True)",
    "tol": "constructor argument",
    "atol": "constructor argument",
    "dither": "sorted mutation range, from the constructor's mutation",
    "cross_over_probability": "constructor argument recombination",
    "limits": "the bounds, (2, n)",
    "maxiter": "constructor argument",
    "maxfun": "constructor argument (inf)",
    f"{_MANGLED}scale_arg1": "derived from limits",
    f"{_MANGLED}scale_arg2": "derived from limits",
    f"{_MANGLED}recip_scale_arg2": "derived from limits",
    "parameter_count": "derived from limits",
    "integrality": "constructor argument (none)",
    "num_population_members": "derived from popsize, bounds and init",
    "population_shape": "derived from popsize, bounds and init",
    "total_constraints": "derived from constraints (none)",
    "disp": "constructor argument (False)",
}

# Attribute -> why it is not saved (the constructor rebuilds it from its arguments).
NOT_SAVED: dict[str, str] = {
    "callback": "None: progress goes through run_de, not scipy's callback",
    "_mapwrapper": "wraps the objective for the vectorized map; rebuilt by the constructor",
    "original_func": "the objective, a function: given again to the fresh solver",
    "func": "the objective's wrapper, a function: rebuilt by the constructor",
    "args": "extra objective arguments: () here, rebuilt by the constructor",
    "constraints": "() here (box bounds only); total_constraints is checked",
    "_wrapped_constraints": "wrappers of constraints: [] here, rebuilt by the constructor",
}

KNOWN = STATE.keys() | CONFIGURATION.keys() | NOT_SAVED.keys()
_RNG = "random_number_generator"


def check_scipy_version() -> None:
    """Refuse a scipy release other than the one the tables were written for."""
    if scipy.__version__ != SCIPY_VERSION:
        raise SolverVersionError(
            f"lat_tuner.search.scipy_de_state was written against scipy {SCIPY_VERSION} "
            f"(its private DifferentialEvolutionSolver's state); scipy {scipy.__version__} "
            "is installed: install the pinned requirements.txt, or check the solver's "
            "attributes again (test_scipy_de_state.py) and update SCIPY_VERSION"
        )


def make_solver(
    objective: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    bounds: Sequence[tuple[float, float]],
    x0: NDArray[np.float64],
    settings: DESettings,
    rng: np.random.Generator,
) -> Solver:
    """The solver, stepped by ``next(solver)`` a generation at a time.

    ``objective`` takes a (n, P) array (scipy's vectorized convention) and
    returns (P,) costs; the whole population is evaluated at once (deferred
    updating), with no constraints and no gradient polish. ``x0`` is the first
    member of the initial population. Building draws the initial population
    from ``rng`` but evaluates nothing.
    """
    check_scipy_version()
    try:
        return DifferentialEvolutionSolver(
            objective,
            bounds,
            strategy=settings.strategy,
            maxiter=settings.maxiter,
            popsize=settings.popsize,
            tol=settings.tol,
            atol=settings.atol,
            mutation=settings.mutation,
            recombination=settings.recombination,
            rng=rng,
            polish=False,
            init=settings.init,
            updating="deferred",
            vectorized=True,
            x0=x0,
        )
    except ValueError as err:
        raise TunerError(f"differential evolution refused its arguments: {err}") from err


def _encode(name: str, value: object) -> tuple[str, NDArray[Any]]:
    if isinstance(value, np.ndarray):
        return "array", value.copy()
    if value is None:
        return "none", np.zeros(0)
    if isinstance(value, (bool, int, float, str, np.generic)):
        return "scalar", np.asarray(value)
    if isinstance(value, (tuple, list)) and all(
        isinstance(v, (bool, int, float, np.generic)) for v in value
    ):
        return type(value).__name__, np.asarray(value)
    raise TunerError(f"solver attribute {name} holds a {type(value).__name__}: not savable")


def _decode(kind: str, array: NDArray[Any]) -> object:
    if kind == "array":
        return array.copy()
    if kind == "none":
        return None
    if kind == "scalar":
        if array.ndim != 0:
            raise ValueError(f"a scalar was saved with shape {array.shape}")
        return array.item()
    if kind in ("tuple", "list"):
        if array.ndim != 1:
            raise ValueError(f"a sequence was saved with shape {array.shape}")
        items = array.tolist()
        return tuple(items) if kind == "tuple" else items
    raise ValueError(f"unknown kind {kind!r}")


def unknown_attributes(solver: Solver) -> list[str]:
    """Attributes of ``solver`` that none of the three tables lists."""
    return sorted(set(vars(solver)) - KNOWN)


def capture(solver: Solver) -> SolverState:
    """Every STATE and CONFIGURATION attribute of ``solver``, copied."""
    unknown = unknown_attributes(solver)
    if unknown:
        raise SolverVersionError(
            f"scipy {scipy.__version__}'s DifferentialEvolutionSolver has attributes that "
            f"lat_tuner.search.scipy_de_state does not know: {', '.join(unknown)}"
        )
    attributes = vars(solver)
    arrays: dict[str, NDArray[Any]] = {}
    kinds: dict[str, str] = {}
    for name in (*STATE, *CONFIGURATION):
        if name == _RNG:
            continue
        kinds[name], arrays[name] = _encode(name, attributes[name])
    return SolverState(
        arrays, kinds, solver.random_number_generator.bit_generator.state, scipy.__version__
    )


def _same(a: object, b: object) -> bool:
    """Equal values of equal kind (arrays: shape, dtype kind and every element)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return (
            a.shape == b.shape
            and a.dtype.kind == b.dtype.kind
            and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
        )
    if isinstance(a, (tuple, list)) or isinstance(b, (tuple, list)):
        return (
            isinstance(a, (tuple, list))
            and isinstance(b, (tuple, list))
            and len(a) == len(b)
            and all(_same(x, y) for x, y in zip(a, b, strict=True))
        )
    if isinstance(a, str) or isinstance(b, str):
        return isinstance(a, str) and isinstance(b, str) and a == b
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def _check_state_value(name: str, value: object, fresh: object) -> str | None:
    """Why ``value`` cannot be the state ``name`` of the fresh solver (None: it can)."""
    if name in ("population", "population_energies", "feasible", "constraint_violation"):
        fresh = np.asarray(fresh)
        if not isinstance(value, np.ndarray):
            return "is not an array"
        if value.shape != fresh.shape or value.dtype.kind != fresh.dtype.kind:
            return f"has shape {value.shape} {value.dtype}, this search needs {fresh.shape} " + str(
                fresh.dtype
            )
        if name == "population" and not (
            np.all(np.isfinite(value)) and np.all((value >= 0) & (value <= 1))
        ):
            return "is not finite and inside the unit cube"
        if name == "population_energies" and np.any(np.isnan(value)):
            return "holds NaN"
        if name == "constraint_violation" and not np.all(np.isfinite(value)):
            return "is not finite"
        return None
    if name == "_random_population_index":
        fresh = np.asarray(fresh)
        if not isinstance(value, np.ndarray) or value.shape != fresh.shape:
            return f"is not an index array of length {len(fresh)}"
        if value.dtype.kind not in "iu" or not np.array_equal(np.sort(value), np.sort(fresh)):
            return f"is not a permutation of 0..{len(fresh) - 1}"
        return None
    if name == "scale":
        # A float once a generation has run; before that the constructor's mutation.
        if isinstance(value, float) and math.isfinite(value) and 0 <= value < 2:
            return None
        if _same(value, fresh):
            return None
        return f"is {value!r}, not a differential weight in [0, 2)"
    if name == "_nfev":
        if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            return None
        return f"is {value!r}, not a count >= 0"
    raise KeyError(name)  # pragma: no cover - every STATE entry is handled above


def restore(solver: Solver, state: SolverState, source: str) -> None:
    """Put ``state`` into ``solver``, a freshly built solver of the same search.

    ``source`` names the file in the messages. Checks everything before it
    changes anything: a damaged or foreign state raises
    :class:`CheckpointError` and leaves ``solver`` as it was.
    """
    where = f"checkpoint {source}"
    if state.library_version != scipy.__version__:
        raise CheckpointError(
            f"{where} was written with scipy {state.library_version}, this is scipy "
            f"{scipy.__version__}: its solver state does not carry over; start without --resume"
        )
    attributes = vars(solver)
    values: dict[str, object] = {}
    for name in (*STATE, *CONFIGURATION):
        if name == _RNG:
            continue
        if name not in state.arrays or name not in state.kinds:
            raise CheckpointError(f"{where} lacks the solver attribute {name}")
        try:
            values[name] = _decode(state.kinds[name], state.arrays[name])
        except ValueError as err:
            raise CheckpointError(f"{where}: solver attribute {name}: {err}") from err
    for name in CONFIGURATION:
        if not _same(values[name], attributes[name]):
            raise CheckpointError(
                f"{where} is of another search: solver {name} is {values[name]!r}, "
                f"this search has {attributes[name]!r}"
            )
    for name in STATE:
        if name == _RNG:
            continue
        problem = _check_state_value(name, values[name], attributes[name])
        if problem is not None:
            raise CheckpointError(f"{where}: solver {name} {problem}")
    rng = solver.random_number_generator
    if (
        not isinstance(state.rng_state, Mapping)
        or state.rng_state.get("bit_generator") != type(rng.bit_generator).__name__
    ):
        raise CheckpointError(
            f"{where}: the random generator state is not a {type(rng.bit_generator).__name__} state"
        )
    saved_rng = rng.bit_generator.state
    try:
        rng.bit_generator.state = dict(state.rng_state)
    except (TypeError, ValueError, KeyError, OverflowError) as err:
        rng.bit_generator.state = saved_rng
        raise CheckpointError(f"{where}: the random generator state is damaged: {err}") from err
    for name in STATE:
        if name != _RNG:
            setattr(solver, name, values[name])
