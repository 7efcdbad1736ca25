"""Evaluators of a population of candidate CFPs: the tuner's objective.

Each backend maps (P, 6) CFP rows to (P,) summed closed-loop costs J over
the training sections (paper eq. 10: the sum over sections).

- ``inprocess``: lat_sim's fast evaluator (Riccati + exact active set,
  compiled, both cores), equal to the reference to 1e-6.
- ``reference``: lat_sim's reference evaluator, OSQP at every step (slow;
  for checks).
- ``dask``: the fast evaluator on a Dask cluster, sections sharded across
  workers once (:mod:`lat_tuner.backends.dask_cluster`); ``scheduler`` joins
  a running cluster, else ``workers`` local worker processes are started.
- ``ros``: lock-step replays through running planner nodes, ``workers``
  planner/sim pairs in namespaces (:mod:`lat_tuner.backends.ros_pairs`).

Every backend leaves the first ``settle_s`` seconds of each section out of J
(``--settle``). With ``--limit`` the tuner also needs each candidate's driving-dynamics
figures (:mod:`lat_sim.closed_loop.ride_limits`): ``costs_and_figures`` of the
inprocess, reference and dask backends (:class:`FigureBackend`); the ros backend
refuses limits (its replays would have to return every row of every candidate; use
``--validate-ros`` on the result instead).

The caller builds a backend with :func:`make_backend` and closes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from lat_planner.qp_solver import OsqpSolver
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.driving_dynamics import OFFSET_LIMIT_M, section_dynamics, settled
from lat_sim.closed_loop.evaluation import section_cost
from lat_sim.closed_loop.ride_limits import RIDE_SUMS, figures_from_sums, sums_of_drive
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import simulate_section
from lat_sim.errors import SimError
from numpy.typing import NDArray

from lat_tuner.backends.settle import check_settle
from lat_tuner.errors import BackendError

BACKENDS = ("inprocess", "reference", "dask", "ros")
# Backend class name -> its name above (the dask and ros classes are imported lazily).
_NAMES = {
    "InProcessBackend": "inprocess",
    "ReferenceBackend": "reference",
    "DaskBackend": "dask",
    "RosBackend": "ros",
}
SCHEDULER_BACKENDS = ("dask",)
WORKER_BACKENDS = ("dask", "ros")


class Backend(Protocol):
    """Maps (P, 6) CFP rows to (P,) costs summed over the training sections."""

    steps_per_candidate: int  # planning steps one candidate's evaluation takes

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def close(self) -> None: ...


class FigureBackend(Backend, Protocol):
    """A backend that also gives each candidate's driving-dynamics figures (``--limit``)."""

    def costs_and_figures(
        self, cfp_rows: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(P,) J summed over the sections and (P, 6) figures (ride_limits.LIMIT_NAMES
        order) pooled over them; a diverged candidate: J = +inf, figures NaN."""
        ...


def backend_name(backend: object) -> str:
    """The name (one of BACKENDS) of a backend object; its class name if unknown."""
    name = type(backend).__name__
    return _NAMES.get(name, name)


class InProcessBackend:
    """The fast evaluator over all training sections, data packed once."""

    def __init__(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        settle_s: float = 0.0,
    ) -> None:
        from lat_sim.closed_loop.fast_evaluator import FastEvaluator

        self.evaluator = FastEvaluator.from_sections(sections)
        self.evaluator.first_rows(settle_s)  # refuse a settle time that leaves no row
        self.dcfp = dcfp
        self.settle_s = settle_s
        self.steps_per_candidate = self.evaluator.total_steps

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        per_section = self.evaluator.evaluate_population(
            cfp_rows, self.dcfp, settle_s=self.settle_s
        )
        return np.asarray(per_section, dtype=np.float64).sum(axis=1)

    def costs_and_figures(
        self, cfp_rows: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        run = self.evaluator.evaluate_population_ride(cfp_rows, self.dcfp, settle_s=self.settle_s)
        return run.costs.sum(axis=1), figures_from_sums(run.ride, run.rows, self.evaluator.ts)

    def close(self) -> None:
        pass


class ReferenceBackend:
    """OSQP at every planning step; a candidate whose QP fails costs +inf."""

    def __init__(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        settle_s: float = 0.0,
    ) -> None:
        self.sections = list(sections)
        self.dcfp = dcfp
        self.settle_s = settle_s
        self.first_rows = check_settle(self.sections, settle_s)
        self.steps_per_candidate = sum(s.steps - 1 for s in self.sections)

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.costs_and_figures(cfp_rows, figures=False)[0]

    def costs_and_figures(
        self, cfp_rows: NDArray[np.float64], figures: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        costs = np.empty(len(cfp_rows))
        ride = np.full((len(cfp_rows), len(self.sections), len(RIDE_SUMS)), np.nan)
        for i, row in enumerate(cfp_rows):
            solver = OsqpSolver()  # one per candidate, as evaluate_reference makes it
            try:
                cfp = CostFunctionParameters(*map(float, row))
                total = 0.0
                for s, (section, first) in enumerate(
                    zip(self.sections, self.first_rows, strict=True)
                ):
                    result = simulate_section(section, cfp, solver)
                    total += section_cost(section.name, result, self.dcfp, first).cost
                    if figures:
                        drive = settled(section_dynamics(section, result), first)
                        ride[i, s] = sums_of_drive(drive, OFFSET_LIMIT_M)
                costs[i] = total
            except SimError:
                costs[i] = np.inf
                ride[i] = np.nan
        rows = np.array(
            [s.steps - 1 - f for s, f in zip(self.sections, self.first_rows, strict=True)]
        )
        ts = np.array([s.ts for s in self.sections])
        return costs, figures_from_sums(ride, rows, ts)

    def close(self) -> None:
        pass


def check_backend_options(name: str, scheduler: str | None, workers: int | None) -> None:
    """Refuse options that the named backend would not use, or out of range."""
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
    if scheduler is not None and name not in SCHEDULER_BACKENDS:
        raise BackendError(
            f"--scheduler is for the {' and '.join(SCHEDULER_BACKENDS)} backend, not {name}"
        )
    if workers is not None:
        if name not in WORKER_BACKENDS:
            raise BackendError(
                f"--workers is for the {' and '.join(WORKER_BACKENDS)} backends, not {name}"
            )
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise BackendError(f"--workers must be an integer >= 1, got {workers!r}")
        if scheduler is not None:
            raise BackendError(
                "--workers sizes a local Dask cluster; with --scheduler the cluster's own "
                "workers are used: give one of the two"
            )


def make_backend(
    name: str,
    sections: Sequence[PreparedSection],
    dcfp: DesiredCostFunctionParameters,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    settle_s: float = 0.0,
    figures: bool = False,
) -> Backend:
    """The named backend over ``sections`` for ``dcfp``.

    ``scheduler`` (dask): address of a running scheduler to join; ``workers``
    (dask: local worker processes, default one per core; ros: planner/sim
    pairs, default 1); ``settle_s``: seconds left out of J at the start of each
    section; ``figures``: the tuning has limits, the backend must give the
    driving-dynamics figures (:class:`FigureBackend`; the ros backend refuses).
    """
    check_backend_options(name, scheduler, workers)
    if not sections:
        raise BackendError("a backend needs at least one training section")
    if figures and name == "ros":
        raise BackendError(
            "the ros backend does not give the driving-dynamics figures --limit needs: tune "
            "with --backend inprocess, reference or dask (and --validate-ros for a node's J)"
        )
    check_settle(sections, settle_s)
    if name == "inprocess":
        return InProcessBackend(sections, dcfp, settle_s)
    if name == "reference":
        return ReferenceBackend(sections, dcfp, settle_s)
    if name == "dask":
        from lat_tuner.backends import dask_cluster

        return dask_cluster.DaskBackend(
            sections, dcfp, scheduler=scheduler, workers=workers, settle_s=settle_s
        )
    from lat_tuner.backends import ros_pairs

    return ros_pairs.RosBackend(sections, dcfp, workers=workers or 1, settle_s=settle_s)
