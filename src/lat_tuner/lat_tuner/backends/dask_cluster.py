"""The objective on a Dask cluster (``distributed``), sections sharded once.

The training sections are split into one shard per worker, balanced by
planning steps; each worker builds the fast evaluator of its shard once and
keeps it in its memory (a future pinned to that worker). Every generation's
population is then sent to all shards, each returns its per-candidate sum of
J, and the sums are added: the same numbers as the in-process backend
(sections are summed in the same order within a shard, and shards in order;
the test holds them equal). ``scheduler`` joins an existing cluster; without
it a LocalCluster with one single-threaded worker per core is started.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.section import PreparedSection
from numpy.typing import NDArray

from lat_tuner.errors import TunerError

if TYPE_CHECKING:  # imported on the workers, where the shards are built
    from lat_sim.closed_loop.fast_evaluator import FastEvaluator


def shard_sections(sections: Sequence[PreparedSection], shards: int) -> list[list[PreparedSection]]:
    """Contiguous shards with about equal planning steps (longest-first would
    reorder the sum; contiguous keeps the in-process summation order)."""
    steps = np.array([s.steps - 1 for s in sections], dtype=float)
    bounds = np.searchsorted(np.cumsum(steps), np.linspace(0, steps.sum(), shards + 1)[1:-1])
    parts = np.split(np.arange(len(sections)), bounds)
    return [[sections[i] for i in part] for part in parts if len(part)]


def _build_shard(sections: list[PreparedSection], threads: int) -> FastEvaluator:
    import numba
    from lat_sim.closed_loop.fast_evaluator import FastEvaluator

    numba.set_num_threads(threads)
    return FastEvaluator.from_sections(sections)


def _shard_costs(
    evaluator: FastEvaluator, rows: NDArray[np.float64], dcfp: tuple[float, ...]
) -> NDArray[np.float64]:
    return evaluator.evaluate_population(rows, dcfp)


class DaskBackend:
    """Population costs summed over section shards held by Dask workers."""

    def __init__(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        scheduler: str | None = None,
        workers: int | None = None,
        connect_timeout_s: float = 20.0,
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as err:  # pragma: no cover - a pinned dependency
            raise TunerError(f"the dask backend needs the 'distributed' package: {err}") from err
        self.dcfp = dcfp.as_tuple()
        self.steps_per_candidate = sum(s.steps - 1 for s in sections)
        self.cluster = None
        try:
            if scheduler:
                self.client = Client(scheduler, timeout=f"{connect_timeout_s}s")
            else:
                n = workers or os.cpu_count() or 1
                self.cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=40,
                )
                self.client = Client(self.cluster)
        except (OSError, TimeoutError) as err:
            raise TunerError(
                f"cannot reach the Dask scheduler {scheduler or 'local'}: {err}"
            ) from err
        addresses = sorted(self.client.scheduler_info()["workers"])
        if not addresses:
            raise TunerError(f"the Dask cluster {scheduler or 'local'} has no workers")
        shards = shard_sections(list(sections), len(addresses))
        self.shards = [
            self.client.submit(
                _build_shard, shard, 1, workers=[address], allow_other_workers=False, pure=False
            )
            for shard, address in zip(shards, addresses, strict=False)
        ]
        self.addresses = addresses[: len(self.shards)]
        self.client.gather(self.shards)  # fail here, not in the first generation

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        rows = np.ascontiguousarray(cfp_rows, dtype=np.float64)
        futures = [
            self.client.submit(
                _shard_costs,
                shard,
                rows,
                self.dcfp,
                workers=[address],
                allow_other_workers=False,
                pure=False,
            )
            for shard, address in zip(self.shards, self.addresses, strict=True)
        ]
        per_shard = self.client.gather(futures)
        # Sum per section in the global order, as the in-process backend does.
        return np.concatenate(per_shard, axis=1).sum(axis=1)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
