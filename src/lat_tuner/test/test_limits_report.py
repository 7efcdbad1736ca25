"""report.json's ``limits`` and the acceptance of issue 23 on the sample bags: with a
limit 10 % below the unconstrained tuning's train figure, the unconstrained CFP breaks
it, the constrained one meets it; the entry is the report's driving-dynamics figure and
the kernels' figure of the same closed loops (1e-6)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from lat_planner.weights import CostFunctionParameters
from lat_sim.closed_loop.ride_limits import RideLimit
from lat_tuner.backends.base import InProcessBackend
from lat_tuner.cli import tune as tune_cli
from lat_tuner.data import load_tuning_data
from lat_tuner.limits_report import infeasible_message
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.tune import figures_of

BAGS = Path(__file__).resolve().parents[3] / "bags"
QUICK = ["--dcfp", "A", "--seed", "1", "--maxiter", "6", "--popsize", "3", "--quiet"]
# Where each limit's figure sits in the report's driving-dynamics block.
PATHS = {
    "lateral_jerk_rms": ("lateral_jerk_mps3", "rms"),
    "offset_peak": ("peak_abs_lateral_offset_m",),
}


def _figure(block: dict, name: str) -> float:
    for key in PATHS[name]:
        block = block[key]
    return float(block)  # type: ignore[arg-type]  # a test double passed where the real type is declared


def _tune(out: Path, *options: str) -> dict:
    code = tune_cli.main(["--data", str(BAGS), "--out", str(out), *QUICK, *options])
    assert code == 0
    return json.loads((out / "report.json").read_text())


@pytest.mark.slow
def test_a_limit_below_the_unconstrained_figure_is_met(tmp_path: Path) -> None:
    free = _tune(tmp_path / "free", "--no-plots")
    train = load_tuning_data([BAGS], None, 1).train
    backend = InProcessBackend(train, paper_dcfp("A"))
    for name in PATHS:
        unconstrained = _figure(free["driving_dynamics"]["train"]["tuned_planner"], name)
        limit = 0.9 * unconstrained
        report = _tune(tmp_path / name, "--limit", f"{name}={limit!r}")
        (entry,) = report["limits"]
        dynamics = report["driving_dynamics"]["train"]
        assert entry["name"] == name and entry["value"] == limit
        assert unconstrained > limit  # the unconstrained CFP breaks it ...
        assert entry["train"] <= limit and entry["held_train"] is True  # ... this one not
        assert report["limits_held"] is True
        assert "infeasible" not in [w["kind"] for w in report["warnings"]]
        assert entry["train"] == pytest.approx(_figure(dynamics["tuned_planner"], name), rel=1e-6)
        assert entry["dcfp_planner_train"] == _figure(dynamics["dcfp_planner"], name)
        test_figure = _figure(report["driving_dynamics"]["test"]["tuned_planner"], name)
        assert entry["test"] == test_figure and entry["held_test"] == (test_figure <= limit)
        # The search's own figure (the kernels' ride sums) of the tuned CFP is the same.
        tuned = CostFunctionParameters(**report["tuned_cfp_normalized"])
        assert figures_of(backend, tuned)[name] == pytest.approx(entry["train"], rel=1e-6)
        text = (tmp_path / name / "report.md").read_text()
        assert "## Limits" in text and f"| {name} (" in text
        assert (tmp_path / name / "driving_dynamics.png").is_file()


def test_the_infeasible_message_names_each_figure_against_its_limit() -> None:
    limits = (RideLimit("lateral_jerk_rms", 0.2), RideLimit("offset_peak", 1.0))
    message = infeasible_message(limits, {"lateral_jerk_rms": 0.25, "offset_peak": 0.5})
    assert message.endswith("has lateral_jerk_rms 0.25 > 0.2 m/s^3, offset_peak 0.5 <= 1")
    assert "\n" not in message


def test_the_dynamics_plot_draws_each_acceleration_and_jerk_limit_at_plus_minus() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from lat_tuner.limits_report import draw_limit_lines

    fig, axes = plt.subplots(2, 1)
    limits = (
        RideLimit("lateral_acceleration_peak", 2.0),
        RideLimit("lateral_jerk_rms", 0.5),
        RideLimit("offset_peak", 1.0),  # not on these axes
    )
    draw_limit_lines(axes, limits)
    levels = [sorted(line.get_ydata()[0] for line in axis.get_lines()) for axis in axes]
    plt.close(fig)
    assert levels == [[-2.0, 2.0], [-0.5, 0.5]]
