"""The report's part for a tuning with limits (``tune --limit``, issue 23).

``report.json`` gains ``"limits"``: one entry per limit, ``{"name", "value", "train",
"test", "held_train", "held_test", "dcfp_planner_train", "dcfp_planner_test"}``: the
figure (:mod:`lat_sim.closed_loop.ride_limits`) of the tuned planner on the pooled rows
of each split (the rows J counts; ``test`` and ``held_test`` null without a test set),
whether it holds (figure <= value), and the DCFP planner's figure beside. The figures
are the report's driving-dynamics figures (``driving_dynamics.<split>.tuned_planner``)
of the same closed loops. ``"limits_held"`` says whether the tuned planner holds every
limit on the training data; when it does not (no feasible candidate was found) the
``warnings`` list gets an entry of kind ``infeasible`` naming the figures.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from lat_sim.closed_loop.driving_dynamics import SectionDynamics, driving_dynamics
from lat_sim.closed_loop.ride_limits import LIMIT_UNITS, RideLimit, figures_of_dynamics

from lat_tuner.tune import TuneResult

PLANNERS = ("dcfp_planner", "tuned_planner")


def limit_entries(
    limits: Sequence[RideLimit], drives: dict[str, dict[str, list[SectionDynamics]]]
) -> list[dict[str, Any]]:
    """report.json's ``limits`` from the report's per-split, per-planner drives."""
    figures = {
        split: {planner: figures_of_dynamics(driving_dynamics(by_planner[planner]))
                for planner in PLANNERS}
        for split, by_planner in drives.items()
    }  # fmt: skip

    def figure(split: str, planner: str, name: str) -> float | None:
        return figures[split][planner][name] if split in figures else None

    entries = []
    for limit in limits:
        train = figure("train", "tuned_planner", limit.name)
        test = figure("test", "tuned_planner", limit.name)
        entries.append(
            {
                "name": limit.name,
                "value": limit.value,
                "unit": LIMIT_UNITS[limit.name],
                "train": train,
                "test": test,
                "held_train": None if train is None else bool(train <= limit.value),
                "held_test": None if test is None else bool(test <= limit.value),
                "dcfp_planner_train": figure("train", "dcfp_planner", limit.name),
                "dcfp_planner_test": figure("test", "dcfp_planner", limit.name),
            }
        )
    return entries


def infeasible_message(limits: Sequence[RideLimit], figures: dict[str, float]) -> str:
    """One line: no candidate held the limits; the closest one's figures against them."""
    parts = ", ".join(
        f"{limit.name} {figures[limit.name]:.4g} > {limit.value:g} {LIMIT_UNITS[limit.name]}"
        if figures[limit.name] > limit.value
        else f"{limit.name} {figures[limit.name]:.4g} <= {limit.value:g}"
        for limit in limits
    )
    return (
        "no candidate meets the limits on the training data; the closest (smallest total "
        f"relative violation) has {parts}"
    )


def add_limits(
    report: dict[str, Any],
    result: TuneResult,
    drives: dict[str, dict[str, list[SectionDynamics]]],
) -> None:
    """Put the ``limits`` block, ``limits_held`` and (infeasible) the warning in ``report``."""
    entries = limit_entries(result.limits, drives)
    report["limits"] = entries
    held = all(entry["held_train"] for entry in entries)
    report["limits_held"] = held
    if not held:
        figures = {entry["name"]: entry["train"] for entry in entries}
        warnings = report.setdefault("warnings", [])
        warnings.append(
            {"kind": "infeasible", "message": infeasible_message(result.limits, figures)}
        )


def limits_markdown(report: dict[str, Any], table: Callable[[list[list[str]]], str]) -> list[str]:
    """The limits section of report.md: a table (drawn by ``table``, the report's own) of
    limit, figures and whether they hold."""

    def cell(value: float | None, held: bool | None = None) -> str:
        if value is None:
            return "-"
        return f"{value:.4g}" + ("" if held is None else (" (held)" if held else " (broken)"))

    rows = [["limit", "value", "tuned, train", "tuned, test", "DCFP, train", "DCFP, test"]]
    for entry in report["limits"]:
        rows.append(
            [
                f"{entry['name']} ({entry['unit']})",
                f"{entry['value']:g}",
                cell(entry["train"], entry["held_train"]),
                cell(entry["test"], entry["held_test"]),
                cell(entry["dcfp_planner_train"]),
                cell(entry["dcfp_planner_test"]),
            ]
        )
    verdict = (
        "The tuned planner holds every limit on the training data."
        if report.get("limits_held")
        else "**No candidate found holds every limit on the training data** (the closest is "
        "reported; see warnings)."
    )
    return [
        "## Limits",
        "",
        "Upper limits on the driving-dynamics figures of the simulated drive (pooled rows of "
        "each split, the rows J counts), searched under Deb's feasibility rules.",
        "",
        table(rows),
        "",
        verdict,
        "",
    ]


def draw_limit_lines(axes: Sequence[Any], limits: Sequence[RideLimit]) -> None:
    """The limits on a_lat (axes[0]) and j_lat (axes[1]) as lines at +-value (peak: solid,
    RMS: dashed, as a scale for the RMS)."""
    by_axis = {
        "lateral_acceleration_peak": (0, "-"),
        "lateral_acceleration_rms": (0, "--"),
        "lateral_jerk_peak": (1, "-"),
        "lateral_jerk_rms": (1, "--"),
    }
    for limit in limits:
        if limit.name not in by_axis:
            continue
        index, style = by_axis[limit.name]
        for sign in (1.0, -1.0):
            axes[index].axhline(
                sign * limit.value,
                color="#6a3d9a",
                linestyle=style,
                linewidth=1.0,
                label=f"limit {limit.name}" if sign > 0 else None,
            )
        axes[index].legend(loc="upper right", fontsize="small")
