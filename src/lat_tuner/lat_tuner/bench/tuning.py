"""Benchmarks of the whole tool, each baseline measured in the same process.

``lat_tuner bench --json`` prints one JSON object per line,
``{"metric": ..., "value": ..., "unit": ...}``:

- the evaluators (reference with OSQP at every step; fast on one core and on
  all cores; bounds inactive and active),
- ``tune_paper_size_wall_s``: a paper-size tuning (795 s of training data,
  popsize 15 x 5 parameters, default DE settings),
- evaluation time of one population (75 candidates) at 1x, 4x and 16x the
  paper-size training data (medians of alternating repeats) and the ratios
  (linear growth means 4 and 16), and at 64x, streamed: the data made and
  evaluated in pieces of 4x, never held whole,
- the Dask backend with 1 and 2 local workers (speed-up),
- the lock-step ROS replay through a planner process with each QP solver
  (``ros_replay_steps_per_s``: OSQP, the planner's default; ``..._riccati``),
  and the ros backend with 1 and 2 planner/sim pairs (replays per second; lat_planner
  through its shipped spec and the generic lock-step replay), and the same replay through
  a planner node that is not ours (``..._foreign``: the pure-pursuit example),
- peak resident memory of this process and of its children (and of this
  process right after the tuning, before the larger data sets).
Synthetic sections stand in for data (seeded, 40-100 km/h, noisy lanes; frozen
settings: :mod:`lat_sim.bench.bench_data`).
"""

from __future__ import annotations

import argparse
import resource
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lat_sim.bench.bench_data import PAPER_TRAIN_S, paper_size_pieces, paper_size_sections
from lat_sim.bench.evaluators import evaluator_figures, machine_description, print_rows
from lat_sim.closed_loop.fast_evaluator import FastEvaluator

from lat_tuner.backends.base import Backend, InProcessBackend, make_backend
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.search import DESettings
from lat_tuner.search.problem import BOUNDS, cfp_rows
from lat_tuner.tune import tune

ROS_BACKEND_BAG = Path("bags/synthetic_highway")
POPULATION = 75  # popsize 15 x 5 parameters
SCALING_REPEATS = 5
STREAM_MULTIPLE, STREAM_PIECE = 64, 4


def _population(seed: int = 0) -> np.ndarray:
    """A spread population in the middle half of the search box."""
    rng = np.random.default_rng(seed)
    lows, highs = np.array(BOUNDS).T
    middle = lows + (highs - lows) * (0.25 + 0.5 * rng.random((POPULATION, len(BOUNDS))))
    return cfp_rows(middle)


def _time_population(backend: Backend, rows: np.ndarray, repeats: int = 2) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        backend.costs(rows)
        best = min(best, time.perf_counter() - start)
    return best


def tune_figures(dcfp_set: str = "A") -> list[tuple[str, float, str]]:
    sections = paper_size_sections(1)
    dcfp = paper_dcfp(dcfp_set)
    backend = make_backend("inprocess", sections, dcfp)
    try:
        result = tune(sections, dcfp, DESettings(seed=1), backend)
    finally:
        backend.close()
    return [
        ("tune_paper_size_wall_s", result.wall_time_s, "s"),
        ("tune_paper_size_generations", float(result.outcome.generations), ""),
        ("tune_paper_size_evaluations", float(result.outcome.evaluations), "candidates"),
        ("tune_paper_size_steps_per_s", result.outcome.evaluations
         * result.steps_per_candidate / result.wall_time_s, "steps/s"),
        # The process's peak so far: imports, the evaluator figures and this tuning.
        ("peak_memory_after_tune_mib", _own_peak_mib(), "MiB"),
    ]  # fmt: skip


def scaling_figures() -> list[tuple[str, float, str]]:
    """One population at 1x, 4x, 16x (prefixes of one 16x data set, so all three are
    held; medians of alternating repeats) and at 64x streamed in pieces of 4x."""
    rows = _population()
    dcfp = paper_dcfp("A")
    largest = paper_size_sections(16)
    whole = FastEvaluator.from_sections(largest)
    durations = np.cumsum([(s.steps - 1) * s.ts for s in largest])
    del largest  # the evaluator keeps the packed data only; 1x and 4x are views of it
    evaluators = {
        multiple: whole.first(int(np.searchsorted(durations, multiple * PAPER_TRAIN_S)) + 1)
        for multiple in (1, 4)
    }
    evaluators[16] = whole
    for evaluator in evaluators.values():
        evaluator.evaluate_population(rows[:1], dcfp)  # compile / load the numba cache
    seconds: dict[int, list[float]] = {multiple: [] for multiple in evaluators}
    for _ in range(SCALING_REPEATS):
        for multiple, evaluator in evaluators.items():
            start = time.perf_counter()
            evaluator.evaluate_population(rows, dcfp)
            seconds[multiple].append(time.perf_counter() - start)
    del whole, evaluators
    out = []
    base = float(np.median(seconds[1]))
    for multiple, times in seconds.items():
        median = float(np.median(times))
        out += [
            (f"population_eval_s_{multiple}x", median, "s"),
            (f"population_eval_ratio_{multiple}x", median / base, "x of 1x"),
        ]
    # The stream's ratio is taken against 1x runs interleaved with its pieces (the
    # load of a shared machine drifts over the stream's tens of seconds).
    base_backend = InProcessBackend(paper_size_sections(1), dcfp)
    streamed, steps, started, base_times = 0.0, 0, time.perf_counter(), []
    for piece in paper_size_pieces(STREAM_MULTIPLE, STREAM_PIECE):
        backend = InProcessBackend(piece, dcfp)
        steps += backend.steps_per_candidate
        start = time.perf_counter()
        backend.costs(rows)
        streamed += time.perf_counter() - start
        del backend, piece
        start = time.perf_counter()
        base_backend.costs(rows)
        base_times.append(time.perf_counter() - start)
    made = time.perf_counter() - started - streamed - sum(base_times)
    stream_base = float(np.median(base_times))
    out += [
        (f"population_eval_s_{STREAM_MULTIPLE}x_streamed", streamed, "s"),
        (f"population_eval_ratio_{STREAM_MULTIPLE}x_streamed", streamed / stream_base,
         "x of 1x (interleaved)"),
        (f"population_data_s_{STREAM_MULTIPLE}x_streamed", made, "s"),
        (f"population_steps_per_s_{STREAM_MULTIPLE}x_streamed", POPULATION * steps / streamed,
         "steps/s"),
        ("population_steps_per_s_1x", POPULATION * base_backend.steps_per_candidate / base,
         "steps/s"),
    ]  # fmt: skip
    return out


def dask_figures() -> list[tuple[str, float, str]]:
    from lat_tuner.backends.dask_cluster import DaskBackend

    rows = _population()
    sections = paper_size_sections(4)
    dcfp = paper_dcfp("A")
    times = {}
    for workers in (1, 2):
        backend = DaskBackend(sections, dcfp, workers=workers)
        try:
            backend.costs(rows[:2])  # warm: compile on the workers
            times[workers] = _time_population(backend, rows, repeats=3)
        finally:
            backend.close()
    steps = POPULATION * sum(s.steps - 1 for s in sections)
    return [
        ("dask_population_eval_s_1worker", times[1], "s"),
        ("dask_population_eval_s_2workers", times[2], "s"),
        ("dask_speedup_2workers", times[1] / times[2], "x"),
        ("dask_steps_per_s_2workers", steps / times[2], "steps/s"),
        ("dask_seconds_per_step_per_worker", times[1] / steps, "s"),
    ]


def ros_figures() -> list[tuple[str, float, str]]:
    """The lock-step replay of the comma bag with each QP solver: the contract's name
    ``ros_replay_steps_per_s`` keeps its meaning (OSQP, the planner's default solver and
    the paper's), ``ros_replay_steps_per_s_riccati`` is the Riccati solver's."""
    try:
        from lat_sim.bench import ros_replay  # the ROS nodes' benchmark
    except ImportError:
        return []
    return [
        *ros_replay.replay_figures(qp_solver="osqp"),
        *ros_replay.replay_figures(qp_solver="riccati", suffix="_riccati"),
    ]


def ros_backend_figures() -> list[tuple[str, float, str]]:
    """Replays per second through the ros backend with 1 and 2 planner/sim pairs, of
    the first 70 steps of each of the synthetic_highway sample bag's two sections (a ROS
    replay publishes the sections' geometry, which random_sections do not have)."""
    try:
        from lat_sim.data.inputs import load_drive_sections

        from lat_tuner.backends.ros_pairs import RosBackend
    except ImportError:
        return []
    sections = [s.first_rows(71) for s in load_drive_sections([ROS_BACKEND_BAG])]
    rows = _population()[:8]
    out = []
    for workers in (1, 2):
        backend = RosBackend(sections, paper_dcfp("A"), workers=workers)
        try:
            backend.costs(rows[:workers])  # warm up every pair
            start = time.perf_counter()
            backend.costs(rows)
            seconds = time.perf_counter() - start
        finally:
            backend.close()
        label = f"{workers}pair" + ("s" if workers > 1 else "")
        out += [
            (f"ros_backend_replays_per_s_{label}", len(rows) / seconds, "replays/s"),
            (
                f"ros_backend_steps_per_s_{label}",
                len(rows) * backend.steps_per_candidate / seconds,
                "steps/s",
            ),
        ]
    return out


def foreign_planner_figures() -> list[tuple[str, float, str]]:
    """Steps per second through a planner node that is not ours (the pure-pursuit example
    through its spec, the generic lock-step replay) with 1 and 2 workers, on the sections
    of :func:`ros_backend_figures` (information: the node is plain Python rclpy)."""
    try:
        from lat_sim.data.inputs import load_drive_sections
        from lat_sim.planners.converters import is_known_output_type
        from lat_sim.planners.spec import resolve_spec
        from lat_sim.ros.planner_session import PlannerSession

        from lat_tuner.planner_tuning import CandidateRunner
    except ImportError:
        return []
    sections = [s.first_rows(71) for s in load_drive_sections([ROS_BACKEND_BAG])]
    spec = resolve_spec("pure_pursuit_example", is_known_output_type)
    candidates = [{"lookahead_time": 0.5 + 0.4 * i} for i in range(8)]
    steps = sum(s.steps - 1 for s in sections)
    out = []
    for workers in (1, 2):
        sessions = []
        try:
            for i in range(workers):
                sessions.append(PlannerSession(spec, i))
            runner = CandidateRunner(sessions, sections, paper_dcfp("A"))
            runner.batch(candidates[:workers])  # warm up every node
            start = time.perf_counter()
            for i in range(0, len(candidates), workers):
                runner.batch(candidates[i : i + workers])
            seconds = time.perf_counter() - start
            runner.close()
        finally:
            for session in sessions:
                session.close()
        label = f"{workers}pair" + ("s" if workers > 1 else "")
        rate = len(candidates) * steps / seconds
        out.append((f"ros_backend_steps_per_s_{label}_foreign", rate, "steps/s"))
    return out


def _own_peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def memory_figures() -> list[tuple[str, float, str]]:
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return [
        ("peak_memory_mib", _own_peak_mib(), "MiB"),
        ("peak_memory_children_mib", children, "MiB"),
    ]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lat_tuner bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument(
        "--quick", action="store_true", help="evaluators only (no tuning, scaling, Dask or ROS)"
    )
    args = parser.parse_args(argv)
    print_rows([("machine", machine_description(), "")], args.json)
    print_rows(evaluator_figures(), args.json)
    if not args.quick:
        print_rows(tune_figures(), args.json)
        print_rows(scaling_figures(), args.json)
        print_rows(dask_figures(), args.json)
        print_rows(ros_figures(), args.json)
        print_rows(ros_backend_figures(), args.json)
        print_rows(foreign_planner_figures(), args.json)
    print_rows(memory_figures(), args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
