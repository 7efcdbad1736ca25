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
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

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
    evaluator: object, rows: NDArray[np.float64], dcfp: tuple[float, ...], settle_s: float
) -> NDArray:
    return evaluator.evaluate_population(rows, dcfp, settle_s=settle_s)  # type: ignore[attr-defined]  # the shard's evaluator is a FastEvaluator on the worker, typed object here


def _shard_ride(
    evaluator: object, rows: NDArray[np.float64], dcfp: tuple[float, ...], settle_s: float
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """J, ride sums, counted rows and sample times of a shard's sections (pooled later)."""
    run = evaluator.evaluate_population_ride(rows, dcfp, settle_s=settle_s)  # type: ignore[attr-defined]  # the shard's evaluator is a FastEvaluator on the worker, typed object here
    return run.costs, run.ride, run.rows, evaluator.ts  # type: ignore[attr-defined]  # the shard's evaluator is a FastEvaluator on the worker, typed object here


class DaskBackend:
    """Population costs summed over section shards held by Dask workers."""

    def __init__(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        scheduler: str | None = None,
        workers: int | None = None,
        connect_timeout_s: float = 20.0,
        settle_s: float = 0.0,
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as err:  # pragma: no cover - a pinned dependency
            raise TunerError(f"the dask backend needs the 'distributed' package: {err}") from err
        self.dcfp = dcfp.as_tuple()
        self.settle_s = settle_s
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

    def _gather(self, task: Callable[..., Any], cfp_rows: NDArray[np.float64]) -> list[Any]:
        """``task(shard, rows, dcfp, settle_s)`` on every shard's worker, results in order."""
        rows = np.ascontiguousarray(cfp_rows, dtype=np.float64)
        futures: list[Any] = [
            self.client.submit(
                task,
                shard,
                rows,
                self.dcfp,
                self.settle_s,
                workers=[address],
                allow_other_workers=False,
                pure=False,
            )
            for shard, address in zip(self.shards, self.addresses, strict=True)
        ]
        return list(self.client.gather(futures))

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        per_shard = self._gather(_shard_costs, cfp_rows)
        # Sum per section in the global order, as the in-process backend does.
        return np.concatenate(per_shard, axis=1).sum(axis=1)

    def costs_and_figures(
        self, cfp_rows: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        from lat_sim.closed_loop.ride_limits import figures_from_sums

        # Sections along axis 1 of J and the sums, axis 0 of the rows and times.
        parts: list[tuple[NDArray, NDArray, NDArray, NDArray]] = self._gather(_shard_ride, cfp_rows)
        costs = np.concatenate([part[0] for part in parts], axis=1)
        ride = np.concatenate([part[1] for part in parts], axis=1)
        rows = np.concatenate([part[2] for part in parts])
        ts = np.concatenate([part[3] for part in parts])
        return costs.sum(axis=1), figures_from_sums(ride, rows, ts)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
