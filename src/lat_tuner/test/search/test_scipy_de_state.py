"""The adapter over scipy's private solver: complete state, exact restore, refusals."""

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy
from lat_tuner.errors import CheckpointError, SolverVersionError
from lat_tuner.search import STRATEGIES, DESettings
from lat_tuner.search.checkpoint import (
    CheckpointData,
    Generation,
    read_checkpoint,
    write_checkpoint,
)
from lat_tuner.search.problem import BOUNDS
from lat_tuner.search.scipy_de_state import (
    CONFIGURATION,
    NOT_SAVED,
    SCIPY_VERSION,
    STATE,
    Solver,
    SolverState,
    capture,
    make_solver,
    restore,
)
from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

X0 = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
REQUIREMENTS = Path(__file__).resolve().parents[4] / "requirements.txt"


def cheap(x: np.ndarray) -> np.ndarray:
    """A rugged cost over the tuner's box, (n, P) -> (P,) (scipy's vectorized form)."""
    p = np.asarray(x).T
    return ((p[:, :4] - 1.3) ** 2).sum(axis=1) + np.sin(3 * p[:, :4]).sum(axis=1) + p[:, 4]


def solver_for(settings: DESettings) -> Solver:
    return make_solver(cheap, BOUNDS, X0, settings, np.random.default_rng(settings.seed))


def steps(solver: Solver, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for _ in range(count):
        next(solver)
        out.append((solver.population.copy(), solver.population_energies.copy()))
    return out


# Settings that exercise every kind of state: dithered and fixed F, every init.
VARIANTS = [
    DESettings(seed=1, popsize=2),
    DESettings(seed=2, popsize=3, mutation=0.8, init="random"),
    DESettings(seed=3, popsize=2, init="sobol", strategy="rand2exp"),
    DESettings(seed=4, popsize=2, init="halton", strategy="currenttobest1bin"),
]


def test_scipy_is_the_release_the_adapter_was_written_against() -> None:
    assert scipy.__version__ == SCIPY_VERSION
    pins = [line.strip() for line in REQUIREMENTS.read_text().splitlines()]
    assert f"scipy=={SCIPY_VERSION}" in pins


def test_the_settings_offer_exactly_the_solvers_strategies() -> None:
    assert set(STRATEGIES) == set(DifferentialEvolutionSolver._binomial) | set(
        DifferentialEvolutionSolver._exponential
    )


def test_the_tables_are_disjoint_and_every_entry_has_a_reason() -> None:
    tables = [STATE, CONFIGURATION, NOT_SAVED]
    names = [name for table in tables for name in table]
    assert len(names) == len(set(names))
    assert all(reason.strip() for table in tables for reason in table.values())


@pytest.mark.parametrize("settings", VARIANTS, ids=lambda s: f"{s.init}-{s.strategy}")
def test_every_solver_attribute_is_saved_or_listed_as_rebuilt(settings: DESettings) -> None:
    """Fails when a scipy release adds, renames or removes solver state: then the
    tables (and SCIPY_VERSION) must be checked again."""
    solver = solver_for(settings)
    for moment in ("after init", "after a generation", "after three"):
        attributes = vars(solver)
        assert set(attributes) == STATE.keys() | CONFIGURATION.keys() | NOT_SAVED.keys(), moment
        for name in NOT_SAVED:
            value = attributes[name]
            # Only objects the constructor rebuilds: nothing that is data.
            assert not isinstance(value, (np.ndarray, np.generic, int, float, str)), name
            assert not (isinstance(value, (tuple, list)) and value), name
        state = capture(solver)
        saved = set(STATE) - {"random_number_generator"} | set(CONFIGURATION)
        assert set(state.arrays) == set(state.kinds) == saved
        assert state.rng_state == solver.random_number_generator.bit_generator.state
        steps(solver, 1 if moment == "after init" else 2)


def test_an_attribute_in_no_table_is_refused() -> None:
    solver = solver_for(VARIANTS[0])
    solver._new_state = np.zeros(3)
    with pytest.raises(SolverVersionError, match="does not know: _new_state"):
        capture(solver)


def test_another_scipy_release_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(scipy, "__version__", "1.18.0")
    with pytest.raises(SolverVersionError, match=re.escape("written against scipy 1.17.1")):
        solver_for(VARIANTS[0])


def _through_file(solver: Solver, tmp_path: Path) -> SolverState:
    """The solver's state as it comes back from checkpoint.npz."""
    path = tmp_path / "checkpoint.npz"
    record = Generation(1, 0.0, 0.0, 0, 0.0, 0.0)
    write_checkpoint(path, CheckpointData(capture(solver), 1, 0, 0.0, [record], {}))
    return read_checkpoint(path).solver


@pytest.mark.parametrize("strategy", ["best1bin", "rand1bin", "currenttobest1bin", "best2exp"])
@pytest.mark.parametrize("popsize", [1, 4])
def test_a_fresh_solver_restored_from_the_file_repeats_every_generation(
    tmp_path: Path, strategy: str, popsize: int
) -> None:
    settings = DESettings(seed=7, popsize=popsize, strategy=strategy)
    total = 9
    uninterrupted = steps(solver_for(settings), total)
    for stop in (1, 4, 7):
        first = solver_for(settings)
        steps(first, stop)
        state = _through_file(first, tmp_path)
        fresh = solver_for(settings)
        restore(fresh, state, "test")
        for (pop, energies), (want_pop, want_energies) in zip(
            steps(fresh, total - stop), uninterrupted[stop:], strict=True
        ):
            np.testing.assert_array_equal(pop, want_pop)
            np.testing.assert_array_equal(energies, want_energies)


@pytest.mark.parametrize("left_out", ["_random_population_index", "random_number_generator"])
def test_resume_without_this_state_would_diverge(tmp_path: Path, left_out: str) -> None:
    """Why these two are saved: without either, later generations differ (the
    shuffled index was the measured bug: train J 1109.3 against 1210.1)."""
    settings = DESettings(seed=7, popsize=4)
    uninterrupted = steps(solver_for(settings), 8)
    first = solver_for(settings)
    steps(first, 4)
    state = _through_file(first, tmp_path)
    fresh = solver_for(settings)
    untouched = fresh.random_number_generator.bit_generator.state
    index = fresh._random_population_index.copy()
    restore(fresh, state, "test")
    if left_out == "random_number_generator":
        fresh.random_number_generator.bit_generator.state = untouched
    else:
        fresh._random_population_index = index
    later = steps(fresh, 4)
    assert any(
        not np.array_equal(pop, want)
        for (pop, _), (want, _) in zip(later, uninterrupted[4:], strict=True)
    )


def _damaged(state: SolverState, name: str, value: np.ndarray) -> SolverState:
    arrays = dict(state.arrays)
    arrays[name] = value
    return state._replace(arrays=arrays)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (
            lambda s: s._replace(arrays={k: v for k, v in s.arrays.items() if k != "population"}),
            "lacks the solver attribute population",
        ),
        (
            lambda s: _damaged(s, "population", s.arrays["population"][:-1]),
            "solver population has shape",
        ),
        (
            lambda s: _damaged(s, "population", s.arrays["population"] + 2.0),
            "solver population is not finite and inside the unit cube",
        ),
        (
            lambda s: _damaged(
                s, "population_energies", np.full_like(s.arrays["population_energies"], np.nan)
            ),
            "solver population_energies holds NaN",
        ),
        (
            lambda s: _damaged(
                s, "_random_population_index", np.zeros_like(s.arrays["_random_population_index"])
            ),
            "solver _random_population_index is not a permutation",
        ),
        (lambda s: _damaged(s, "tol", np.asarray(0.5)), "is of another search: solver tol is 0.5"),
        (
            lambda s: _damaged(s, "limits", s.arrays["limits"] * 2),
            "is of another search: solver limits",
        ),
        (lambda s: _damaged(s, "scale", np.asarray(5.0)), "solver scale is 5.0"),
        (lambda s: _damaged(s, "_nfev", np.asarray(-1)), "solver _nfev is -1"),
        (
            lambda s: s._replace(kinds={**s.kinds, "population": "scalar"}),
            "solver attribute population: a scalar was saved with shape",
        ),
        (
            lambda s: s._replace(rng_state={"bit_generator": "MT19937"}),
            "the random generator state is not a PCG64 state",
        ),
        (
            lambda s: s._replace(rng_state={"bit_generator": "PCG64", "state": 3}),
            "the random generator state is damaged",
        ),
        (lambda s: s._replace(library_version="1.16.0"), "was written with scipy 1.16.0"),
    ],
)
def test_a_damaged_or_foreign_state_is_refused_and_changes_nothing(
    damage: Callable[[SolverState], SolverState], message: str
) -> None:
    settings = DESettings(seed=7, popsize=2)
    first = solver_for(settings)
    steps(first, 2)
    fresh = solver_for(settings)
    before = {k: np.copy(v) for k, v in vars(fresh).items() if isinstance(v, np.ndarray)}
    rng_before = fresh.random_number_generator.bit_generator.state
    with pytest.raises(CheckpointError, match=re.escape(message)) as info:
        restore(fresh, damage(capture(first)), "/some/checkpoint.npz")
    assert str(info.value).startswith("checkpoint /some/checkpoint.npz")
    for name, value in before.items():
        np.testing.assert_array_equal(getattr(fresh, name), value)
    assert fresh.random_number_generator.bit_generator.state == rng_before
