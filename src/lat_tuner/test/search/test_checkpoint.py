"""checkpoint.npz: round trip, atomic replacement, refusal of damaged or foreign files."""

import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from lat_tuner.errors import CheckpointError
from lat_tuner.search import DESettings
from lat_tuner.search import checkpoint as checkpoint_module
from lat_tuner.search.checkpoint import (
    CheckpointData,
    Generation,
    check_identity,
    read_checkpoint,
    write_checkpoint,
)
from lat_tuner.search.problem import BOUNDS
from lat_tuner.search.scipy_de_state import capture, make_solver


def _data(generations: int = 2) -> CheckpointData:
    settings = DESettings(seed=3, popsize=2)
    solver = make_solver(
        lambda x: np.asarray(x).sum(axis=0),
        BOUNDS,
        np.array([0.0, 0.0, 0.0, 0.0, 1.0]),
        settings,
        np.random.default_rng(settings.seed),
    )
    for _ in range(generations):
        next(solver)
    history = [
        Generation(i + 1, 1.0 / (i + 1), 2.0 / 3.0, 10 * (i + 1), float("inf"), 0.1 * i)
        for i in range(generations)
    ]
    identity = {"seed": 3, "mutation": (0.5, 1.0), "train_fingerprint": "ab" * 32}
    return CheckpointData(capture(solver), generations, 10 * generations, 1.25, history, identity)


@pytest.fixture
def written(tmp_path: Path) -> tuple[Path, CheckpointData]:
    path = tmp_path / "out" / "checkpoint.npz"
    data = _data()
    write_checkpoint(path, data)
    return path, data


def test_what_is_written_reads_back_unchanged(written: tuple[Path, CheckpointData]) -> None:
    path, data = written
    back = read_checkpoint(path)
    assert set(back.solver.arrays) == set(data.solver.arrays)
    for name, array in data.solver.arrays.items():
        assert back.solver.arrays[name].dtype == array.dtype, name
        np.testing.assert_array_equal(back.solver.arrays[name], array)
    assert back.solver.kinds == data.solver.kinds
    assert back.solver.rng_state == data.solver.rng_state
    assert back.solver.library_version == data.solver.library_version
    assert back.history == data.history  # floats exactly, inf included
    assert (back.generation, back.evaluations, back.elapsed_s) == (2, 20, 1.25)
    check_identity(back, data.identity, path)  # tuples come back as lists: still the same


def test_a_new_generation_replaces_the_file_and_leaves_no_temporary(
    written: tuple[Path, CheckpointData],
) -> None:
    path, _ = written
    write_checkpoint(path, _data(3))
    assert read_checkpoint(path).generation == 3
    assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.npz"]


def test_a_failed_write_keeps_the_previous_checkpoint(
    written: tuple[Path, CheckpointData], monkeypatch: pytest.MonkeyPatch
) -> None:
    path, _ = written
    before = path.read_bytes()

    def full_disk(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(checkpoint_module.np, "savez", full_disk)
    with pytest.raises(OSError, match="No space left"):
        write_checkpoint(path, _data(3))
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.npz"]


def _rewrite(path: Path, change: dict[str, object] | None = None, drop: str | None = None) -> None:
    """Rewrite the checkpoint with meta keys changed or an array dropped."""
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"]))
    meta.update(change or {})
    for key in [k for k, v in (change or {}).items() if v is None]:
        del meta[key]
    arrays["meta"] = np.asarray(json.dumps(meta))
    if drop:
        del arrays[drop]
    with open(path, "wb") as stream:
        np.savez(stream, **arrays)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda p: p.unlink(), "no checkpoint to resume from: {path} does not exist"),
        (lambda p: p.write_bytes(b""), "checkpoint {path} is empty"),
        (
            lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
            "checkpoint {path} cannot be read (truncated or not a checkpoint)",
        ),
        (
            lambda p: p.write_text("generation 3\n"),  # numpy's advice to unpickle: not passed on
            "checkpoint {path} cannot be read (truncated or not a checkpoint): not an .npz archive",
        ),
        (lambda p: _rewrite(p, drop="meta"), "checkpoint {path} lacks its meta record"),
        (lambda p: _rewrite(p, {"rng_state": None}), "checkpoint {path} lacks rng_state"),
        (lambda p: _rewrite(p, {"format": 1}), "checkpoint {path} has format 1"),
        (lambda p: _rewrite(p, {"generation": 0}), "generation is 0, not an integer >= 1"),
        (lambda p: _rewrite(p, {"generation": 5}), "history has 2 generations"),
        (lambda p: _rewrite(p, {"elapsed_s": -1.0}), "elapsed_s is -1.0"),
        (lambda p: _rewrite(p, {"history": [{"generation": 1}] * 2}), "history row 1"),
        (
            lambda p: _rewrite(p, drop="solver.population"),
            "solver arrays (",
        ),
    ],
    ids=[
        "missing",
        "empty",
        "truncated",
        "text",
        "no-meta",
        "missing-key",
        "old-format",
        "bad-generation",
        "history-length",
        "bad-time",
        "bad-history",
        "missing-array",
    ],
)
def test_a_damaged_checkpoint_is_refused_with_the_file_and_the_problem(
    written: tuple[Path, CheckpointData], damage: Callable[[Path], object], message: str
) -> None:
    path, _ = written
    damage(path)
    with pytest.raises(CheckpointError, match=re.escape(message.format(path=path))) as info:
        read_checkpoint(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_checkpoint_of_another_tuning_names_what_differs(
    written: tuple[Path, CheckpointData],
) -> None:
    path, data = written
    other = {**data.identity, "seed": 4, "train_fingerprint": "cd" * 32}
    with pytest.raises(
        CheckpointError,
        match=re.escape(f"checkpoint {path} is of another tuning (differs in: seed, train_fing"),
    ):
        check_identity(read_checkpoint(path), other, path)


def test_a_format_2_checkpoint_of_de_still_reads_as_de(
    written: tuple[Path, CheckpointData],
) -> None:
    """Written before CMA-ES: no optimizer, the scipy release under scipy_version."""
    path, data = written
    version = data.solver.library_version
    _rewrite(
        path, {"format": 2, "optimizer": None, "library_version": None, "scipy_version": version}
    )
    back = read_checkpoint(path)
    assert back.optimizer == "de" and back.solver.library_version == version
    _rewrite(path, {"format": 3, "scipy_version": None, "optimizer": "pso", "library_version": "1"})
    with pytest.raises(CheckpointError, match="optimizer is 'pso', not one of de, cmaes"):
        read_checkpoint(path)
