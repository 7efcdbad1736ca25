"""The adapter over cmaes.CMA's state: complete, exact restore, refusals."""

import re
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from lat_tuner.errors import CheckpointError, SolverVersionError, TunerError
from lat_tuner.search import cmaes_state
from lat_tuner.search.checkpoint import (
    CheckpointData,
    Generation,
    read_checkpoint,
    write_checkpoint,
)
from lat_tuner.search.cma_es import _generation, _stop_reason
from lat_tuner.search.cmaes_state import (
    CMAES_VERSION,
    CONFIGURATION,
    NOT_SAVED,
    RUN,
    STATE,
    CMAESRun,
    capture,
    make_run,
    restore,
)
from lat_tuner.search.problem import BOUNDS
from lat_tuner.search.settings import CMAESSettings
from lat_tuner.search.state import SolverState

X0 = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
REQUIREMENTS = Path(__file__).resolve().parents[4] / "requirements.txt"
VARIANTS = [
    CMAESSettings(seed=1),
    CMAESSettings(seed=2, popsize=1, sigma0=0.05),
    CMAESSettings(seed=3, popsize=4, sigma0=0.5),
]


def cheap(population: np.ndarray) -> np.ndarray:
    """(P, 5) -> (P,): rugged, so the distribution keeps moving."""
    w = population[:, :4]
    return ((w - 1.3) ** 2).sum(axis=1) + np.sin(3 * w).sum(axis=1) + population[:, 4]


def advance(run: CMAESRun, settings: CMAESSettings, count: int) -> list[dict[str, np.ndarray]]:
    """``count`` generations as the search loop runs them; each one's values, copied."""
    out = []
    for _ in range(count):
        _generation(run, cheap)
        _stop_reason(run, settings)
        out.append(
            {
                "population": run.population.copy(),
                "costs": run.costs.copy(),
                "mean": run.optimizer.mean.copy(),
                "C": run.optimizer._C.copy(),
                "sigma": np.asarray(run.optimizer._sigma),
            }
        )
    return out


def test_cmaes_is_the_release_the_adapter_was_written_against() -> None:
    assert version("cmaes") == CMAES_VERSION
    pins = [line.strip() for line in REQUIREMENTS.read_text().splitlines()]
    assert f"cmaes=={CMAES_VERSION}" in pins


def test_the_tables_are_disjoint_and_every_entry_has_a_reason() -> None:
    tables = [STATE, CONFIGURATION, NOT_SAVED, RUN]
    names = [name for table in tables for name in table]
    assert len(names) == len(set(names))
    assert all(reason.strip() for table in tables for reason in table.values())


@pytest.mark.parametrize("settings", VARIANTS, ids=lambda s: f"seed{s.seed}")
def test_every_attribute_of_the_optimizer_is_in_exactly_one_table(settings: CMAESSettings) -> None:
    """Fails when a cmaes release adds (or drops) an attribute: check the tables again."""
    run = make_run(BOUNDS, X0, settings)
    assert set(vars(run.optimizer)) == cmaes_state.KNOWN  # fresh
    advance(run, settings, 3)
    assert set(vars(run.optimizer)) == cmaes_state.KNOWN  # with cached eigenvectors
    assert set(capture(run).arrays) == (STATE.keys() - {"_rng"}) | CONFIGURATION.keys() | RUN.keys()


def test_an_attribute_the_tables_do_not_know_is_refused_when_capturing() -> None:
    run = make_run(BOUNDS, X0, CMAESSettings())
    run.optimizer._new_state = np.zeros(3)  # what an upgrade might add
    with pytest.raises(SolverVersionError, match="does not know: _new_state"):
        capture(run)


def test_another_cmaes_release_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cmaes_state, "version", lambda name: "0.14.0")
    with pytest.raises(SolverVersionError, match=re.escape("cmaes 0.14.0 is installed")):
        make_run(BOUNDS, X0, CMAESSettings())


@pytest.mark.parametrize("settings", VARIANTS, ids=lambda s: f"seed{s.seed}")
@pytest.mark.parametrize("at", [1, 2, 5])
def test_a_restored_run_continues_bit_for_bit(
    tmp_path: Path, settings: CMAESSettings, at: int
) -> None:
    full = make_run(BOUNDS, X0, settings)
    expected = advance(full, settings, at + 6)
    first = make_run(BOUNDS, X0, settings)
    advance(first, settings, at)
    path = tmp_path / "c.npz"  # through the file, as a resumed tuning reads it
    history = [Generation(g + 1, 1.0, 1.0, 1, 1.0, 0.0) for g in range(at)]
    write_checkpoint(path, CheckpointData(capture(first), at, at, 0.0, history, {}, "cmaes"))
    resumed = make_run(BOUNDS, X0, settings)
    restore(resumed, read_checkpoint(path).solver, str(path))
    assert resumed.optimizer.generation == at
    got = advance(resumed, settings, 6)
    for want, have in zip(expected[at:], got, strict=True):
        for name in want:
            np.testing.assert_array_equal(have[name], want[name], err_msg=name)
    np.testing.assert_array_equal(resumed.best_variables, full.best_variables)
    assert resumed.best_cost == full.best_cost


def test_the_cached_gaussian_of_the_generator_is_part_of_the_state() -> None:
    """numpy's legacy Gaussian sampler caches every second value: 5 per candidate
    leaves one cached, which the next ask uses first."""
    settings = CMAESSettings(seed=4)
    run = make_run(BOUNDS, X0, settings)
    advance(run, settings, 1)
    state = capture(run)
    assert state.rng_state["has_gauss"] == 1
    dropped = make_run(BOUNDS, X0, settings)
    restore(dropped, state._replace(rng_state={**state.rng_state, "has_gauss": 0}), "x")
    kept = make_run(BOUNDS, X0, settings)
    restore(kept, state, "x")
    with_cache, without = advance(kept, settings, 1)[0], advance(dropped, settings, 1)[0]
    assert not np.array_equal(with_cache["population"], without["population"])


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda s: s._replace(library_version="0.12.0"), "was written with cmaes 0.12.0"),
        (
            lambda s: s._replace(arrays={k: v for k, v in s.arrays.items() if k != "_C"}),
            "lacks the CMA-ES value _C",
        ),
        (
            lambda s: s._replace(arrays={**s.arrays, "_mean": np.full(5, np.nan)}),
            "CMA-ES _mean is not finite",
        ),
        (
            lambda s: s._replace(arrays={**s.arrays, "_mean": np.full(5, 20.0)}),
            "CMA-ES _mean is outside the box",
        ),
        (
            lambda s: s._replace(arrays={**s.arrays, "_C": np.eye(4)}),
            "CMA-ES _C has shape (4, 4), this search needs (5, 5)",
        ),
        (
            lambda s: s._replace(arrays={**s.arrays, "_sigma": np.asarray(-1.0)}),
            "not a step size > 0",
        ),
        (
            lambda s: s._replace(arrays={**s.arrays, "costs": np.full(8, np.nan)}),
            "CMA-ES costs holds NaN",
        ),
        (
            lambda s: s._replace(arrays={**s.arrays, "_popsize": np.asarray(10)}),
            "is of another search: CMA-ES _popsize is 10, this search has 8",
        ),
        (
            lambda s: s._replace(kinds={**s.kinds, "_g": "float"}),
            "CMA-ES value _g: kind 'float' does not fit a int64 value",
        ),
        (
            lambda s: s._replace(rng_state={**s.rng_state, "state": {"key": [1, 2], "pos": 3}}),
            "the random generator state is damaged: the key is not 624 integers",
        ),
        (
            lambda s: s._replace(rng_state={"bit_generator": "PCG64"}),
            "the random generator state is damaged: not an MT19937 state",
        ),
    ],
)
def test_a_damaged_or_foreign_state_is_refused_and_changes_nothing(
    damage: Callable[[SolverState], SolverState], message: str
) -> None:
    settings = CMAESSettings(seed=5)
    run = make_run(BOUNDS, X0, settings)
    advance(run, settings, 2)
    state = damage(capture(run))
    fresh = make_run(BOUNDS, X0, settings)
    before = capture(fresh)
    with pytest.raises(CheckpointError, match=re.escape(message)):
        restore(fresh, state, "c.npz")
    after = capture(fresh)
    assert after.rng_state == before.rng_state
    for name, array in before.arrays.items():
        np.testing.assert_array_equal(after.arrays[name], array)


def test_arguments_cmaes_refuses_are_one_line() -> None:
    with pytest.raises(TunerError, match="CMA-ES refused its arguments"):
        make_run(BOUNDS, np.array([0.0, 0.0, 0.0, 0.0, 2.0]), CMAESSettings())  # beta > 1
