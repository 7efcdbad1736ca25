"""A trade-off curve (issue 23): one DCFP set tuned under each of several values of one
limit, J against the limit (``experiment --limit-sweep NAME=V1,V2,...``).

Every point is a whole constrained tuning (:func:`lat_tuner.experiment.run_experiment`
with one :class:`~lat_sim.closed_loop.ride_limits.RideLimit`), plus one without the
limit as the reference; each point gives the tuned planner's J on train and test (the
rows ``--settle`` leaves, as the search counts them), its figure on the training data
and whether it holds the limit there. An engineer reads off what each step of comfort
costs in tracking.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.ride_limits import LIMIT_UNITS, RideLimit, parse_limit
from lat_sim.output_files import atomic_write, atomic_write_text, file_set

from lat_tuner.backends.base import InProcessBackend
from lat_tuner.data import TuningData
from lat_tuner.experiment import run_experiment
from lat_tuner.search import SearchSettings
from lat_tuner.search.problem import scaled_like
from lat_tuner.tune import figures_of

PLOT = "limit_sweep.png"


class SweepPoint(NamedTuple):
    """One tuning of the sweep; ``value`` None: the one without the limit."""

    value: float | None
    train_cost: float
    test_cost: float | None
    train_figure: float
    held: bool | None


def parse_sweep(text: str) -> tuple[str, tuple[float, ...]]:
    """``NAME=V1,V2,...`` to the figure's name and its limits (each as ``--limit`` checks
    it); ValueError in one line naming the valid names."""
    name, sep, values = text.partition("=")
    if not sep or not values.strip():
        parse_limit(text)  # raises the --limit message: NAME=VALUE with the valid names
    limits = [parse_limit(f"{name}={part}") for part in values.split(",")]
    numbers = tuple(limit.value for limit in limits)
    if len(set(numbers)) != len(numbers):
        raise ValueError(f"limit sweep {text!r}: a value is given twice")
    return limits[0].name, tuple(sorted(numbers))


def sweep_limit(
    data: TuningData,
    set_name: str,
    dcfp: DesiredCostFunctionParameters,
    name: str,
    values: Sequence[float],
    settings: SearchSettings,
    *,
    backend: str = "inprocess",
    scheduler: str | None = None,
    workers: int | None = None,
    settle_s: float = 0.0,
) -> list[SweepPoint]:
    """The set tuned without the limit, then under ``name <= value`` for each value."""
    figure_backend = InProcessBackend(data.train, dcfp, settle_s)
    points = []
    for value in (None, *values):
        limits = () if value is None else (RideLimit(name, float(value)),)
        (outcome,) = run_experiment(
            data,
            [(set_name, dcfp)],
            settings,
            backend=backend,
            scheduler=scheduler,
            workers=workers,
            settle_s=settle_s,
            limits=limits,
        )
        tuned = scaled_like(outcome.result.tuned_cfp, dcfp)
        figure = figures_of(figure_backend, outcome.result.tuned_cfp)[name]
        points.append(
            SweepPoint(
                None if value is None else float(value),
                evaluate(data.train, tuned, dcfp, "fast", settle_s).total_cost,
                outcome.test_tuned_planner if data.test else None,
                figure,
                None if value is None else bool(figure <= value),
            )
        )
    return points


def sweep_markdown(name: str, points: Sequence[SweepPoint]) -> str:
    unit = LIMIT_UNITS[name]
    rows = [
        f"| limit {name} ({unit}) | J train | J test | {name}, train | held |",
        "|---|---|---|---|---|",
    ]
    for point in points:
        limit = "none" if point.value is None else f"{point.value:g}"
        test = "-" if point.test_cost is None else f"{point.test_cost:.6g}"
        held = "-" if point.held is None else ("yes" if point.held else "no")
        rows.append(
            f"| {limit} | {point.train_cost:.6g} | {test} | {point.train_figure:.4g} | {held} |"
        )
    return "\n".join(rows)


def plot_sweep(path: Path, name: str, points: Sequence[SweepPoint]) -> None:
    """J (train and test, log scale) against the limit; the tuning without it as dashed
    lines; a limit the tuned planner does not hold on train marked x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    limited = [p for p in points if p.value is not None]
    free = next(p for p in points if p.value is None)
    fig, axis = plt.subplots(figsize=(7, 4))
    x = [float(p.value) for p in limited if p.value is not None]
    axis.plot(x, [p.train_cost for p in limited], "o-", color="#1f78b4", label="train J")
    axis.axhline(free.train_cost, color="#1f78b4", linestyle="--", label="train J, no limit")
    if free.test_cost is not None:
        test = [math.nan if p.test_cost is None else p.test_cost for p in limited]
        axis.plot(x, test, "s-", color="#33a02c", label="test J")
        axis.axhline(free.test_cost, color="#33a02c", linestyle="--", label="test J, no limit")
    for point in limited:
        if not point.held and point.value is not None:
            axis.plot(point.value, point.train_cost, "x", color="#e31a1c", markersize=10)
    axis.set_xlabel(f"limit {name} / ({LIMIT_UNITS[name]})  (x: not held on train)")
    axis.set_ylabel("J of the tuned planner")
    axis.set_yscale("log")  # a limit no candidate holds can cost orders of magnitude
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize="small")
    fig.tight_layout()
    try:  # whole or not at all: a failed savefig leaves the previous plot
        atomic_write(path, lambda stream: fig.savefig(stream, format="png", dpi=100))
    finally:
        plt.close(fig)


def write_sweep(out: Path, set_name: str, name: str, points: Sequence[SweepPoint]) -> str:
    """limit_sweep.md, limit_sweep.json and the plot in ``out``, put in place together
    (a failure leaves the sweep before whole); returns the table."""
    table = sweep_markdown(name, points)
    record = {
        "set": set_name,
        "limit": name,
        "unit": LIMIT_UNITS[name],
        "points": [p._asdict() for p in points],
        "plot": PLOT,
    }
    with file_set(out, "limit_sweep") as files:
        atomic_write_text(
            files.path("limit_sweep.md"),
            f"# Limit sweep: set {set_name} under {name}\n\n{table}\n\n![{PLOT}]({PLOT})\n",
        )
        atomic_write_text(files.path("limit_sweep.json"), json.dumps(record, indent=2) + "\n")
        plot_sweep(files.path(PLOT), name, points)
        files.commit()
    return table
