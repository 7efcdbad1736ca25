"""Benchmark of the fast evaluator against the reference one, in one process.

``python -m lat_sim.bench.evaluators [--json]`` prints the machine, the reference
evaluator's closed-loop steps per second (OSQP at every step), the fast
evaluator's (the vectorised block kernel) on one core and on all cores, the
scalar pair kernel's (its reference form, the fast evaluator before issue 12)
on the same data, the block kernel's with the ride sums of ``--limit`` compiled in
(``fast_evaluator_steps_per_s[_1core]_limits``, measured in the same run, alternating
with the plain kernel), and the speed-ups, for input bounds inactive
(``u_bound = inf``) and active (``u_bound = 2e-3``). A closed-loop step is one
planning step of one candidate (a population of P candidates on sections with
M rows makes P (M - 1) steps). Fast figures are medians of repeats, the kernels
alternating. The load average is printed too: other processes on the machine
lower the all-core figure. Data: :mod:`lat_sim.bench.bench_data` (frozen).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Sequence

import numba
import numpy as np
from lat_planner.weights import DesiredCostFunctionParameters

from lat_sim.bench.bench_data import BOUNDED_U, evaluator_sections
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.fast_evaluator import FastEvaluator

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)
LIMITS = "_limits"  # a kernel run with the ride sums of --limit


def numba_thread_count() -> int:
    """The size of numba's thread pool (``NUMBA_NUM_THREADS``, read when it is asked;
    numba.config sets its values from the environment at import, unseen by mypy)."""
    threads: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set at import
    return threads


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def population(size: int, seed: int = 0) -> np.ndarray:
    """Candidates around the DCFP, as a tuner's population spreads."""
    rng = np.random.default_rng(seed)
    cfps = np.array([*SET_A.as_tuple(), 1.0]) * 10.0 ** rng.uniform(-1.0, 1.0, (size, 6))
    cfps[:, 4] = 1.0
    cfps[:, :4] /= SET_A.w_curvature_accel
    cfps[:, 5] = rng.uniform(0.7, 1.0, size)
    return cfps


def median_rates(
    evaluator: FastEvaluator, cfps: np.ndarray, repeats: int, runs: Sequence[tuple[str, int]]
) -> dict[tuple[str, int], float]:
    """Median steps/s of each ``(kernel, threads)`` run, the runs alternating in each
    repeat so that a change of the machine's load hits them alike. A kernel named
    ``<kernel>_limits`` runs ``evaluate_population_ride`` (the ride sums compiled in)."""
    steps = cfps.shape[0] * evaluator.total_steps
    threads = numba_thread_count()
    seconds: dict[tuple[str, int], list[float]] = {run: [] for run in runs}
    try:
        for _ in range(repeats):
            for kernel, count in runs:
                numba.set_num_threads(count)
                start = time.perf_counter()
                if kernel.endswith(LIMITS):
                    evaluator.evaluate_population_ride(cfps, SET_A, kernel=kernel[: -len(LIMITS)])
                else:
                    evaluator.evaluate_population(cfps, SET_A, kernel=kernel)
                seconds[(kernel, count)].append(time.perf_counter() - start)
    finally:
        numba.set_num_threads(threads)
    return {run: steps / float(np.median(times)) for run, times in seconds.items()}


def machine_description() -> str:
    threads = numba_thread_count()
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, numba {numba.__version__} with "
        f"{threads} threads, Python {platform.python_version()}"
    )


def evaluator_figures(
    reference_seconds: float = 60.0,
    seconds: float = 300.0,
    population_size: int = 48,
    repeats: int = 7,
) -> list[tuple[str, float, str]]:
    """Reference, fast (1 core, all cores) and pair-kernel steps/s, bounds off and on,
    one process."""
    threads = numba_thread_count()
    rows: list[tuple[str, float, str]] = []
    cfps = population(population_size)
    for label, bound in (("", np.inf), ("_bounded", BOUNDED_U)):
        count = max(1, round(reference_seconds / 20.0))
        ref_sections = evaluator_sections(7, count, u_bound=bound)
        ref_steps = sum(s.steps - 1 for s in ref_sections)
        start = time.perf_counter()
        evaluate_reference(ref_sections, SET_A.as_planner_parameters(), SET_A)
        reference = ref_steps / (time.perf_counter() - start)

        count = max(1, round(seconds / 20.0))
        evaluator = FastEvaluator.from_sections(evaluator_sections(8, count, u_bound=bound))
        for kernel in ("block", "pair"):  # compile (or load the cache)
            evaluator.evaluate_population(cfps[:1], SET_A, kernel=kernel)
        evaluator.evaluate_population_ride(cfps[:1], SET_A)
        _, constrained, passes = evaluator.evaluate_population(cfps, SET_A, return_counts=True)
        steps = cfps.shape[0] * evaluator.total_steps
        runs = [
            ("block", 1),
            ("block" + LIMITS, 1),
            ("block", threads),
            ("block" + LIMITS, threads),
            ("pair", 1),
            ("pair", threads),
        ]
        rates = median_rates(evaluator, cfps, repeats, runs)
        one_core, all_cores = rates[("block", 1)], rates[("block", threads)]
        rows += [
            (f"reference_evaluator_steps_per_s{label}", reference, "steps/s"),
            (f"fast_evaluator_steps_per_s_1core{label}", one_core, "steps/s"),
            (f"fast_evaluator_steps_per_s{label}", all_cores, "steps/s"),
            (f"fast_speedup_1core{label}", one_core / reference, "x"),
            (f"fast_speedup{label}", all_cores / reference, "x"),
            (f"pair_kernel_steps_per_s_1core{label}", rates[("pair", 1)], "steps/s"),
            (f"pair_kernel_steps_per_s{label}", rates[("pair", threads)], "steps/s"),
            (f"block_over_pair_kernel{label}", all_cores / rates[("pair", threads)], "x"),
            (
                f"fast_evaluator_steps_per_s_1core_limits{label}",
                rates[("block_limits", 1)],
                "steps/s",
            ),
            (
                f"fast_evaluator_steps_per_s_limits{label}",
                rates[("block_limits", threads)],
                "steps/s",
            ),
            (f"limits_over_plain_1core{label}", rates[("block_limits", 1)] / one_core, "x"),
            (f"fast_constrained_step_fraction{label}", float(constrained.sum() / steps), ""),
            (f"fast_riccati_passes_per_step{label}", float(passes.sum() / steps), ""),
        ]
    return rows


def print_rows(rows: Sequence[tuple[str, object, str]], as_json: bool) -> None:
    for metric, value, unit in rows:
        if as_json:
            print(json.dumps({"metric": metric, "value": value, "unit": unit}), flush=True)
        elif isinstance(value, float):
            print(f"{metric:45s} {value:14.3f} {unit}", flush=True)
        else:
            print(f"{metric:45s} {value} {unit}", flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lat_sim.bench.evaluators", description=__doc__)
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument(
        "--reference-seconds", type=float, default=60.0, help="simulated seconds for the reference"
    )
    parser.add_argument(
        "--seconds", type=float, default=300.0, help="simulated seconds per candidate (fast)"
    )
    parser.add_argument("--population", type=int, default=48, help="candidates per evaluation")
    parser.add_argument("--repeats", type=int, default=7, help="fast runs; the median counts")
    args = parser.parse_args(argv)
    rows = evaluator_figures(args.reference_seconds, args.seconds, args.population, args.repeats)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print_rows(
        [("machine", machine_description(), ""), *rows, ("load_average", load, "")], args.json
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
