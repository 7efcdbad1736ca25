"""``checkpoint.npz``: the search's complete state after a generation, in one file.

The file holds the optimizer's saved attributes as arrays (``solver.<name>``,
see :mod:`lat_tuner.search.scipy_de_state` for DE and
:mod:`lat_tuner.search.cmaes_state` for CMA-ES) and one JSON string ``meta``:
the optimizer (``de`` or ``cmaes``), the generation count, evaluations,
elapsed time, the history, the random generator's state, the release of the
optimizer's library and the identity of the tuning (seed, settings, data
fingerprint, DCFP, backend, ...). It is written with
:func:`lat_sim.output_files.atomic_write` (a temporary file in the same folder,
synced, renamed over the old one), so a kill or a full disk at any moment leaves
the previous or the new generation, never a mix; a failed write is an
:class:`~lat_sim.output_files.OutputFolderError` (an ``OSError``) naming the file.
Reading checks everything it can without the solver and raises
:class:`CheckpointError` with one line naming the file and the problem.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from lat_sim.output_files import atomic_write
from numpy.typing import NDArray

from lat_tuner.errors import CheckpointError
from lat_tuner.search.settings import FULL_NAMES, OPTIMIZER_NAMES
from lat_tuner.search.state import SolverState

# 1: population, energies and rng only (could not resume exactly); 2: DE only,
# with "scipy_version" (still read, as DE); 3: "optimizer" and "library_version".
FORMAT = 3
OPTIMIZERS = OPTIMIZER_NAMES
FILE_NAME = "checkpoint.npz"
_SOLVER = "solver."
_META_KEYS = (
    "format",
    "generation",
    "evaluations",
    "elapsed_s",
    "history",
    "identity",
    "solver_kinds",
    "rng_state",
    "optimizer",
    "library_version",
)
_FORMAT_2_KEYS = (*_META_KEYS[:-2], "scipy_version")


class Generation(NamedTuple):
    """One generation of the search, as kept in the history (and the checkpoint)."""

    generation: int
    best_cost: float
    mean_cost: float
    evaluations: int
    convergence: float
    elapsed_s: float


class CheckpointData(NamedTuple):
    solver: SolverState
    generation: int
    evaluations: int
    elapsed_s: float
    history: list[Generation]
    identity: dict[str, Any]
    optimizer: str = "de"  # one of OPTIMIZERS


def _jsonable(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def normalized(identity: dict[str, Any]) -> dict[str, Any]:
    """``identity`` as it reads back from JSON (tuples become lists, numpy scalars numbers)."""
    return json.loads(json.dumps(identity, default=_jsonable))


def write_checkpoint(path: Path, data: CheckpointData) -> None:
    """Write ``data`` to ``path`` whole or not at all (:func:`atomic_write`).

    Raises:
        OutputFolderError: the file cannot be written (one line: path and cause).
    """
    meta = {
        "format": FORMAT,
        "generation": data.generation,
        "evaluations": data.evaluations,
        "elapsed_s": data.elapsed_s,
        "history": [g._asdict() for g in data.history],
        "identity": data.identity,
        "solver_kinds": data.solver.kinds,
        "rng_state": data.solver.rng_state,
        "optimizer": data.optimizer,
        "library_version": data.solver.library_version,
    }
    arrays = {f"{_SOLVER}{name}": array for name, array in data.solver.arrays.items()}
    arrays["meta"] = np.asarray(json.dumps(meta, default=_jsonable))
    atomic_write(path, lambda stream: np.savez(stream, allow_pickle=True, **arrays))


def _history(rows: object, where: str) -> list[Generation]:
    if not isinstance(rows, list):
        raise CheckpointError(f"{where}: history is not a list")
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict) or set(row) != set(Generation._fields):
            raise CheckpointError(f"{where}: history row {i + 1} is not a generation record")
        try:
            record = Generation(
                int(row["generation"]),
                float(row["best_cost"]),
                float(row["mean_cost"]),
                int(row["evaluations"]),
                float(row["convergence"]),
                float(row["elapsed_s"]),
            )
        except (TypeError, ValueError) as err:
            raise CheckpointError(f"{where}: history row {i + 1}: {err}") from err
        if record.generation != i + 1 or math.isnan(record.best_cost):
            raise CheckpointError(f"{where}: history row {i + 1} is damaged")
        out.append(record)
    return out


def _count(meta: dict[str, Any], key: str, where: str, low: int) -> int:
    value = meta[key]
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise CheckpointError(f"{where}: {key} is {value!r}, not an integer >= {low}")
    return value


def read_checkpoint(path: Path) -> CheckpointData:
    """The checkpoint at ``path``, checked for completeness and damage."""
    where = f"checkpoint {path}"
    if not path.is_file():
        raise CheckpointError(f"no checkpoint to resume from: {path} does not exist")
    if path.stat().st_size == 0:
        raise CheckpointError(f"{where} is empty")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays: dict[str, NDArray[Any]] = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
        # numpy's text for bytes that are not an .npz advises loading them unsafely
        # (allow_pickle): never passed on
        why = "not an .npz archive" if "allow_pickle" in str(err) else str(err)
        raise CheckpointError(
            f"{where} cannot be read (truncated or not a checkpoint): {why}"
        ) from err
    if "meta" not in arrays:
        raise CheckpointError(f"{where} lacks its meta record: not a checkpoint of this tuner")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except ValueError as err:
        raise CheckpointError(f"{where}: meta record is not JSON: {err}") from err
    if not isinstance(meta, dict):
        raise CheckpointError(f"{where}: meta record is not a JSON object")
    if meta.get("format") == 2:  # written before CMA-ES: always DE
        missing = [k for k in _FORMAT_2_KEYS if k not in meta]
        meta = {**meta, "optimizer": "de", "library_version": meta.get("scipy_version")}
    else:
        missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise CheckpointError(f"{where} lacks {', '.join(missing)}")
    if meta["format"] not in (2, FORMAT):
        raise CheckpointError(
            f"{where} has format {meta['format']!r}, this tuner reads formats 2 and {FORMAT}: "
            "start without --resume"
        )
    if meta["optimizer"] not in OPTIMIZERS:
        raise CheckpointError(
            f"{where}: optimizer is {meta['optimizer']!r}, not one of {', '.join(OPTIMIZERS)}"
        )
    generation = _count(meta, "generation", where, 1)
    evaluations = _count(meta, "evaluations", where, 0)
    elapsed = meta["elapsed_s"]
    if not isinstance(elapsed, (int, float)) or not math.isfinite(elapsed) or elapsed < 0:
        raise CheckpointError(f"{where}: elapsed_s is {elapsed!r}, not a time >= 0")
    history = _history(meta["history"], where)
    if len(history) != generation:
        raise CheckpointError(
            f"{where}: history has {len(history)} generations, the state is of generation "
            f"{generation}"
        )
    kinds = meta["solver_kinds"]
    if not isinstance(kinds, dict) or not isinstance(meta["identity"], dict):
        raise CheckpointError(f"{where}: solver_kinds or identity is not a JSON object")
    solver_arrays = {k.removeprefix(_SOLVER): v for k, v in arrays.items() if k.startswith(_SOLVER)}
    if set(solver_arrays) != set(kinds):
        raise CheckpointError(
            f"{where}: solver arrays ({', '.join(sorted(solver_arrays))}) and their kinds "
            f"({', '.join(sorted(kinds))}) differ"
        )
    state = SolverState(solver_arrays, kinds, meta["rng_state"], str(meta["library_version"]))
    return CheckpointData(
        state,
        generation,
        evaluations,
        float(elapsed),
        history,
        meta["identity"],
        meta["optimizer"],
    )


def check_optimizer(data: CheckpointData, optimizer: str, path: Path) -> None:
    """Refuse a checkpoint written by the other optimizer."""
    if data.optimizer != optimizer:
        raise CheckpointError(
            f"checkpoint {path} is of a {FULL_NAMES[data.optimizer]} search "
            f"(--optimizer {data.optimizer}), this run is --optimizer {optimizer}: "
            "start without --resume or use another --out"
        )


def check_identity(data: CheckpointData, identity: dict[str, Any], path: Path) -> None:
    """Refuse a checkpoint written by another tuning (data, DCFP, seed, settings...)."""
    saved, wanted = normalized(data.identity), normalized(identity)
    if saved != wanted:
        changed = sorted(k for k in set(saved) | set(wanted) if saved.get(k) != wanted.get(k))
        raise CheckpointError(
            f"checkpoint {path} is of another tuning (differs in: {', '.join(changed)}); "
            "start without --resume or use another --out"
        )
