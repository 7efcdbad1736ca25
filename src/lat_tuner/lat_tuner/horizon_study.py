"""Horizon and sample-time study: the paper's tuning repeated per (N, Ts).

The paper matched its horizon N and sample time Ts to the real system and left open
how variations would do. Here the same raw bags are prepared once per Ts (with the
largest N asked for), and each cell (N, Ts) tunes the CFP on the train windows and
judges it on the test windows. Cells compare because they see the same data:

* **Same times.** A section's usable rows depend on N Ts (its last rows need a whole
  horizon of drive ahead) and its grid on Ts. Every cell is cut to the *common
  windows*: per bag, the intersection over every Ts of the times its sections cover
  (all grids start at the bag's first odometry stamp, so a coarser grid's rows are
  rows of every finer one). A cell with a shorter horizon reads the first N + 1
  points of the same horizon (:meth:`~lat_sim.closed_loop.section.PreparedSection.with_horizon`).
* **Same split.** The windows are split once (by whole windows, matching state
  distributions, :func:`lat_sim.data.split.split_sections` on the finest grid), and
  every cell uses that split.
* **Cost per second.** J (eq. 11) sums a stage cost per row: at half the Ts the same
  drive has twice the rows. The study reports ``J Ts / T``: the stage cost integrated
  over time (sum of l_k Ts), per second of data T; at one Ts it is J over the rows.

Beside the cost each cell gives the tuned planner's driving dynamics on test
(:mod:`lat_sim.closed_loop.driving_dynamics`) and its tuning time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.driving_dynamics import DrivingDynamics, driving_dynamics, section_dynamics
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import simulate_section
from lat_sim.data.bag_reader import read_raw_bag
from lat_sim.data.prepare import PrepareOptions, prepare_drive, section_names
from lat_sim.data.split import PAPER_TEST_FRACTION, split_sections
from lat_sim.errors import SimError
from lat_sim.output_files import atomic_write

from lat_tuner.backends.base import make_backend
from lat_tuner.data import raw_bags
from lat_tuner.errors import TunerError
from lat_tuner.search import SearchSettings
from lat_tuner.tune import tune

# Rows of two grids are the same time if they differ by less than this (s).
_SAME_TIME_S = 1e-6


class Window(NamedTuple):
    """A stretch of one bag's drive that every grid covers: [start_s, stop_s]."""

    name: str
    bag: str
    start_s: float
    stop_s: float


class CellOutcome(NamedTuple):
    """One (N, Ts) cell of the study."""

    horizon_steps: int
    sample_time_s: float
    tuned_cfp: CostFunctionParameters
    train_cost_per_s: float
    test_cost_per_s_dcfp_planner: float
    test_cost_per_s_tuned_planner: float
    test_dynamics_tuned_planner: DrivingDynamics
    generations: int
    evaluations: int
    tuning_s: float

    def as_json(self) -> dict[str, object]:
        out = self._asdict()
        out["tuned_cfp"] = list(self.tuned_cfp.as_tuple())
        out["test_dynamics_tuned_planner"] = self.test_dynamics_tuned_planner.as_json()
        return out


class StudyData(NamedTuple):
    """The cut sections of every Ts, and the split of the windows."""

    windows: list[Window]
    train: list[str]  # window names
    test: list[str]
    sections: dict[float, dict[str, PreparedSection]]  # Ts -> window name -> section


def _duration_s(sections: Sequence[PreparedSection]) -> float:
    return float(sum((s.steps - 1) * s.ts for s in sections))


def cost_per_second(cost: float, sections: Sequence[PreparedSection]) -> float:
    """``J Ts / T``: J (eq. 11) as the stage cost integrated over time, per second."""
    ts = sections[0].ts
    return cost * ts / _duration_s(sections)


def _intersect(
    a: list[tuple[float, float]], b: list[tuple[float, float]]
) -> list[tuple[float, float]]:
    out = []
    for a0, a1 in a:
        for b0, b1 in b:
            lo, hi = max(a0, b0), min(a1, b1)
            if hi - lo > _SAME_TIME_S:
                out.append((lo, hi))
    return sorted(out)


def check_sample_times(sample_times: Sequence[float]) -> None:
    """TunerError unless each sample time divides the largest (the grids share its rows)."""
    coarsest = max(sample_times)
    for ts in sample_times:
        ratio = coarsest / ts
        if abs(ratio - round(ratio)) > 1e-9:
            raise TunerError(
                f"sample time {ts:g} s does not divide {coarsest:g} s: the grids would share "
                "no rows (give sample times that each divide the largest, e.g. 0.05,0.1,0.2)"
            )


def common_windows(
    grids: dict[float, dict[str, list[PreparedSection]]], min_duration_s: float
) -> list[Window]:
    """Per bag, the times every grid's sections cover, as windows of at least
    ``min_duration_s`` (grids: Ts -> bag -> its sections), their ends on the coarsest
    grid (whose rows are rows of every finer grid: each Ts divides the largest)."""
    check_sample_times(list(grids))
    coarsest = max(grids)
    grid_list = list(grids.values())
    bags = sorted(set.intersection(*(set(grid) for grid in grid_list)))
    windows: list[Window] = []
    for bag in bags:
        covered: list[tuple[float, float]] | None = None
        for grid in grid_list:
            spans = [(float(s.t[0]), float(s.t[-1])) for s in grid[bag]]
            covered = spans if covered is None else _intersect(covered, spans)
        origin = float(grids[coarsest][bag][0].t[0])  # a row of the coarsest grid
        for start, stop in covered or []:
            first = math.ceil((start - origin) / coarsest - 1e-6)
            last = math.floor((stop - origin) / coarsest + 1e-6)
            start, stop = origin + first * coarsest, origin + last * coarsest
            if stop - start >= min_duration_s - _SAME_TIME_S:
                windows.append(Window(f"{bag}_w{len(windows):03d}", bag, start, stop))
    return windows


def cut_to_window(sections: Sequence[PreparedSection], window: Window) -> PreparedSection:
    """The rows of the one section (of a bag at one Ts) that lie in ``window``."""
    for section in sections:
        inside = np.flatnonzero(
            (section.t >= window.start_s - _SAME_TIME_S)
            & (section.t <= window.stop_s + _SAME_TIME_S)
        )
        if inside.size:
            cut = section.rows(int(inside[0]), int(inside[-1]) + 1)
            return cut.renamed(window.name)
    raise TunerError(f"no section of {window.bag} covers window {window.name}")


def prepare_study_data(
    bags: Sequence[str | Path],
    sample_times: Sequence[float],
    max_horizon: int,
    options: PrepareOptions,
    seed: int,
    test_fraction: float = PAPER_TEST_FRACTION,
    progress: Callable[[str], None] | None = None,
) -> StudyData:
    """Prepare every bag once per Ts (horizon ``max_horizon``), cut to the common windows,
    and split the windows (on the finest grid) into train and test."""
    check_sample_times(sample_times)
    paths = raw_bags(bags)
    stems = section_names(paths)
    drives = {}
    for path, stem in zip(paths, stems, strict=True):
        drives[stem] = read_raw_bag(path)
    grids: dict[float, dict[str, list[PreparedSection]]] = {}
    for ts in sample_times:
        started = time.perf_counter()
        cell_options = replace(options, sample_time_s=ts, horizon_steps=max_horizon)
        grid: dict[str, list[PreparedSection]] = {}
        for stem, drive in drives.items():
            try:
                grid[stem] = prepare_drive(drive, stem, cell_options).sections
            except SimError as err:
                if progress is not None:
                    progress(f"Ts={ts:g} s: {stem} left out: {err}")
        grids[ts] = grid
        if progress is not None:
            took = time.perf_counter() - started
            progress(f"prepared at Ts={ts:g} s, N={max_horizon} in {took:.1f} s")
    windows = common_windows(grids, options.min_section_s)
    if len(windows) < 2:
        raise TunerError(
            f"the bags give {len(windows)} window(s) that every Ts covers; the study needs 2 "
            "(more or longer bags)"
        )
    sections = {
        ts: {w.name: cut_to_window(grids[ts][w.bag], w) for w in windows} for ts in sample_times
    }
    finest = min(sample_times)
    split = split_sections(list(sections[finest].values()), test_fraction, seed)
    return StudyData(windows, [s.name for s in split.train], [s.name for s in split.test], sections)


def run_cell(
    data: StudyData,
    horizon_steps: int,
    sample_time_s: float,
    dcfp: DesiredCostFunctionParameters,
    settings: SearchSettings,
) -> CellOutcome:
    """Tune on the cell's train windows, judge on its test windows."""
    by_name = data.sections[sample_time_s]
    train = [by_name[name].with_horizon(horizon_steps) for name in data.train]
    test = [by_name[name].with_horizon(horizon_steps) for name in data.test]
    backend = make_backend("inprocess", train, dcfp)
    try:
        result = tune(train, dcfp, settings, backend)
    finally:
        backend.close()
    initial, tuned = result.initial_cfp, result.tuned_cfp
    test_initial = evaluate(test, initial, dcfp, "fast").total_cost
    test_tuned = evaluate(test, tuned, dcfp, "fast").total_cost
    dynamics = driving_dynamics([section_dynamics(s, simulate_section(s, tuned)) for s in test])
    return CellOutcome(
        horizon_steps,
        sample_time_s,
        tuned,
        cost_per_second(result.outcome.cost, train),
        cost_per_second(test_initial, test),
        cost_per_second(test_tuned, test),
        dynamics,
        result.outcome.generations,
        result.outcome.evaluations,
        result.wall_time_s,
    )


def table_markdown(cells: Sequence[CellOutcome]) -> str:
    """One row per cell: cost per second (DCFP and tuned planner), dynamics, time."""
    head = (
        "| N | Ts (s) | horizon (s) | test J·Ts/T DCFP planner | test J·Ts/T tuned | change "
        "| a_lat err RMS (m/s²) | j_lat RMS (m/s³) | peak abs(d) (m) | tuning (s) |\n"
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    rows = []
    for c in cells:
        d = c.test_dynamics_tuned_planner
        change = (c.test_cost_per_s_tuned_planner / c.test_cost_per_s_dcfp_planner - 1) * 100
        rows.append(
            f"| {c.horizon_steps} | {c.sample_time_s:g} | {c.horizon_steps * c.sample_time_s:g} "
            f"| {c.test_cost_per_s_dcfp_planner:.4g} | {c.test_cost_per_s_tuned_planner:.4g} "
            f"| {change:+.1f} % | {d.lateral_acceleration_mps2.error_rms:.3g} "
            f"| {d.lateral_jerk_mps3.rms:.3g} | {d.peak_abs_lateral_offset_m:.3f} "
            f"| {c.tuning_s:.1f} |"
        )
    return "\n".join([head, *rows])


def heat_map(cells: Sequence[CellOutcome], path: Path) -> Path:
    """The tuned test cost per second over (N, Ts), one annotated cell each (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    horizons = sorted({c.horizon_steps for c in cells})
    times = sorted({c.sample_time_s for c in cells})
    grid = np.full((len(horizons), len(times)), math.nan)
    for c in cells:
        grid[horizons.index(c.horizon_steps), times.index(c.sample_time_s)] = (
            c.test_cost_per_s_tuned_planner
        )
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(times), 1.2 + 0.8 * len(horizons)))
    image = ax.imshow(grid, cmap="viridis_r", aspect="auto")
    ax.set_xticks(range(len(times)), [f"{t:g}" for t in times])
    ax.set_yticks(range(len(horizons)), [str(n) for n in horizons])
    ax.set_xlabel("sample time Ts (s)")
    ax.set_ylabel("horizon N (steps)")
    ax.set_title("tuned planner, test J·Ts/T (lower is better)")
    low, high = np.nanmin(grid), np.nanmax(grid)
    for i, n in enumerate(horizons):
        for j, t in enumerate(times):
            if math.isfinite(grid[i, j]):
                # Dark text on the light (low-cost) end of the reversed viridis map.
                light = high == low or (grid[i, j] - low) / (high - low) < 0.5
                ax.text(j, i, f"{grid[i, j]:.3g}\n{n * t:g} s", ha="center", va="center",
                        color="black" if light else "white", fontsize=8)  # fmt: skip
    fig.colorbar(image, ax=ax)
    fig.tight_layout()
    try:  # whole or not at all: a failed savefig leaves the previous plot
        atomic_write(path, lambda stream: fig.savefig(stream, format="png", dpi=110))
    finally:
        plt.close(fig)
    return path
