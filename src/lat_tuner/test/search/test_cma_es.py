"""run_cmaes: the search loop, its checkpoints, exact resume (also after SIGKILL)."""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cmaes import CMA
from lat_tuner.errors import CheckpointError
from lat_tuner.search import (
    CMAESSettings,
    DESettings,
    Generation,
    check_resume,
    check_resume_cmaes,
    run_cmaes,
    run_de,
)
from lat_tuner.search.checkpoint import read_checkpoint
from lat_tuner.search.problem import BOUNDS

X0 = np.array([0.0, 0.0, 0.0, 0.0, 1.0])


def rugged(population: np.ndarray) -> np.ndarray:
    """(P, 5) -> (P,): many local minima, so the distribution keeps moving."""
    w, beta = population[:, :4], population[:, 4]
    return ((w - 1.3) ** 2).sum(axis=1) + 2 * np.sin(3 * w).sum(axis=1) + (beta - 0.7) ** 2


class StopRunError(Exception):
    pass


# What a generation is compared by: the candidates, their costs, the distribution.
COMPARED = ("population", "costs", "_mean", "_sigma", "_C", "_p_sigma", "_pc", "best_variables")


class Recorder:
    """on_generation: reads each generation's state back from the checkpoint just
    written (what a resumed run would start from); optionally stops after ``stop``."""

    def __init__(self, path: Path, stop: int | None = None) -> None:
        self.path, self.stop = path, stop
        self.generations: dict[int, dict[str, np.ndarray]] = {}

    def __call__(self, record: Generation, best: np.ndarray) -> None:
        arrays = read_checkpoint(self.path).solver.arrays
        self.generations[record.generation] = {name: arrays[name] for name in COMPARED}
        if record.generation == self.stop:
            raise StopRunError


def _without_time(history: list[Generation]) -> list[Generation]:
    return [g._replace(elapsed_s=0.0) for g in history]


def _assert_same_generations(got: dict, expected: dict) -> None:
    assert sorted(got) == sorted(expected)
    for generation, arrays in expected.items():
        for name, array in arrays.items():
            np.testing.assert_array_equal(
                got[generation][name], array, err_msg=f"{generation} {name}"
            )


@pytest.mark.parametrize(
    "settings",
    [CMAESSettings(seed=7, maxiter=12, tol=0.0), CMAESSettings(seed=8, popsize=3, maxiter=12)],
    ids=["default-population", "popsize3"],
)
def test_a_run_stopped_and_resumed_equals_the_uninterrupted_run_bit_for_bit(
    tmp_path: Path, settings: CMAESSettings
) -> None:
    full = Recorder(tmp_path / "full.npz")
    expected = run_cmaes(rugged, BOUNDS, X0, settings, on_generation=full, checkpoint=full.path)
    assert sorted(full.generations) == list(range(1, expected.generations + 1))
    for stop in (1, 4, 9):
        path = tmp_path / f"cut{stop}.npz"
        first = Recorder(path, stop)
        with pytest.raises(StopRunError):
            run_cmaes(rugged, BOUNDS, X0, settings, on_generation=first, checkpoint=path)
        rest = Recorder(path)
        resumed = run_cmaes(
            rugged, BOUNDS, X0, settings, on_generation=rest, checkpoint=path, resume=True
        )
        assert min(rest.generations) == stop + 1
        _assert_same_generations({**first.generations, **rest.generations}, full.generations)
        np.testing.assert_array_equal(resumed.variables, expected.variables)
        assert (resumed.cost, resumed.evaluations) == (expected.cost, expected.evaluations)
        assert _without_time(resumed.history) == _without_time(expected.history)


# A process that imports the search once (most of a new interpreter's time) and then
# forks one search per out-folder read from stdin, printing each child's pid; each
# child runs a CMA-ES search with a checkpoint and copies every generation's
# checkpoint to gen_<k>.npz. Once stdin ends it waits for its children and prints,
# per child, "<pid> <exit code>" (negative: the signal that ended it).
FORK_SERVER = """
import os, shutil, sys, time
from pathlib import Path
import numpy as np
from lat_tuner.search import CMAESSettings, run_cmaes
from lat_tuner.search.problem import BOUNDS

def slow_rugged(population):
    time.sleep(0.02)  # time for the parent to kill between generations
    w, beta = population[:, :4], population[:, 4]
    return ((w - 1.3) ** 2).sum(axis=1) + 2 * np.sin(3 * w).sum(axis=1) + (beta - 0.7) ** 2

def search(out):
    def keep(record, best):
        shutil.copy(out / "checkpoint.npz", out / f"gen_{record.generation:03d}.npz")

    settings = CMAESSettings(seed=11, popsize=2, maxiter=16, tol=0.0)
    run_cmaes(slow_rugged, BOUNDS, np.array([0.0, 0.0, 0.0, 0.0, 1.0]), settings,
              on_generation=keep, checkpoint=out / "checkpoint.npz")

children = []
for line in sys.stdin:
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            search(Path(line.strip()))
            code = 0
        finally:
            os._exit(code)
    children.append(pid)
    print(pid, flush=True)
for pid in children:
    _, status = os.waitpid(pid, 0)
    print(pid, os.waitstatus_to_exitcode(status), flush=True)
"""
CHILD_SETTINGS = CMAESSettings(seed=11, popsize=2, maxiter=16, tol=0.0)  # the children's


def _run_here(out: Path, resume: bool) -> None:
    """The child's search (the same cost, without the sleep) in this process."""

    def keep(record: Generation, best: np.ndarray) -> None:
        shutil.copy(out / "checkpoint.npz", out / f"gen_{record.generation:03d}.npz")

    checkpoint = out / "checkpoint.npz"
    run_cmaes(
        rugged, BOUNDS, X0, CHILD_SETTINGS, on_generation=keep, checkpoint=checkpoint, resume=resume
    )


def _generations(out: Path) -> dict[int, dict[str, np.ndarray]]:
    found = {}
    for path in sorted(out.glob("gen_*.npz")):
        arrays = read_checkpoint(path).solver.arrays
        found[int(path.stem[4:])] = {name: arrays[name] for name in COMPARED}
    return found


def test_a_sigkilled_search_resumes_bit_for_bit_at_every_kill_point(tmp_path: Path) -> None:
    """Three searches in processes of their own (forked from one that imported the search
    once), each SIGKILLed once its checkpoint holds its generation; each resumes here."""
    kill_points = (1, 5, 11)
    cuts = {kill_at: tmp_path / f"cut{kill_at}" for kill_at in kill_points}
    server = subprocess.Popen(
        [sys.executable, "-c", FORK_SERVER],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert server.stdin is not None and server.stdout is not None
    for cut in cuts.values():
        cut.mkdir()
        server.stdin.write(f"{cut}\n")
    server.stdin.flush()
    full = tmp_path / "full"  # uninterrupted, meanwhile (while the server imports)
    full.mkdir()
    _run_here(full, resume=False)
    expected = _generations(full)
    assert sorted(expected) == list(range(1, 17))
    final = read_checkpoint(full / "checkpoint.npz")
    pids = {}
    for kill_at in kill_points:
        line = server.stdout.readline()
        assert line, f"the fork server ended: {server.communicate()[1]}"
        pids[kill_at] = int(line)
    deadline = time.monotonic() + 60
    running = dict(pids)
    while running and time.monotonic() < deadline:
        for kill_at, pid in list(running.items()):
            checkpoint = cuts[kill_at] / "checkpoint.npz"
            try:
                if checkpoint.is_file() and read_checkpoint(checkpoint).generation >= kill_at:
                    os.kill(pid, signal.SIGKILL)
                    del running[kill_at]
            except CheckpointError:  # pragma: no cover - never a partial file: replaced whole
                raise
        time.sleep(0.002)
    out, err = server.communicate(timeout=30)  # stdin ends: it reports how each ended
    assert server.returncode == 0, err
    ended = dict(line.split() for line in out.splitlines())
    for kill_at, pid in pids.items():
        assert ended[str(pid)] == str(-signal.SIGKILL), f"search {kill_at} ended unkilled: {err}"
    for kill_at, cut in cuts.items():
        checkpoint = cut / "checkpoint.npz"
        saved = read_checkpoint(checkpoint)  # the kill left a whole checkpoint
        assert kill_at <= saved.generation < 16
        # The killed generation's copy may not have been made: the checkpoint is it.
        (cut / f"gen_{saved.generation:03d}.npz").write_bytes(checkpoint.read_bytes())
        # The killed child's generations are the uninterrupted run's so far.
        _assert_same_generations(
            _generations(cut), {g: expected[g] for g in range(1, saved.generation + 1)}
        )
        _run_here(cut, resume=True)
        _assert_same_generations(_generations(cut), expected)
        back = read_checkpoint(checkpoint)
        assert _without_time(back.history) == _without_time(final.history)
        assert [g.elapsed_s for g in back.history[: saved.generation]] == [
            g.elapsed_s for g in saved.history
        ]


def test_the_history_counts_every_evaluation_and_keeps_the_best_so_far() -> None:
    settings = CMAESSettings(seed=1, popsize=2, maxiter=8, tol=0.0)
    outcome = run_cmaes(rugged, BOUNDS, X0, settings)
    assert [g.generation for g in outcome.history] == list(range(1, 9))
    assert [g.evaluations for g in outcome.history] == [10 * (k + 1) for k in range(8)]
    assert outcome.evaluations == 80
    best = [g.best_cost for g in outcome.history]
    assert best == sorted(best, reverse=True)  # the best so far never gets worse
    assert outcome.cost == best[-1] == float(rugged(outcome.variables[None])[0])
    assert not outcome.converged and "maximum number of generations (8)" in outcome.message


def test_the_default_population_is_cmaes_own() -> None:
    outcome = run_cmaes(rugged, BOUNDS, X0, CMAESSettings(seed=1, maxiter=2, tol=0.0))
    assert [g.evaluations for g in outcome.history] == [8, 16]  # 4 + floor(3 ln 5)


def test_every_candidate_lies_in_the_box_and_a_population_is_evaluated_at_once() -> None:
    calls: list[np.ndarray] = []

    def recording(population: np.ndarray) -> np.ndarray:
        calls.append(population.copy())
        return rugged(population)

    run_cmaes(recording, BOUNDS, X0, CMAESSettings(seed=2, popsize=3, maxiter=5, sigma0=1.0))
    assert [c.shape for c in calls] == [(15, 5)] * 5
    box = np.array(BOUNDS)
    for population in calls:
        assert np.all(population >= box[:, 0]) and np.all(population <= box[:, 1])


def test_a_generation_within_tol_stops_the_search() -> None:
    outcome = run_cmaes(
        lambda p: (p**2).sum(axis=1) + 1.0, BOUNDS, X0, CMAESSettings(seed=1, maxiter=500, tol=0.5)
    )
    assert outcome.converged and outcome.generations < 500
    assert outcome.message == "converged (generation costs within tol)"


def test_cmaes_own_stopping_criterion_stops_the_search(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(CMA, "should_stop", lambda self: self.generation >= 3)
    outcome = run_cmaes(rugged, BOUNDS, X0, CMAESSettings(seed=1, maxiter=50, tol=0.0))
    assert outcome.converged and outcome.generations == 3
    assert "should_stop" in outcome.message


def test_non_finite_costs_are_the_worst_cost_not_an_error() -> None:
    def half_diverge(population: np.ndarray) -> np.ndarray:
        costs = rugged(population)
        costs[::2] = np.nan
        costs[1] = np.inf
        return costs

    outcome = run_cmaes(half_diverge, BOUNDS, X0, CMAESSettings(seed=2, maxiter=4))
    assert np.isfinite(outcome.cost) and outcome.generations == 4


def test_the_same_settings_give_the_same_search_and_another_seed_another() -> None:
    settings = CMAESSettings(seed=5, maxiter=5, tol=0.0)
    first = run_cmaes(rugged, BOUNDS, X0, settings)
    again = run_cmaes(rugged, BOUNDS, X0, settings)
    other = run_cmaes(rugged, BOUNDS, X0, CMAESSettings(seed=6, maxiter=5, tol=0.0))
    assert _without_time(first.history) == _without_time(again.history)
    np.testing.assert_array_equal(first.variables, again.variables)
    assert _without_time(first.history) != _without_time(other.history)


def test_sigma0_sets_the_first_generation_spread() -> None:
    spreads = []
    for sigma0 in (0.01, 0.3):
        seen: list[np.ndarray] = []

        def recording(population: np.ndarray, seen: list[np.ndarray] = seen) -> np.ndarray:
            seen.append(population)
            return rugged(population)

        run_cmaes(recording, BOUNDS, X0, CMAESSettings(seed=3, maxiter=1, sigma0=sigma0))
        spreads.append(np.std(seen[0][:, 0]))
    assert spreads[0] < 0.5 < spreads[1]  # log10 w_d: 0.16 decades against 4.8


def test_resuming_a_finished_run_evaluates_nothing(tmp_path: Path) -> None:
    settings = CMAESSettings(seed=5, maxiter=3, tol=0.0)
    path = tmp_path / "c.npz"
    done = run_cmaes(rugged, BOUNDS, X0, settings, checkpoint=path)

    def must_not_run(population: np.ndarray) -> np.ndarray:
        raise AssertionError("evaluated after the last generation")

    again = run_cmaes(must_not_run, BOUNDS, X0, settings, checkpoint=path, resume=True)
    np.testing.assert_array_equal(again.variables, done.variables)
    assert again.history == done.history and again.message == done.message


@pytest.mark.parametrize(
    ("change", "differs"),
    [
        ({"seed": 6}, "seed"),
        ({"popsize": 3}, "popsize"),
        ({"sigma0": 0.3}, "sigma0"),
        ({"maxiter": 9}, "maxiter"),
        ({"tol": 0.2}, "tol"),
    ],
)
def test_a_checkpoint_of_other_settings_is_refused_before_any_evaluation(
    tmp_path: Path, change: dict[str, object], differs: str
) -> None:
    base = {"seed": 5, "maxiter": 4, "tol": 0.0}
    path = tmp_path / "c.npz"
    run_cmaes(rugged, BOUNDS, X0, CMAESSettings(**base), checkpoint=path, identity={"data": "x"})

    def must_not_run(population: np.ndarray) -> np.ndarray:
        raise AssertionError("evaluated before the checkpoint was checked")

    other = CMAESSettings(**{**base, **change})  # type: ignore[arg-type]  # mypy cannot count ** of a dict
    message = re.escape(f"checkpoint {path} is of another tuning (differs in: {differs})")
    with pytest.raises(CheckpointError, match=message):
        run_cmaes(
            must_not_run, BOUNDS, X0, other, checkpoint=path, resume=True, identity={"data": "x"}
        )
    with pytest.raises(CheckpointError, match=message):
        check_resume_cmaes(path, BOUNDS, X0, other, {"data": "x"})


def test_a_checkpoint_of_the_other_optimizer_is_refused_with_one_line(tmp_path: Path) -> None:
    de_path, cma_path = tmp_path / "de.npz", tmp_path / "cma.npz"
    run_de(rugged, BOUNDS, X0, DESettings(seed=5, popsize=1, maxiter=2), checkpoint=de_path)
    run_cmaes(rugged, BOUNDS, X0, CMAESSettings(seed=5, maxiter=2), checkpoint=cma_path)
    with pytest.raises(CheckpointError) as info:
        run_cmaes(
            rugged, BOUNDS, X0, CMAESSettings(seed=5, maxiter=2), checkpoint=de_path, resume=True
        )
    assert str(info.value) == (
        f"checkpoint {de_path} is of a differential evolution search (--optimizer de), "
        "this run is --optimizer cmaes: start without --resume or use another --out"
    )
    with pytest.raises(CheckpointError, match=r"is of a CMA-ES search \(--optimizer cmaes\), "):
        check_resume(cma_path, BOUNDS, X0, DESettings(seed=5, popsize=1, maxiter=2))


def test_an_interrupt_leaves_the_last_complete_generation(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    calls = 0

    def interrupted_in_generation_three(population: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        if calls == 3:
            raise KeyboardInterrupt
        return rugged(population)

    with pytest.raises(KeyboardInterrupt):
        run_cmaes(
            interrupted_in_generation_three, BOUNDS, X0, CMAESSettings(maxiter=8), checkpoint=path
        )
    assert read_checkpoint(path).generation == 2
    assert read_checkpoint(path).optimizer == "cmaes"
