"""run_de: the search loop, its checkpoints and exact resume."""

import re
from pathlib import Path

import numpy as np
import pytest
from lat_tuner.errors import CheckpointError
from lat_tuner.search import DESettings, Generation, check_resume, run_de
from lat_tuner.search.checkpoint import read_checkpoint
from lat_tuner.search.problem import BOUNDS

X0 = np.array([0.0, 0.0, 0.0, 0.0, 1.0])


def rugged(population: np.ndarray) -> np.ndarray:
    """(P, 5) -> (P,): many local minima, so every strategy keeps moving."""
    w, beta = population[:, :4], population[:, 4]
    return ((w - 1.3) ** 2).sum(axis=1) + 2 * np.sin(3 * w).sum(axis=1) + (beta - 0.7) ** 2


class StopRunError(Exception):
    pass


class Recorder:
    """on_generation: reads each generation's population and costs back from the
    checkpoint just written (what a resumed run would start from); optionally
    stops the run after generation ``stop``."""

    def __init__(self, path: Path, stop: int | None = None) -> None:
        self.path, self.stop = path, stop
        self.generations: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, record: Generation, best: np.ndarray) -> None:
        state = read_checkpoint(self.path).solver.arrays
        self.generations[record.generation] = (
            state["population"],
            state["population_energies"],
        )
        if record.generation == self.stop:
            raise StopRunError


def _without_time(history: list[Generation]) -> list[Generation]:
    return [g._replace(elapsed_s=0.0) for g in history]


@pytest.mark.parametrize(
    "strategy", ["best1bin", "rand1bin", "currenttobest1bin", "randtobest1exp"]
)
@pytest.mark.parametrize("popsize", [1, 3])
def test_a_run_stopped_and_resumed_equals_the_uninterrupted_run_bit_for_bit(
    tmp_path: Path, strategy: str, popsize: int
) -> None:
    settings = DESettings(seed=7, popsize=popsize, maxiter=10, tol=0.0, strategy=strategy)
    full = Recorder(tmp_path / "full.npz")
    expected = run_de(rugged, BOUNDS, X0, settings, on_generation=full, checkpoint=full.path)
    assert sorted(full.generations) == list(range(1, 11))
    for stop in (1, 4, 9):
        path = tmp_path / f"cut{stop}.npz"
        first = Recorder(path, stop)
        with pytest.raises(StopRunError):
            run_de(rugged, BOUNDS, X0, settings, on_generation=first, checkpoint=path)
        rest = Recorder(path)
        resumed = run_de(
            rugged, BOUNDS, X0, settings, on_generation=rest, checkpoint=path, resume=True
        )
        seen = {**first.generations, **rest.generations}
        assert sorted(rest.generations) == list(range(stop + 1, 11))
        for generation, (population, energies) in full.generations.items():
            np.testing.assert_array_equal(seen[generation][0], population)
            np.testing.assert_array_equal(seen[generation][1], energies)
        np.testing.assert_array_equal(resumed.variables, expected.variables)
        assert resumed.cost == expected.cost
        assert resumed.evaluations == expected.evaluations
        assert _without_time(resumed.history) == _without_time(expected.history)


def test_the_history_counts_every_evaluation_and_keeps_the_best(tmp_path: Path) -> None:
    settings = DESettings(seed=1, popsize=2, maxiter=6, tol=0.0)
    outcome = run_de(rugged, BOUNDS, X0, settings)
    members = 2 * 5
    assert [g.generation for g in outcome.history] == list(range(1, 7))
    # The first generation also evaluates the initial population.
    assert [g.evaluations for g in outcome.history] == [members * (k + 2) for k in range(6)]
    best = [g.best_cost for g in outcome.history]
    assert best == sorted(best, reverse=True)  # elitist: the best never gets worse
    assert outcome.cost == best[-1] == pytest.approx(float(rugged(outcome.variables[None])[0]))
    assert not outcome.converged and "maximum number of generations (6)" in outcome.message


def test_a_converged_population_stops_the_search() -> None:
    settings = DESettings(seed=1, popsize=2, maxiter=500, tol=0.5)
    outcome = run_de(lambda p: (p**2).sum(axis=1), BOUNDS, X0, settings)
    assert outcome.converged and outcome.generations < 500
    assert outcome.message.startswith("converged")


def test_non_finite_costs_are_the_worst_cost_not_an_error() -> None:
    def half_diverge(population: np.ndarray) -> np.ndarray:
        costs = rugged(population)
        costs[::2] = np.nan
        return costs

    outcome = run_de(half_diverge, BOUNDS, X0, DESettings(seed=2, popsize=2, maxiter=3))
    assert np.isfinite(outcome.cost)


def test_the_same_settings_give_the_same_search_and_another_seed_another() -> None:
    settings = DESettings(seed=5, popsize=2, maxiter=5, tol=0.0)
    first = run_de(rugged, BOUNDS, X0, settings)
    again = run_de(rugged, BOUNDS, X0, settings)
    other = run_de(rugged, BOUNDS, X0, DESettings(seed=6, popsize=2, maxiter=5, tol=0.0))
    assert _without_time(first.history) == _without_time(again.history)
    np.testing.assert_array_equal(first.variables, again.variables)
    assert _without_time(first.history) != _without_time(other.history)


def test_resuming_a_finished_run_evaluates_nothing(tmp_path: Path) -> None:
    settings = DESettings(seed=5, popsize=2, maxiter=3, tol=0.0)
    path = tmp_path / "c.npz"
    done = run_de(rugged, BOUNDS, X0, settings, checkpoint=path)

    def must_not_run(population: np.ndarray) -> np.ndarray:
        raise AssertionError("evaluated after the last generation")

    again = run_de(must_not_run, BOUNDS, X0, settings, checkpoint=path, resume=True)
    np.testing.assert_array_equal(again.variables, done.variables)
    assert again.history == done.history


@pytest.mark.parametrize(
    ("change", "differs"),
    [
        ({"seed": 6}, "seed"),
        ({"popsize": 3}, "popsize"),
        ({"strategy": "rand1bin"}, "strategy"),
        ({"mutation": 0.7}, "mutation"),
        ({"maxiter": 9}, "maxiter"),
    ],
)
def test_a_checkpoint_of_other_settings_is_refused_before_any_evaluation(
    tmp_path: Path, change: dict[str, object], differs: str
) -> None:
    base = {"seed": 5, "popsize": 2, "maxiter": 4, "tol": 0.0}
    path = tmp_path / "c.npz"
    run_de(rugged, BOUNDS, X0, DESettings(**base), checkpoint=path, identity={"data": "x"})

    def must_not_run(population: np.ndarray) -> np.ndarray:
        raise AssertionError("evaluated before the checkpoint was checked")

    other = DESettings(**{**base, **change})
    message = re.escape(f"checkpoint {path} is of another tuning (differs in: {differs})")
    with pytest.raises(CheckpointError, match=message):
        run_de(
            must_not_run, BOUNDS, X0, other, checkpoint=path, resume=True, identity={"data": "x"}
        )
    with pytest.raises(CheckpointError, match=message):
        check_resume(path, BOUNDS, X0, other, {"data": "x"})


def test_a_checkpoint_of_other_data_or_start_is_refused(tmp_path: Path) -> None:
    settings = DESettings(seed=5, popsize=2, maxiter=4, tol=0.0)
    path = tmp_path / "c.npz"
    run_de(rugged, BOUNDS, X0, settings, checkpoint=path, identity={"data": "x"})
    check_resume(path, BOUNDS, X0, settings, {"data": "x"})  # the matching one passes
    with pytest.raises(CheckpointError, match=r"differs in: data\)"):
        run_de(rugged, BOUNDS, X0, settings, checkpoint=path, resume=True, identity={"data": "y"})
    with pytest.raises(CheckpointError, match=r"differs in: x0\)"):
        run_de(
            rugged,
            BOUNDS,
            X0 * 0.5 + 0.25,
            settings,
            checkpoint=path,
            resume=True,
            identity={"data": "x"},
        )


def test_resume_needs_a_checkpoint(tmp_path: Path) -> None:
    settings = DESettings(seed=5, popsize=2, maxiter=4)
    with pytest.raises(CheckpointError, match="resuming needs a checkpoint file"):
        run_de(rugged, BOUNDS, X0, settings, resume=True)
    missing = tmp_path / "none.npz"
    with pytest.raises(
        CheckpointError, match=re.escape(f"no checkpoint to resume from: {missing} does not")
    ):
        run_de(rugged, BOUNDS, X0, settings, checkpoint=missing, resume=True)


def test_an_interrupt_leaves_the_last_complete_generation(tmp_path: Path) -> None:
    settings = DESettings(seed=5, popsize=2, maxiter=8, tol=0.0)
    path = tmp_path / "c.npz"
    calls = 0

    def interrupted_in_generation_three(population: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        if calls == 4:  # initial population, generations 1 and 2, then 3
            raise KeyboardInterrupt
        return rugged(population)

    with pytest.raises(KeyboardInterrupt):
        run_de(interrupted_in_generation_three, BOUNDS, X0, settings, checkpoint=path)
    assert read_checkpoint(path).generation == 2


def test_a_diverged_member_does_not_make_the_population_converged() -> None:
    """A candidate whose closed loop diverges costs the largest float; the spread of
    such a generation overflows to inf, and scipy's rule inf <= tol * inf says
    "converged" after the first generation. The search must go on until the
    population's costs are really within tol."""

    def half_diverges(population: np.ndarray) -> np.ndarray:
        costs = 1.0 + 0.01 * (population[:, 4] - 0.7) ** 2
        return np.where(population[:, 0] > 0.0, np.inf, costs)

    outcome = run_de(half_diverges, BOUNDS, X0, DESettings(seed=3, popsize=3, maxiter=40))
    assert not np.isfinite(outcome.history[0].mean_cost), "generation 1 must hold a diverged member"
    assert outcome.converged
    assert np.isfinite(outcome.history[-1].mean_cost)
    assert len(outcome.history) > 1
