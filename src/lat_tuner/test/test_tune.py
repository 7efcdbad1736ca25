"""tune(): the caller's backend, the result, checkpoints of the tuning."""

import re
from pathlib import Path

import numpy as np
import pytest
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.data.synthetic import random_sections
from lat_tuner.backends.base import InProcessBackend, ReferenceBackend
from lat_tuner.errors import CheckpointError, TunerError
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search import CMAESSettings, DESettings, Generation
from lat_tuner.search.problem import initial_variables
from lat_tuner.tune import check_checkpoint, tune

SETTINGS = DESettings(seed=3, popsize=2, maxiter=4, tol=0.0)


class CountingBackend(InProcessBackend):
    """The in-process backend, counting what tune asks of it."""

    def __init__(self, *args: object) -> None:
        super().__init__(*args)  # type: ignore[arg-type]  # the parent class takes these
        self.populations: list[int] = []
        self.closed = False

    def costs(self, cfp_rows: np.ndarray) -> np.ndarray:
        self.populations.append(len(cfp_rows))
        return super().costs(cfp_rows)

    def close(self) -> None:
        self.closed = True


def test_tune_evaluates_on_the_callers_backend_and_leaves_it_open(small_data: tuple) -> None:
    train, _ = small_data
    dcfp = paper_dcfp("A")
    backend = CountingBackend(train, dcfp)
    result = tune(train, dcfp, SETTINGS, backend)
    assert backend.populations == [10] * 5  # initial population + 4 generations, 2 x 5 each
    assert not backend.closed
    assert result.backend == "CountingBackend"
    assert result.settings == SETTINGS
    assert result.steps_per_candidate == sum(s.steps - 1 for s in train)
    assert result.outcome.generations == 4 and result.outcome.evaluations == 50
    np.testing.assert_allclose(result.initial_cfp.as_tuple()[:4], 10 ** initial_variables(dcfp)[:4])
    assert result.initial_cfp.decay == 1.0 and result.tuned_cfp.w_curvature_accel == 1.0


@pytest.mark.slow
def test_tuning_improves_the_training_cost_and_is_deterministic(small_data: tuple) -> None:
    train, _ = small_data
    dcfp = paper_dcfp("A")
    settings = DESettings(seed=3, popsize=4, maxiter=15, tol=0.0)
    backend = InProcessBackend(train, dcfp)
    first = tune(train, dcfp, settings, backend)
    again = tune(train, dcfp, settings, backend)
    np.testing.assert_array_equal(first.outcome.variables, again.outcome.variables)
    assert [g._replace(elapsed_s=0) for g in first.outcome.history] == [
        g._replace(elapsed_s=0) for g in again.outcome.history
    ]
    start = evaluate_reference(train, first.initial_cfp, dcfp).total_cost
    best = evaluate_reference(train, first.tuned_cfp, dcfp).total_cost
    # The search's cost (fast evaluator) is the reference cost to 1e-6 (design section 5).
    assert best == pytest.approx(first.outcome.cost, rel=1e-6)
    assert best < 0.95 * start  # the start (DCFP) is in the population; DE found better
    other = tune(train, dcfp, DESettings(seed=4, popsize=4, maxiter=15, tol=0.0), backend)
    assert not np.array_equal(other.outcome.variables, first.outcome.variables)


def test_a_stopped_tuning_resumes_to_the_identical_result(
    tmp_path: Path, small_data: tuple
) -> None:
    train, _ = small_data
    dcfp = paper_dcfp("D")
    backend = InProcessBackend(train, dcfp)
    settings = DESettings(seed=5, popsize=3, maxiter=8, tol=0.0)
    full = tune(train, dcfp, settings, backend)
    path = tmp_path / "checkpoint.npz"

    def stop_after_three(record: Generation, best: object) -> None:
        if record.generation == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(train, dcfp, settings, backend, on_generation=stop_after_three, checkpoint=path)
    check_checkpoint(path, train, dcfp, settings, "inprocess")
    resumed = tune(train, dcfp, settings, backend, checkpoint=path, resume=True)
    np.testing.assert_array_equal(resumed.outcome.variables, full.outcome.variables)
    assert resumed.tuned_cfp == full.tuned_cfp
    assert [g.mean_cost for g in resumed.outcome.history] == [
        g.mean_cost for g in full.outcome.history
    ]


def test_a_checkpoint_of_other_data_dcfp_or_backend_is_refused(
    tmp_path: Path, small_data: tuple
) -> None:
    train, test = small_data
    dcfp = paper_dcfp("D")
    path = tmp_path / "checkpoint.npz"
    tune(train, dcfp, SETTINGS, InProcessBackend(train, dcfp), checkpoint=path)
    cases = [
        (test, dcfp, InProcessBackend(test, dcfp), "train_fingerprint"),
        (train, paper_dcfp("E"), InProcessBackend(train, paper_dcfp("E")), "dcfp, x0"),
        (train, dcfp, ReferenceBackend(train, dcfp), "backend"),
    ]
    for sections, other_dcfp, backend, differs in cases:
        message = re.escape(f"checkpoint {path} is of another tuning (differs in: {differs})")
        with pytest.raises(CheckpointError, match=message):
            tune(sections, other_dcfp, SETTINGS, backend, checkpoint=path, resume=True)
        name = "reference" if isinstance(backend, ReferenceBackend) else "inprocess"
        with pytest.raises(CheckpointError, match=message):
            check_checkpoint(path, sections, other_dcfp, SETTINGS, name)


def test_tune_refuses_no_data_and_settings_of_another_type(small_data: tuple) -> None:
    train, _ = small_data
    dcfp = paper_dcfp("A")
    backend = InProcessBackend(train, dcfp)
    with pytest.raises(TunerError, match="no training sections"):
        tune([], dcfp, SETTINGS, backend)
    with pytest.raises(TunerError, match="must be a DESettings or CMAESSettings, got dict"):
        tune(train, dcfp, {"seed": 1}, backend)  # type: ignore[arg-type]  # a wrong type on purpose


CMAES = CMAESSettings(seed=3, popsize=1, maxiter=3, tol=0.0)


def test_cmaes_tunes_through_the_callers_backend_a_population_at_once(small_data: tuple) -> None:
    train, _ = small_data
    dcfp = paper_dcfp("A")
    backend = CountingBackend(train, dcfp)
    result = tune(train, dcfp, CMAES, backend)
    assert backend.populations == [5] * 3  # one call per generation, popsize 1 x 5
    assert result.settings == CMAES and result.settings.optimizer == "cmaes"
    assert result.outcome.generations == 3 and result.outcome.evaluations == 15
    assert result.tuned_cfp.w_curvature_accel == 1.0
    cost = evaluate_reference(train, result.tuned_cfp, dcfp).total_cost
    assert cost == pytest.approx(result.outcome.cost, rel=1e-6)


def test_cmaes_evaluates_on_the_reference_backend_too() -> None:
    # One short section with noisy lane estimates: the reference backend's closed
    # loops (OSQP, one per candidate) are this test's time.
    train = random_sections(11, 1, duration_s=(4.0, 4.0))
    dcfp = paper_dcfp("B")
    settings = CMAESSettings(seed=2, popsize=1, maxiter=1)
    fast = tune(train, dcfp, settings, InProcessBackend(train, dcfp))
    reference = tune(train, dcfp, settings, ReferenceBackend(train, dcfp))
    np.testing.assert_array_equal(reference.outcome.variables, fast.outcome.variables)
    assert reference.outcome.cost == pytest.approx(fast.outcome.cost, rel=1e-6)


def test_a_stopped_cmaes_tuning_resumes_and_a_de_checkpoint_is_refused(
    tmp_path: Path, small_data: tuple
) -> None:
    train, _ = small_data
    dcfp = paper_dcfp("D")
    backend = InProcessBackend(train, dcfp)
    settings = CMAESSettings(seed=5, maxiter=6, tol=0.0)
    full = tune(train, dcfp, settings, backend)
    path = tmp_path / "checkpoint.npz"

    def stop_after_two(record: Generation, best: object) -> None:
        if record.generation == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(train, dcfp, settings, backend, on_generation=stop_after_two, checkpoint=path)
    check_checkpoint(path, train, dcfp, settings, "inprocess")
    with pytest.raises(CheckpointError, match=r"is of a CMA-ES search \(--optimizer cmaes\)"):
        check_checkpoint(path, train, dcfp, SETTINGS, "inprocess")
    resumed = tune(train, dcfp, settings, backend, checkpoint=path, resume=True)
    np.testing.assert_array_equal(resumed.outcome.variables, full.outcome.variables)
    assert [g.mean_cost for g in resumed.outcome.history] == [
        g.mean_cost for g in full.outcome.history
    ]
    de_path = tmp_path / "de.npz"
    tune(train, dcfp, SETTINGS, backend, checkpoint=de_path)
    with pytest.raises(CheckpointError, match=r"differential evolution search \(--optimizer de\)"):
        tune(train, dcfp, settings, backend, checkpoint=de_path, resume=True)


@pytest.mark.parametrize(
    "settings", [SETTINGS, CMAESSettings(seed=3, popsize=2, maxiter=4, tol=0.0)]
)
def test_a_limit_every_candidate_holds_leaves_the_search_as_it_was(
    small_data: tuple, settings: object
) -> None:
    """Deb's rule 2: among feasible candidates the lower J wins, so the ranking values are
    J and the search is the unconstrained one, bit for bit."""
    from lat_sim.closed_loop.ride_limits import RideLimit

    train, _ = small_data
    dcfp = paper_dcfp("A")
    free = tune(train, dcfp, settings, InProcessBackend(train, dcfp))  # type: ignore[arg-type]  # a test double passed where the real type is declared
    loose = (RideLimit("offset_peak", 1e6),)
    held = tune(train, dcfp, settings, InProcessBackend(train, dcfp), limits=loose)  # type: ignore[arg-type]  # a test double passed where the real type is declared
    assert [(g.best_cost, g.mean_cost, g.evaluations) for g in held.outcome.history] == [
        (g.best_cost, g.mean_cost, g.evaluations) for g in free.outcome.history
    ]
    np.testing.assert_array_equal(held.outcome.variables, free.outcome.variables)
    assert held.feasible is True and held.train_figures is not None
    assert free.feasible is None and free.train_figures is None


def test_a_binding_limit_is_held_by_the_result_and_its_figures_are_the_kernels(
    small_data: tuple,
) -> None:
    from lat_sim.closed_loop.ride_limits import LIMIT_NAMES, RideLimit

    train, _ = small_data
    dcfp = paper_dcfp("B")
    settings = DESettings(seed=7, popsize=4, maxiter=12, tol=0.0)
    backend = InProcessBackend(train, dcfp, 0.5)
    free = tune(train, dcfp, settings, backend, settle_s=0.5)
    _, figures = backend.costs_and_figures(np.array([free.tuned_cfp.as_tuple()]))
    jerk = float(figures[0, LIMIT_NAMES.index("lateral_jerk_rms")])
    limit = (RideLimit("lateral_jerk_rms", 0.9 * jerk),)
    held = tune(train, dcfp, settings, backend, settle_s=0.5, limits=limit)
    assert held.feasible is True and held.settle_s == 0.5 and held.limits == limit
    assert held.train_figures is not None
    assert held.train_figures["lateral_jerk_rms"] <= 0.9 * jerk
    assert held.outcome.cost == backend.costs(np.array([held.tuned_cfp.as_tuple()]))[0]
    assert held.outcome.cost >= free.outcome.cost  # comfort costs tracking


def test_no_feasible_candidate_gives_an_infeasible_result(small_data: tuple) -> None:
    from lat_sim.closed_loop.ride_limits import RideLimit

    train, _ = small_data
    dcfp = paper_dcfp("A")
    limit = (RideLimit("offset_peak", 1e-9),)
    result = tune(train, dcfp, SETTINGS, InProcessBackend(train, dcfp), limits=limit)
    assert result.feasible is False
    assert result.outcome.cost >= 1e150  # the ranking value of an infeasible candidate


def test_limits_need_a_backend_with_figures(small_data: tuple) -> None:
    from lat_sim.closed_loop.ride_limits import RideLimit

    class CostsOnly:
        steps_per_candidate = 1

        def costs(self, rows: np.ndarray) -> np.ndarray:
            return np.ones(len(rows))

        def close(self) -> None:
            pass

    train, _ = small_data
    with pytest.raises(TunerError, match="gives no driving-dynamics figures for --limit"):
        tune(train, paper_dcfp("A"), SETTINGS, CostsOnly(), limits=(RideLimit("offset_peak", 1),))
