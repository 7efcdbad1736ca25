"""Fast evaluator of the tuning objective: the closed-loop cost J without a QP solver.

It computes exactly what :func:`lat_sim.closed_loop.evaluators.evaluate_reference` computes
(the closed loop of paper eq. 10 with the planner of eq. 3 at every step,
the cost J of eq. 11), to rounding, but replaces OSQP by structure:

* **The plan of every step** by :mod:`lat_planner.structured_qp` (the
  planner's QP, eq. 3, solved by Riccati recursion with an exact active set
  for input bounds; the same code the planner node can use), from the
  reference-switched state ``x_k^(k) = x_k + [Delta_d_k, 0, 0, 0]`` (eq. 8-9),
  warm-started with the previous step's active set shifted by one step.
* **Closed loop (eq. 10) and J (eq. 11)** are accumulated in the same
  sequential pass: ``x_{k+1} = A(v_sim[k]) x_k + B u*_k + D theta_true[k]``.

Candidates are the inner, vectorised dimension (:mod:`lat_sim.closed_loop.
block_kernel`, with :mod:`lat_sim.closed_loop.structured_qp_block`): the population is
cut into blocks of 16 (the last one padded), and each work item, one section
and one block, advances all 16 lanes through the section together, so the
section's data are read once per block and the Riccati recursion runs in
packed SIMD arithmetic. The work items, longest section first, are spread over
the cores with ``prange``; each writes only its own cells (no reduction across
threads), so the result does not depend on the schedule. The scalar kernel of
one (candidate, section) pair (:mod:`lat_sim.closed_loop.pair_kernel`) is kept
as the reference form (``kernel="pair"``); the two give the same J (bit for bit
on this compiler, tests hold 1e-12). Pairs whose active-set method does not
converge (never seen in tests; it would need a degenerate QP) are recomputed by
the reference evaluator, so the result stays exact.

``--settle S`` leaves the first rows of every section out of J (``k Ts < S``,
:func:`lat_sim.closed_loop.cost.settle_rows`; the loop runs them). With ``--limit``
the tuner calls :meth:`FastEvaluator.evaluate_population_ride`, which runs the same
kernels with the *ride sums* compiled in: per (candidate, section) the sums of
squares and the maxima of |a_lat| and |j_lat|, the maximum |d| and the rows outside
the offset band over the driving-dynamics rows J counts (pooled by
:func:`lat_sim.closed_loop.ride_limits.figures_from_sums` to the report's figures,
1e-6). The kernels take the sums array or None; numba prunes the branches on an
argument that is None at compile time, so the plain evaluation is its own
specialisation without them (its J bit for bit as before).

Accuracy: the plain (covariance-form) Riccati recursion in float64 agrees with
the reference's QR-based solution of the condensed QP over the tuner's whole
space (weights 1e-8..1e8 log-uniform, w_kappa_ddot = 1, beta in [0.5, 1]): the
worst relative difference in a section's J seen in 110 random candidates was
2e-11 without bounds and 5e-9 with active bounds (u_bound = 2e-3, 40-86 % of
the steps constrained), far inside the 1e-6 contract.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple, overload

import numba
import numpy as np
from lat_planner.weights import (
    CFP_WIDTH,
    W_KAPPA_DDOT,
    CostFunctionParameters,
    DesiredCostFunctionParameters,
    SpeedScheduledCFP,
)
from numpy.typing import ArrayLike, NDArray

from lat_sim.closed_loop.block_kernel import population_kernel_blocks
from lat_sim.closed_loop.cost import settle_rows
from lat_sim.closed_loop.driving_dynamics import OFFSET_LIMIT_M
from lat_sim.closed_loop.evaluation import Evaluation, SectionCost
from lat_sim.closed_loop.pair_kernel import (
    ACTIVE_SET_FAILED,
    NOT_FINITE,
    population_kernel_pairs,
)
from lat_sim.closed_loop.ride_limits import RIDE_SUMS
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.structured_qp_block import BLOCK
from lat_sim.errors import EvaluationError

_NO_BREAKPOINTS = np.empty(0)


class PopulationRide(NamedTuple):
    """J and the ride sums of a population (:meth:`FastEvaluator.evaluate_population_ride`)."""

    costs: NDArray[np.float64]  # (P, S) J per section, +inf where the loop diverged
    ride: NDArray[np.float64]  # (P, S, 6) ride sums (ride_limits.RIDE_SUMS)
    rows: NDArray[np.int64]  # (S,) driving-dynamics rows each section's sums count


@dataclass(frozen=True)
class FastEvaluator:
    """Sections packed once for the kernel; evaluate many candidates against them.

    Build it once per data set (``FastEvaluator.from_sections``) and call
    :meth:`evaluate_population` for each generation of the tuner: the
    concatenation of the per-section arrays is not redone. Only the packed
    arrays are kept (the caller may drop its sections: one copy of the data,
    not two); :meth:`first` gives the evaluator of a prefix of the sections
    without copying.
    """

    names: tuple[str, ...]
    steps: NDArray[np.int64]  # (S,) rows M per section
    offsets: NDArray[np.int64]  # (S+1,) start row of each section in the packed arrays
    t: NDArray[np.float64]  # (T,)
    x_init: NDArray[np.float64]  # (S, 4)
    ts: NDArray[np.float64]  # (S,)
    u_min: NDArray[np.float64]  # (S,)
    u_max: NDArray[np.float64]  # (S,)
    v_plan: NDArray[np.float64]  # (T, N)
    ref_plan: NDArray[np.float64]  # (T, N+1, 3)
    delta_d: NDArray[np.float64]  # (T,)
    v_sim: NDArray[np.float64]  # (T,)
    ref_true: NDArray[np.float64]  # (T, 3)
    by_length: NDArray[np.int64]  # (S,) sections, longest first (load balance)

    @classmethod
    def from_sections(cls, sections: Sequence[PreparedSection]) -> FastEvaluator:
        sections = tuple(sections)
        if not sections:
            raise ValueError("no sections to evaluate")
        horizons = {s.horizon_steps for s in sections}
        if len(horizons) != 1:
            raise ValueError(f"all sections must share one horizon N, have {sorted(horizons)}")
        steps = np.array([s.steps for s in sections], dtype=np.int64)

        def cat(name: str) -> NDArray[np.float64]:
            return np.ascontiguousarray(
                np.concatenate([np.asarray(getattr(s, name), dtype=np.float64) for s in sections])
            )

        return cls(
            names=tuple(s.name for s in sections),
            steps=steps,
            offsets=np.concatenate(([0], np.cumsum(steps))).astype(np.int64),
            t=cat("t"),
            x_init=np.array([s.x0 for s in sections], dtype=np.float64).reshape(-1, 4),
            ts=np.array([s.ts for s in sections], dtype=np.float64),
            u_min=np.array([s.u_min for s in sections], dtype=np.float64),
            u_max=np.array([s.u_max for s in sections], dtype=np.float64),
            v_plan=cat("v_plan"),
            ref_plan=cat("ref_plan"),
            delta_d=cat("delta_d"),
            v_sim=cat("v_sim"),
            ref_true=cat("ref_true"),
            by_length=np.argsort(-steps, kind="stable").astype(np.int64),
        )

    def first(self, count: int) -> FastEvaluator:
        """The evaluator of the first ``count`` sections: views of these packed arrays."""
        if not 1 <= count <= len(self.names):
            raise ValueError(f"count must be in 1..{len(self.names)}, got {count}")
        rows = int(self.offsets[count])
        steps = self.steps[:count]
        return FastEvaluator(
            names=self.names[:count],
            steps=steps,
            offsets=self.offsets[: count + 1],
            t=self.t[:rows],
            x_init=self.x_init[:count],
            ts=self.ts[:count],
            u_min=self.u_min[:count],
            u_max=self.u_max[:count],
            v_plan=self.v_plan[:rows],
            ref_plan=self.ref_plan[:rows],
            delta_d=self.delta_d[:rows],
            v_sim=self.v_sim[:rows],
            ref_true=self.ref_true[:rows],
            by_length=np.argsort(-steps, kind="stable").astype(np.int64),
        )

    def section(self, index: int) -> PreparedSection:
        """Section ``index`` rebuilt from the packed arrays (for the reference fallback)."""
        rows = slice(int(self.offsets[index]), int(self.offsets[index + 1]))
        return PreparedSection(
            name=self.names[index],
            t=self.t[rows],
            v_plan=self.v_plan[rows],
            ref_plan=self.ref_plan[rows],
            delta_d=self.delta_d[rows],
            v_sim=self.v_sim[rows],
            ref_true=self.ref_true[rows],
            x0=self.x_init[index],
            ts=float(self.ts[index]),
            u_min=float(self.u_min[index]),
            u_max=float(self.u_max[index]),
        )

    @property
    def total_steps(self) -> int:
        """Closed-loop steps (planning steps) per candidate: sum of M - 1."""
        return int(np.sum(self.steps - 1))

    @overload
    def evaluate_population(
        self,
        cfps: ArrayLike,
        dcfp: DesiredCostFunctionParameters | Sequence[float],
        *,
        return_counts: Literal[False] = False,
        kernel: str = "block",
        speed_breakpoints: Sequence[float] | None = None,
        settle_s: float = 0.0,
    ) -> NDArray[np.float64]: ...

    @overload
    def evaluate_population(
        self,
        cfps: ArrayLike,
        dcfp: DesiredCostFunctionParameters | Sequence[float],
        *,
        return_counts: Literal[True],
        kernel: str = "block",
        speed_breakpoints: Sequence[float] | None = None,
        settle_s: float = 0.0,
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]: ...

    def evaluate_population(
        self,
        cfps: ArrayLike,
        dcfp: DesiredCostFunctionParameters | Sequence[float],
        *,
        return_counts: bool = False,
        kernel: str = "block",
        speed_breakpoints: Sequence[float] | None = None,
        settle_s: float = 0.0,
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """Per-section J (eq. 11) of each candidate, shape (P, S).

        ``settle_s`` (``--settle``): J leaves out the first rows of every section
        (:func:`lat_sim.closed_loop.cost.settle_rows`); the loop still runs them.

        ``cfps`` is (P, 6): ``(w_d, w_theta, w_kappa, w_kappa_dot, w_kappa_ddot,
        beta)`` per row. A diverged closed loop gives ``+inf``. With
        ``return_counts`` also, per (P, S), the number of steps whose plan has an
        active bound and the number of Riccati passes (as the scalar kernel counts
        them). ``kernel``: ``"block"`` (vectorised across candidates, the default)
        or ``"pair"`` (the scalar reference form, one candidate at a time).

        With ``speed_breakpoints`` (K >= 2, m/s) the candidates are speed schedules
        (:class:`lat_planner.weights.SpeedScheduledCFP`), rows of 4 K + 2: ``w_d`` at
        each breakpoint, then ``w_theta``, ``w_kappa``, ``w_kappa_dot`` likewise, then
        ``w_kappa_ddot, beta``; they run in the pair kernel (the block kernel's lanes
        share constant weights per tau).
        """
        run = self._run(cfps, dcfp, kernel, speed_breakpoints, settle_s, None)
        if return_counts:
            return run.costs, run.counts[:, :, 0], run.counts[:, :, 1]
        return run.costs

    def evaluate_population_ride(
        self,
        cfps: ArrayLike,
        dcfp: DesiredCostFunctionParameters | Sequence[float],
        *,
        kernel: str = "block",
        speed_breakpoints: Sequence[float] | None = None,
        settle_s: float = 0.0,
        offset_limit_m: float = OFFSET_LIMIT_M,
    ) -> PopulationRide:
        """J (as :meth:`evaluate_population`) and, beside it, the ride sums of every
        (candidate, section) (:data:`lat_sim.closed_loop.ride_limits.RIDE_SUMS`, over the
        driving-dynamics rows J counts): the kernels' specialisation with the sums
        compiled in (without limits the tuner calls :meth:`evaluate_population`, which
        has none of their cost). ``offset_limit_m``: the band of the count outside it."""
        if not offset_limit_m > 0.0:
            raise ValueError(f"the offset limit must be > 0 m, got {offset_limit_m!r}")
        run = self._run(cfps, dcfp, kernel, speed_breakpoints, settle_s, offset_limit_m)
        ride = run.ride if run.ride is not None else np.full((*run.costs.shape, 6), np.nan)
        return PopulationRide(run.costs, ride, self.steps - 1 - run.first_rows)

    def first_rows(self, settle_s: float) -> NDArray[np.int64]:
        """Rows J leaves out per section with ``settle_s``; ValueError naming a section that
        would keep no driving-dynamics row."""
        rows = np.array([settle_rows(settle_s, float(ts)) for ts in self.ts], dtype=np.int64)
        for name, first, steps, ts in zip(self.names, rows, self.steps, self.ts, strict=True):
            if first > steps - 2:
                raise ValueError(
                    f"--settle {settle_s:g} s leaves no row of section {name!r} "
                    f"({steps} rows of {float(ts):g} s): give a shorter settle time"
                )
        return rows

    def _run(
        self,
        cfps: ArrayLike,
        dcfp: DesiredCostFunctionParameters | Sequence[float],
        kernel: str,
        speed_breakpoints: Sequence[float] | None,
        settle_s: float,
        offset_limit_m: float | None,
    ) -> _KernelRun:
        """The kernel's results made final: a pair whose active set failed recomputed by
        the reference evaluator, a diverged one +inf. ``offset_limit_m`` None: no ride sums."""
        first_rows = self.first_rows(settle_s)
        limit = OFFSET_LIMIT_M if offset_limit_m is None else offset_limit_m
        candidates: Sequence[NDArray[np.float64] | SpeedScheduledCFP]
        if speed_breakpoints is not None:
            schedules = _check_schedules(cfps, speed_breakpoints)
            candidates = schedules
            k = len(speed_breakpoints)
            rows = np.array([s.as_tuple()[k:] for s in schedules])  # 4 K + 2
            log_weights = np.ascontiguousarray(np.log(rows[:, : 4 * k]).reshape(-1, 4, k))
            # The pair kernel reads w_kappa_ddot and beta from their columns.
            constant = np.ones((len(schedules), CFP_WIDTH))
            constant[:, W_KAPPA_DDOT:] = rows[:, 4 * k :]
            breakpoints = np.ascontiguousarray(schedules[0].speed_breakpoints, dtype=np.float64)
            costs, status, counts, ride = self._run_pairs(
                constant, _dcfp_array(dcfp), first_rows, offset_limit_m is not None, limit,
                breakpoints, log_weights,
            )  # fmt: skip
        else:
            cfp_array = _check_cfps(cfps)
            candidates = list(cfp_array)
            dq = _dcfp_array(dcfp)
            wanted = offset_limit_m is not None
            if kernel == "block":
                costs, status, counts, ride = self._run_blocks(
                    cfp_array, dq, first_rows, wanted, limit
                )
            elif kernel == "pair":
                costs, status, counts, ride = self._run_pairs(
                    cfp_array, dq, first_rows, wanted, limit
                )
            else:
                raise ValueError(f"unknown kernel {kernel!r}; choose block or pair")
        for p, s in zip(*np.nonzero(status == ACTIVE_SET_FAILED), strict=True):
            costs[p, s], sums = _reference_cost(
                self.section(s), candidates[p], dcfp, int(first_rows[s]), limit
            )
            if ride is not None:
                ride[p, s] = sums
        costs[status == NOT_FINITE] = np.inf
        costs[~np.isfinite(costs)] = np.inf
        if ride is not None:
            ride[~np.isfinite(costs)] = np.nan
        return _KernelRun(costs, counts, ride, first_rows)

    def _run_blocks(
        self,
        cfp_array: NDArray[np.float64],
        dq: NDArray[np.float64],
        first_rows: NDArray[np.int64],
        ride_wanted: bool,
        offset_limit_m: float,
    ) -> tuple[
        NDArray[np.float64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64] | None
    ]:
        n_pop, n_sec = cfp_array.shape[0], len(self.names)
        n_blocks = -(-n_pop // BLOCK)
        # Padding lanes repeat the last candidate (valid numbers); their results are dropped.
        padded = np.empty((n_blocks * BLOCK, CFP_WIDTH))
        padded[:n_pop] = cfp_array
        padded[n_pop:] = cfp_array[-1]
        # Work items: longest section first, then its blocks.
        item_section = np.repeat(self.by_length, n_blocks)
        item_block = np.tile(np.arange(n_blocks, dtype=np.int64), n_sec)
        costs = np.empty((n_blocks * BLOCK, n_sec))
        status = np.zeros((n_blocks * BLOCK, n_sec), dtype=np.int64)
        counts = np.zeros((n_blocks * BLOCK, n_sec, 2), dtype=np.int64)
        # None compiles the kernel without the ride sums (its own specialisation).
        ride = np.zeros((n_blocks * BLOCK, n_sec, len(RIDE_SUMS))) if ride_wanted else None
        with numba.parallel_chunksize(1):
            population_kernel_blocks(
                padded, dq, item_section, item_block, self.offsets, self.x_init, self.ts,
                self.u_min, self.u_max, self.v_plan, self.ref_plan, self.delta_d, self.v_sim,
                self.ref_true, costs, status, counts, first_rows, ride, offset_limit_m,
            )  # fmt: skip
        return (
            costs[:n_pop],
            status[:n_pop],
            counts[:n_pop],
            None if ride is None else ride[:n_pop],
        )

    def _run_pairs(
        self,
        cfp_array: NDArray[np.float64],
        dq: NDArray[np.float64],
        first_rows: NDArray[np.int64],
        ride_wanted: bool,
        offset_limit_m: float,
        breakpoints: NDArray[np.float64] = _NO_BREAKPOINTS,
        log_weights: NDArray[np.float64] | None = None,
    ) -> tuple[
        NDArray[np.float64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64] | None
    ]:
        n_pop, n_sec = cfp_array.shape[0], len(self.names)
        if log_weights is None:
            log_weights = np.empty((n_pop, 4, 0))
        costs = np.empty((n_pop, n_sec))
        status = np.zeros((n_pop, n_sec), dtype=np.int64)
        counts = np.zeros((n_pop, n_sec, 2), dtype=np.int64)
        ride = np.zeros((n_pop, n_sec, len(RIDE_SUMS))) if ride_wanted else None
        # Pairs ordered longest section first, so the threads finish together.
        order = (np.arange(n_pop)[None, :] * n_sec + self.by_length[:, None]).ravel()
        with numba.parallel_chunksize(1):
            population_kernel_pairs(
                cfp_array, dq, order, self.offsets, self.x_init, self.ts, self.u_min,
                self.u_max, self.v_plan, self.ref_plan, self.delta_d, self.v_sim,
                self.ref_true, costs, status, counts, breakpoints, log_weights, first_rows,
                ride, offset_limit_m,
            )  # fmt: skip
        return costs, status, counts, ride

    def evaluate(
        self,
        cfp: CostFunctionParameters | SpeedScheduledCFP | Sequence[float],
        dcfp: DesiredCostFunctionParameters | Sequence[float],
        settle_s: float = 0.0,
    ) -> Evaluation:
        """J of one CFP, as :func:`lat_sim.closed_loop.evaluators.evaluate_reference` returns it."""
        start = time.perf_counter()
        if isinstance(cfp, SpeedScheduledCFP):
            k = cfp.breakpoint_count
            row = np.array([cfp.as_tuple()[k:]], dtype=np.float64)
            costs = self.evaluate_population(
                row, dcfp, speed_breakpoints=cfp.speed_breakpoints, settle_s=settle_s
            )[0]
        else:
            values = cfp.as_tuple() if isinstance(cfp, CostFunctionParameters) else tuple(cfp)
            costs = self.evaluate_population(
                np.array([values], dtype=np.float64), dcfp, settle_s=settle_s
            )[0]
        result = []
        for name, steps, cost in zip(self.names, self.steps, costs, strict=True):
            if not math.isfinite(cost):
                raise EvaluationError(
                    f"section {name!r}: cost J is not finite ({float(cost)!r}); "
                    "the closed loop diverged"
                )
            result.append(SectionCost(name, int(steps), float(cost)))
        total = float(sum(c.cost for c in result))
        return Evaluation(total, result, time.perf_counter() - start)


def _check_schedules(
    cfps: ArrayLike, speed_breakpoints: Sequence[float]
) -> list[SpeedScheduledCFP]:
    """Rows of 4 K + 2 values to validated schedules (ParameterError naming the field)."""
    breakpoints = tuple(float(b) for b in speed_breakpoints)
    k = len(breakpoints)
    array = np.asarray(cfps, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 4 * k + 2:
        raise ValueError(
            f"speed-scheduled cfps must have shape (P, {4 * k + 2}) for {k} breakpoints, has "
            f"{array.shape}"
        )
    return [
        SpeedScheduledCFP(
            breakpoints,
            tuple(row[:k]),
            tuple(row[k : 2 * k]),
            tuple(row[2 * k : 3 * k]),
            tuple(row[3 * k : 4 * k]),
            w_curvature_accel=float(row[4 * k]),
            decay=float(row[4 * k + 1]),
        )
        for row in array
    ]


def _check_cfps(cfps: ArrayLike) -> NDArray[np.float64]:
    array = np.ascontiguousarray(np.asarray(cfps, dtype=np.float64))
    if array.ndim != 2 or array.shape[1] != CFP_WIDTH:
        raise ValueError(f"cfps must have shape (P, {CFP_WIDTH}), has {array.shape}")
    for row in array:
        CostFunctionParameters.from_sequence(row.tolist())  # raises ParameterError
    return array


def _dcfp_array(dcfp: DesiredCostFunctionParameters | Sequence[float]) -> NDArray[np.float64]:
    if not isinstance(dcfp, DesiredCostFunctionParameters):
        dcfp = DesiredCostFunctionParameters.from_sequence(list(dcfp))
    return np.array(dcfp.as_tuple(), dtype=np.float64)


class _KernelRun(NamedTuple):
    costs: NDArray[np.float64]  # (P, S)
    counts: NDArray[np.int64]  # (P, S, 2)
    ride: NDArray[np.float64] | None  # (P, S, 6)
    first_rows: NDArray[np.int64]  # (S,)


def _reference_cost(
    section: PreparedSection,
    cfp_row: NDArray[np.float64] | SpeedScheduledCFP,
    dcfp: DesiredCostFunctionParameters | Sequence[float],
    first_row: int,
    offset_limit_m: float,
) -> tuple[float, NDArray[np.float64]]:
    """Fallback for a pair whose active-set method did not converge: J and the ride sums."""
    from lat_planner.qp_solver import OsqpSolver

    from lat_sim.closed_loop.cost import closed_loop_cost
    from lat_sim.closed_loop.driving_dynamics import section_dynamics, settled
    from lat_sim.closed_loop.ride_limits import sums_of_drive
    from lat_sim.closed_loop.simulation import simulate_section

    if not isinstance(dcfp, DesiredCostFunctionParameters):
        dcfp = DesiredCostFunctionParameters.from_sequence(list(dcfp))
    cfp = (
        cfp_row
        if isinstance(cfp_row, SpeedScheduledCFP)
        else CostFunctionParameters.from_sequence(cfp_row.tolist())
    )
    try:
        result = simulate_section(section, cfp, OsqpSolver())
    except EvaluationError:
        return math.inf, np.full(len(RIDE_SUMS), np.nan)
    drive = settled(section_dynamics(section, result), first_row)
    return (
        closed_loop_cost(result.states, result.desired, result.inputs, dcfp, first_row),
        sums_of_drive(drive, offset_limit_m),
    )


def _as_evaluator(sections: Sequence[PreparedSection] | FastEvaluator) -> FastEvaluator:
    if isinstance(sections, FastEvaluator):
        return sections
    return FastEvaluator.from_sections(sections)


def evaluate_population(
    sections: Sequence[PreparedSection] | FastEvaluator,
    cfps: ArrayLike,
    dcfp: DesiredCostFunctionParameters | Sequence[float],
) -> NDArray[np.float64]:
    """Per-section closed-loop costs J (P, S) of a population of CFPs (P, 6).

    Pass a :class:`FastEvaluator` instead of the sections to reuse its packed data.
    """
    return _as_evaluator(sections).evaluate_population(cfps, dcfp)


def evaluate_fast(
    sections: Sequence[PreparedSection] | FastEvaluator,
    cfp: CostFunctionParameters | SpeedScheduledCFP | Sequence[float],
    dcfp: DesiredCostFunctionParameters | Sequence[float],
    settle_s: float = 0.0,
) -> Evaluation:
    """J of ``cfp`` summed over ``sections``; same result as ``evaluate_reference``."""
    return _as_evaluator(sections).evaluate(cfp, dcfp, settle_s)
