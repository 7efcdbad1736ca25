"""run_generations: the loop DE and CMA-ES share (record, checkpoint, callback, stop)."""

from pathlib import Path

import numpy as np
import pytest
from lat_tuner.search.checkpoint import Generation, read_checkpoint
from lat_tuner.search.generations import GenerationSummary, ResumePoint, run_generations
from lat_tuner.search.state import SolverState


class CountingSearch:
    """A search whose state is a counter; it converges at generation ``stop_at``."""

    optimizer = "de"

    def __init__(self, stop_at: int | None = None, done: int = 0) -> None:
        self.done, self.stop_at = done, stop_at

    def step(self) -> GenerationSummary:
        self.done += 1
        return GenerationSummary(10.0 / self.done, 20.0 / self.done, 4 * self.done, 0.5)

    def stop_reason(self) -> str | None:
        return "converged (test)" if self.done == self.stop_at else None

    def capture(self) -> SolverState:
        return SolverState({"done": np.array([self.done])}, {"done": "array"}, {}, "test 1")

    def best(self) -> tuple[np.ndarray, float]:
        return np.full(5, float(self.done)), 10.0 / max(self.done, 1)


def test_the_search_runs_to_maxiter_and_records_every_generation() -> None:
    outcome = run_generations(CountingSearch(), 4, ResumePoint(), {}, None, None)
    assert outcome.generations == 4 and outcome.evaluations == 16
    assert not outcome.converged
    assert outcome.message == "maximum number of generations (4) reached"
    assert [g.generation for g in outcome.history] == [1, 2, 3, 4]
    assert [g.best_cost for g in outcome.history] == [10.0, 5.0, 10.0 / 3, 2.5]
    assert outcome.cost == 2.5 and list(outcome.variables) == [4.0] * 5


def test_the_stop_reason_ends_the_search_after_its_generation() -> None:
    outcome = run_generations(CountingSearch(stop_at=2), 10, ResumePoint(), {}, None, None)
    assert outcome.generations == 2 and outcome.converged
    assert outcome.message == "converged (test)"


def test_each_generation_is_checkpointed_before_the_callback(tmp_path: Path) -> None:
    """on_generation sees its generation in the checkpoint already, so a stop it raises
    (Ctrl-C) leaves that generation resumable."""
    path = tmp_path / "checkpoint.npz"
    seen: list[tuple[int, int, int]] = []

    def on_generation(record: Generation, best: np.ndarray) -> None:
        data = read_checkpoint(path)
        seen.append((record.generation, data.generation, int(data.solver.arrays["done"][0])))
        assert data.history[-1] == record and data.identity == {"data": "x"}
        assert list(best) == [float(record.generation)] * 5
        if record.generation == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_generations(CountingSearch(), 10, ResumePoint(), {"data": "x"}, path, on_generation)
    assert seen == [(1, 1, 1), (2, 2, 2), (3, 3, 3)]


def test_a_resumed_search_goes_on_from_its_checkpoint_and_keeps_its_history(
    tmp_path: Path,
) -> None:
    path = tmp_path / "checkpoint.npz"
    run_generations(CountingSearch(), 2, ResumePoint(), {}, path, None)
    data = read_checkpoint(path)
    start = ResumePoint.of(data)
    assert start.generation == 2 and start.evaluations == 8 and len(start.history) == 2
    outcome = run_generations(CountingSearch(done=2), 5, start, {}, path, None)
    assert [g.generation for g in outcome.history] == [1, 2, 3, 4, 5]
    assert outcome.history[:2] == data.history
    assert outcome.evaluations == 20


def test_a_search_resumed_after_it_stopped_makes_no_generation() -> None:
    history = (Generation(1, 1.0, 1.0, 4, 0.5, 0.1),)
    search = CountingSearch(stop_at=1, done=1)
    outcome = run_generations(search, 10, ResumePoint(1, 4, 0.1, history), {}, None, None)
    assert outcome.generations == 1 and outcome.converged and search.done == 1
