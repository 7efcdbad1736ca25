"""What a tuning leaves behind: tuned.yaml, report.json, report.md and plots.

Beside J, the report gives the driving dynamics of the simulated closed-loop
drives against the desired (true-centre) drive, of the DCFP planner and the tuned
planner on train and test (:mod:`lat_sim.closed_loop.driving_dynamics`, from the
reference closed loop :func:`~lat_sim.closed_loop.simulation.simulate_section`),
and plots them over time for the longest test section (train if there is none).

How far to trust the result: ``test_change`` (the relative test change with a
paired-bootstrap 95 % interval over test sections, :mod:`lat_tuner.change_interval`),
each section's share of J (``costs.<split>.sections``) and ``warnings``
(:mod:`lat_tuner.report_warnings`; the closed loops' stage costs feed cost_concentrated).

The files are one set (:func:`lat_sim.output_files.file_set`, named :data:`REPORT_SET`):
each stage that writes them (the summary, the full report with its plots, the speed
schedule, the validation through a planner node) puts all its files in place together,
so a failure at any moment leaves the folder with the set before or the new one, never a
new tuned.yaml beside an old report.json.
"""

from __future__ import annotations

import json
import math
import platform
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, cast

import numpy as np
from lat_planner.planner_parameters import PlannerParameters, parameters_yaml
from lat_planner.solvers import make_step_planner
from lat_planner.vehicle_model import STATE_NAMES
from lat_planner.weights import (
    CostFunctionParameters,
    DesiredCostFunctionParameters,
    SpeedScheduledCFP,
)
from lat_sim.closed_loop.cost import settle_rows, stage_costs
from lat_sim.closed_loop.driving_dynamics import (
    OFFSET_LIMIT_M,
    PERCENTILE,
    SectionDynamics,
    driving_dynamics,
    section_dynamics,
    settled,
)
from lat_sim.closed_loop.evaluation import Evaluation
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.ride_limits import RideLimit
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult, simulate_section
from lat_sim.data.extrapolation import extrapolation_summary
from lat_sim.data.split import duration_s
from lat_sim.output_files import FileSet, atomic_write, atomic_write_text, file_set

from lat_tuner.change_interval import paired_change_interval, relative_change
from lat_tuner.data import TuningData, fingerprint
from lat_tuner.limits_report import add_limits, draw_limit_lines, limits_markdown
from lat_tuner.report_warnings import (
    SectionBeyondView,
    SectionStageCosts,
    SplitFacts,
    WarningFacts,
    report_warnings,
)
from lat_tuner.search.optimizers import optimizer_of
from lat_tuner.search.problem import scaled_like
from lat_tuner.tune import TuneResult

PLANNER_NODE = "/**/lat_planner"  # any namespace: also the tuner's worker pairs
PLANNERS = ("dcfp_planner", "tuned_planner")
DYNAMICS_PLOT = "driving_dynamics.png"
REPORT_SET = "report"  # the file set of tune's outputs (.report.* in --out are its own)
# report.json's own statement of the definitions (README, "Driving dynamics").
DYNAMICS_DEFINITIONS = {
    "rows": "k = 0..M-2 of every section (the M-1 closed-loop steps, Ts each), pooled; "
    "with --settle S from k = ceil(S / Ts) on (the rows J counts)",
    "speed_mps": "v_k = v_sim[k]",
    "longitudinal_acceleration_mps2": "a_k = (v_sim[k+1] - v_sim[k]) / Ts",
    "lateral_acceleration_mps2": "v_k^2 kappa_k; desired: v_k^2 ref_true[k, 1]",
    "lateral_jerk_mps3": (
        "2 v_k a_k kappa_k + v_k^2 kappa_dot_k; desired: with ref_true[k, 1], ref_true[k, 2]"
    ),
    "simulated_state": "x_k = [d, theta, kappa, kappa_dot] of the reference closed loop (OSQP)",
    "error": "simulated minus desired",
    "rms": "sqrt(mean(x^2))",
    "p95_abs": f"numpy percentile(|x|, {PERCENTILE:g}), linear interpolation",
    "peak_abs": "max |x| of the simulated signal",
    "peak_abs_lateral_offset_m": "max |d_k|",
    "time_outside_offset_s": "Ts * #{k : |d_k| > offset_limit_m}",
    "offset_limit_m": OFFSET_LIMIT_M,
    "sign": "left positive (kappa > 0 curves left, d > 0 left of the true centre)",
}


def write_params_file(
    path: Path, cfp: CostFunctionParameters | SpeedScheduledCFP, sections: Sequence[PreparedSection]
) -> None:
    """A ROS 2 parameter file for the lat_planner node with the tuned CFP."""
    first = sections[0]
    parameters = PlannerParameters.from_cfp(
        cfp,
        u_min=first.u_min,
        u_max=first.u_max,
        horizon_steps=first.horizon_steps,
        sample_time=first.ts,
    )
    atomic_write_text(
        path,
        "# Tuned by lat_tuner tune; weights scaled like the DCFP.\n"
        + parameters_yaml(parameters, PLANNER_NODE),
    )


def state_deviations(results: Sequence[ClosedLoopResult]) -> dict[str, dict[str, float]]:
    """Mean and max absolute deviation of each state from its desired value (paper 5.2)."""
    error = np.abs(np.vstack([r.states - r.desired for r in results]))
    return {
        name: {"mean_abs": float(error[:, i].mean()), "max_abs": float(error[:, i].max())}
        for i, name in enumerate(STATE_NAMES)
    }


def section_shares(before: Evaluation, after: Evaluation) -> list[dict[str, object]]:
    """Each section's J and its share of the split's J, for the DCFP planner (``before``)
    and the tuned planner (``after``), and the section's own relative change:
    report.json's ``costs.<split>.sections``."""
    return [
        {
            "name": a.name,
            "steps": a.steps,
            "dcfp_planner": a.cost,
            "tuned_planner": b.cost,
            "dcfp_planner_share": a.cost / before.total_cost if before.total_cost else math.nan,
            "tuned_planner_share": b.cost / after.total_cost if after.total_cost else math.nan,
            "relative_change": relative_change(a.cost, b.cost),
        }
        for a, b in zip(before.sections, after.sections, strict=True)
    ]


def relative_test_change(
    evaluations: tuple[Evaluation, Evaluation] | None, seed: int
) -> dict[str, object]:
    """report.json's ``test_change``: the relative test change with its paired-bootstrap
    95 % interval over whole test sections (:mod:`lat_tuner.change_interval`), seeded with
    the tuning's seed; ``relative`` and ``ci95`` null without a test set."""
    before = [c.cost for c in evaluations[0].sections] if evaluations else []
    after = [c.cost for c in evaluations[1].sections] if evaluations else []
    return paired_change_interval(before, after, seed).as_json()


def warning_facts(
    data: TuningData,
    section_stage_costs: dict[str, dict[str, list[SectionStageCosts]]] | None = None,
    extrapolation: Sequence[SectionBeyondView] | None = None,
) -> WarningFacts:
    """The facts of :func:`lat_tuner.report_warnings.report_warnings` that a report has:
    the split, the closed loops' stage costs where they were run, and each section's
    share of horizon points beyond the lane estimate's view where it is known (by
    default from the sections' ``horizon_outside_m``, :mod:`lat_sim.data.extrapolation`;
    sections without it are left out)."""
    if extrapolation is None:
        known = extrapolation_summary([*data.train, *data.test]).sections
        extrapolation = [
            SectionBeyondView(s.name, s.beyond_view_share, s.horizon_points) for s in known
        ] or None
    train_s = sum(duration_s(s) for s in data.train)
    test_s = sum(duration_s(s) for s in data.test)
    share = test_s / (train_s + test_s) if train_s + test_s > 0 else 0.0
    return WarningFacts(
        split=SplitFacts(len(data.test), share, data.test_fraction),
        stage_costs=section_stage_costs,
        extrapolation=extrapolation,
    )


def closed_loop_stage_costs(
    sections: Sequence[PreparedSection],
    results: Sequence[ClosedLoopResult],
    dcfp: DesiredCostFunctionParameters,
) -> list[SectionStageCosts]:
    """Each section's stage costs (eq. 11 per row) from the report's closed loops."""
    return [
        SectionStageCosts(s.name, s.t - s.t[0], stage_costs(r.states, r.desired, r.inputs, dcfp))
        for s, r in zip(sections, results, strict=True)
    ]


def summarize(result: TuneResult, data: TuningData, evaluator: str = "fast") -> dict[str, Any]:
    """report.json's content (costs of the DCFP planner and the tuned planner)."""
    dcfp = result.dcfp
    baseline = dcfp.as_planner_parameters(decay=1.0)
    tuned = scaled_like(result.tuned_cfp, dcfp)
    costs: dict[str, dict[str, object] | None] = {"test": None}  # None: no test set
    evaluations: dict[str, tuple[Evaluation, Evaluation]] = {}
    for label, sections in (("train", data.train), ("test", data.test)):
        if not sections:
            continue
        evaluations[label] = (
            evaluate(sections, baseline, dcfp, evaluator, result.settle_s),
            evaluate(sections, tuned, dcfp, evaluator, result.settle_s),
        )
        before, after = (e.total_cost for e in evaluations[label])
        costs[label] = {
            "dcfp_planner": before,
            "tuned_planner": after,
            "relative_change": relative_change(before, after),
            "sections": section_shares(*evaluations[label]),
        }
    outcome = result.outcome
    return {
        "dcfp": asdict(dcfp),
        "tuned_cfp": asdict(tuned),
        "tuned_cfp_normalized": asdict(result.tuned_cfp),
        "initial_cfp": asdict(result.initial_cfp),
        "costs": costs,
        "test_change": relative_test_change(evaluations.get("test"), result.settings.seed),
        # {"kind", "message"} each: the data's own (a salvaged bag, lat_tuner.data), then
        # the report's checks (lat_tuner.report_warnings).
        "warnings": [
            *(dict(w) for w in data.warnings),
            *(w.as_json() for w in report_warnings(warning_facts(data))),
        ],
        "optimizer": {
            "name": result.settings.optimizer,
            "method": optimizer_of(result.settings).settings_type.method,
            "settings": asdict(result.settings),
            "generations": outcome.generations,
            "evaluations": outcome.evaluations,
            "converged": outcome.converged,
            "message": outcome.message,
            "best_train_cost": outcome.cost,
        },
        "history": [g._asdict() for g in outcome.history],
        "runtime_s": result.wall_time_s,
        "settle_s": result.settle_s,
        "seed": result.settings.seed,
        "backend": result.backend,
        "cost_evaluator": evaluator,
        "data": {
            "source": data.source,
            "split": data.split,
            "train_fingerprint": result.data_fingerprint,
            "test_fingerprint": fingerprint(data.test),
            "train_sections": [s.name for s in data.train],
            "test_sections": [s.name for s in data.test],
            "train_duration_s": sum((s.steps - 1) * s.ts for s in data.train),
            "test_duration_s": sum((s.steps - 1) * s.ts for s in data.test),
            "steps_per_candidate": result.steps_per_candidate,
        },
        "machine": {"python": platform.python_version(), "processor": platform.processor()},
    }


def closed_loops(
    sections: Sequence[PreparedSection], cfp: CostFunctionParameters
) -> list[ClosedLoopResult]:
    """The report's closed loops (trajectories, driving dynamics, plots), planned by the
    structured solver: OSQP's plans to 1e-9 (test_simulation), 40x faster, which was
    most of a paper-size ``tune`` command's time outside the search."""
    riccati = make_step_planner("riccati")
    return [simulate_section(s, cfp, planner=riccati) for s in sections]


def section_drives(
    sections: Sequence[PreparedSection],
    runs: dict[str, list[ClosedLoopResult]],
    settle_s: float = 0.0,
) -> dict[str, list[SectionDynamics]]:
    """Each planner's per-row driving dynamics, one per section (``runs``: planner ->
    its closed loops of ``sections``, in order), from the rows J counts (``--settle``)."""
    return {
        planner: [
            settled(section_dynamics(s, r), settle_rows(settle_s, s.ts))
            for s, r in zip(sections, results, strict=True)
        ]
        for planner, results in runs.items()
    }


def dynamics_summary(drives: dict[str, list[SectionDynamics]]) -> dict[str, object]:
    """report.json's driving dynamics of one split: each planner's figures over all its
    sections pooled, and per section (``drives`` from :func:`section_drives`)."""
    first = drives[PLANNERS[0]]
    return {
        **{planner: driving_dynamics(drives[planner]).as_json() for planner in PLANNERS},
        "sections": [
            {
                "name": drive.name,
                "rows": drive.rows,
                **{
                    planner: driving_dynamics([drives[planner][i]]).as_json()
                    for planner in PLANNERS
                },
            }
            for i, drive in enumerate(first)
        ],
    }


def _table(rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(out)


_SIGNALS = (
    ("lateral_acceleration_mps2", "a_lat", "m/s^2"),
    ("lateral_jerk_mps3", "j_lat", "m/s^3"),
)


def dynamics_markdown(dynamics: dict[str, Any]) -> list[str]:
    """report.md's driving-dynamics section: per split, desired vs both planners."""
    limit = dynamics["definitions"]["offset_limit_m"]
    text = [
        "## Driving dynamics",
        "",
        "Simulated closed-loop drive against the desired drive (the true lane centre at "
        "the same speeds), over the rows k = 0..M-2 of every section pooled: "
        "a_lat = v^2 kappa, j_lat = 2 v a kappa + v^2 kappa_dot with "
        "a = (v_sim[k+1] - v_sim[k]) / Ts; error = simulated minus desired; p95 = 95th "
        'percentile of the absolute value (README, "Driving dynamics").',
        "",
    ]
    for split in ("train", "test"):
        figures = dynamics[split]
        if figures is None:
            text += [f"- {split}: no test set (--test-fraction 0)", ""]
            continue
        a, b = figures["dcfp_planner"], figures["tuned_planner"]
        rows = [
            [f"{split} ({a['rows']} rows, {a['duration_s']:.1f} s)", "desired", *_PLANNER_NAMES]
        ]
        for key, symbol, unit in _SIGNALS:
            for stat, label in (("rms", "RMS"), ("p95_abs", "p95 abs")):
                rows.append(
                    [
                        f"{symbol} {label}, {unit}",
                        f"{a[key]['desired_' + stat]:.4g}",
                        f"{a[key][stat]:.4g}",
                        f"{b[key][stat]:.4g}",
                    ]
                )
            for stat, label in (("error_rms", "error RMS"), ("error_p95_abs", "error p95 abs")):
                rows.append(
                    [f"{symbol} {label}, {unit}", "", f"{a[key][stat]:.4g}", f"{b[key][stat]:.4g}"]
                )
        rows.append(
            [
                "peak abs lateral offset, m",
                "0",
                f"{a['peak_abs_lateral_offset_m']:.4g}",
                f"{b['peak_abs_lateral_offset_m']:.4g}",
            ]
        )
        rows.append(
            [
                f"time outside +-{limit:g} m, s",
                "0",
                f"{a['time_outside_offset_s']:.4g}",
                f"{b['time_outside_offset_s']:.4g}",
            ]
        )
        text += [_table(rows), ""]
    plot = dynamics.get("plot")
    if plot:
        note = "" if plot["split"] == "test" else " (no test set: the longest train section)"
        text += [
            f"Over time: `{plot['file']}`, section {plot['section']} of {plot['split']}{note}.",
            "",
        ]
    return text


_PLANNER_NAMES = ("DCFP planner", "tuned planner")


def change_interval_text(block: Mapping[str, Any] | None) -> str | None:
    """One line on the relative test change and its interval (report.md, the printed
    table); None without a test set."""
    if not block or block.get("relative") is None:
        return None
    relative = float(block["relative"])
    count = block["sections"]
    ci95 = block["ci95"]
    if ci95 is None:
        return (
            f"test change {100 * relative:+.2f} %, no interval: {count} test section "
            "(a paired bootstrap over sections needs at least 2)"
        )
    low, high = ci95
    return (
        f"test change {100 * relative:+.2f} % (95 % interval {100 * low:+.2f} to "
        f"{100 * high:+.2f} %: paired bootstrap over {count} test sections, "
        f"{block['method'].rsplit(', ', 1)[-1]}, {block['resamples']} resamples)"
    )


def change_interval_markdown(block: Mapping[str, Any] | None) -> list[str]:
    line = change_interval_text(block)
    return [] if line is None else [f"- {line[0].upper()}{line[1:]}.", ""]


def warnings_markdown(warnings: Sequence[Mapping[str, str]]) -> list[str]:
    """report.md's warnings (report.json ``warnings``), first: they qualify the rest."""
    if not warnings:
        return []
    return ["## Warnings", "", *[f"- {w['kind']}: {w['message']}" for w in warnings], ""]


def shares_markdown(costs: Mapping[str, Any]) -> list[str]:
    """report.md's "Where J comes from": each section's share of its split's J, for the
    DCFP and the tuned planner (report.json ``costs.<split>.sections``)."""
    text = ["## Where J comes from", ""]
    for split in ("train", "test"):
        block = costs.get(split)
        if not block or "sections" not in block:
            continue
        rows = [
            [
                f"{split} section",
                "rows",
                "J share, DCFP planner",
                "J share, tuned planner",
                "change of its J",
            ]
        ]
        for row in block["sections"]:
            rows.append(
                [
                    str(row["name"]),
                    str(row["steps"]),
                    f"{100 * row['dcfp_planner_share']:.1f} %",
                    f"{100 * row['tuned_planner_share']:.1f} %",
                    f"{100 * row['relative_change']:+.2f} %",
                ]
            )
        text += [_table(rows), ""]
    return text if len(text) > 2 else []


def write_markdown(path: Path, report: dict[str, Any]) -> None:
    dcfp, tuned = report["dcfp"], report["tuned_cfp"]
    names = list(tuned)
    weights = [
        ["", *names],
        ["DCFP", *[f"{dcfp.get(n, 1.0):.4g}" if n in dcfp else "1 (fixed)" for n in names]],
        ["tuned CFP", *[f"{tuned[n]:.4g}" for n in names]],
    ]
    costs = report["costs"]
    cost_rows = [["data", "J, DCFP planner", "J, tuned planner", "relative change"]]
    for label in ("train", "test"):
        c = costs[label]
        if c is None:
            cost_rows.append([label, "no test set", "(--test-fraction 0)", ""])
            continue
        cost_rows.append(
            [
                label,
                f"{c['dcfp_planner']:.2f}",
                f"{c['tuned_planner']:.2f}",
                f"{100 * c['relative_change']:+.2f} %",
            ]
        )
    text = [
        "# Tuning report",
        "",
        *warnings_markdown(cast(list[dict[str, str]], report.get("warnings", []))),
        "## Weights",
        "",
        _table(weights),
        "",
        "## Closed-loop cost J",
        "",
        _table(cost_rows),
        "",
        *change_interval_markdown(cast(dict[str, Any] | None, report.get("test_change"))),
        *shares_markdown(cast(dict[str, Any], costs)),
    ]
    deviations = report.get("deviations")
    if deviations:
        rows = [["state", "mean abs, DCFP", "mean abs, tuned", "max abs, DCFP", "max abs, tuned"]]
        for state in STATE_NAMES:
            a, b = deviations["dcfp_planner"][state], deviations["tuned_planner"][state]
            rows.append(
                [
                    state,
                    f"{a['mean_abs']:.3g}",
                    f"{b['mean_abs']:.3g}",
                    f"{a['max_abs']:.3g}",
                    f"{b['max_abs']:.3g}",
                ]
            )
        text += ["## Deviation from the desired states on the test data", "", _table(rows), ""]
    dynamics = report.get("driving_dynamics")
    if dynamics:
        text += dynamics_markdown(dynamics)
    if report.get("limits"):
        text += limits_markdown(report, _table)
    schedule = report.get("speed_schedule")
    if schedule:
        text += schedule_markdown(schedule)
    validation = report.get("ros_validation")
    if validation:
        text += [
            "## Validation through a planner node",
            "",
            f"- {validation['node']}: J = {validation['ros_cost']:.6g} on "
            f"{validation['sections']} sections ({validation['steps']} steps) with the tuned "
            f"parameters set over its parameter services; offline J = "
            f"{validation['offline_cost']:.6g}; relative difference "
            f"{validation['relative_difference']:.3g} (contract {validation['contract_rtol']:g})",
            "",
        ]
    opt = report["optimizer"]
    data = report["data"]
    text += [
        "## Run",
        "",
        f"- {opt['name']}: {opt['generations']} generations, {opt['evaluations']} candidate "
        "evaluations, "
        f"{opt['message']}; {report['runtime_s']:.1f} s, seed {report['seed']}, "
        f"backend {report['backend']}",
        f"- data: {data['source']} ({data['split']} split), train {data['train_duration_s']:.1f} s "
        f"in {len(data['train_sections'])} sections, test {data['test_duration_s']:.1f} s in "
        f"{len(data['test_sections'])} sections; "
        f"train fingerprint {data['train_fingerprint'][:16]}",
        "",
    ]
    for plot in report.get("plots", []):
        text.append(f"![{plot}]({plot})")
    atomic_write_text(path, "\n".join(text) + "\n")


def plot_test_section(
    path: Path, section: PreparedSection, dcfp_run: ClosedLoopResult, tuned_run: ClosedLoopResult
) -> None:
    """States and input over time like the paper's Fig. 4: desired, DCFP planner, tuned."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = section.t - section.t[0]
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    labels = [
        "d / m",
        "theta - theta_0 / rad",
        "kappa / (1/m)",
        "kappa_dot / (1/(m s))",
        "kappa_ddot / (1/(m s^2))",
    ]
    offset = section.ref_true[0, 0]
    for i, axis in enumerate(axes[:4]):
        shift = offset if i == 1 else 0.0
        axis.plot(t, dcfp_run.desired[:, i] - shift, color="#1f78b4", label="desired")
        axis.plot(t, dcfp_run.states[:, i] - shift, color="#e31a1c", label="DCFP planner")
        axis.plot(t, tuned_run.states[:, i] - shift, color="#33a02c", label="tuned planner")
        axis.set_ylabel(labels[i])
    axes[4].plot(t[:-1], dcfp_run.inputs, color="#e31a1c", label="DCFP planner")
    axes[4].plot(t[:-1], tuned_run.inputs, color="#33a02c", label="tuned planner")
    axes[4].set_ylabel(labels[4])
    axes[4].set_xlabel(f"t / s (section {section.name})")
    axes[0].legend(loc="upper right", fontsize="small")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    fig.tight_layout()
    try:
        atomic_write(path, lambda stream: fig.savefig(stream, format="png", dpi=100))
    finally:
        plt.close(fig)


def plot_driving_dynamics(
    path: Path,
    section: PreparedSection,
    dcfp_drive: SectionDynamics,
    tuned_drive: SectionDynamics,
    split: str,
    limits: Sequence[RideLimit] = (),
) -> None:
    """Lateral acceleration and jerk over time of one section: desired, DCFP planner, tuned;
    with ``limits`` (``--limit``) their lines on the a_lat and j_lat axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = dcfp_drive.t_s - section.t[0]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for axis, (simulated, desired, label) in zip(
        axes,
        (
            ("lateral_accel_mps2", "desired_lateral_accel_mps2", "a_lat = v^2 kappa / (m/s^2)"),
            (
                "lateral_jerk_mps3",
                "desired_lateral_jerk_mps3",
                "j_lat = d/dt(v^2 kappa) / (m/s^3)",
            ),
        ),
        strict=True,
    ):
        axis.plot(t, getattr(dcfp_drive, desired), color="#1f78b4", label="desired")
        axis.plot(t, getattr(dcfp_drive, simulated), color="#e31a1c", label="DCFP planner")
        axis.plot(t, getattr(tuned_drive, simulated), color="#33a02c", label="tuned planner")
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    draw_limit_lines(axes, limits)
    note = "" if split == "test" else ", no test set"
    axes[0].set_title(f"Driving dynamics, longest {split} section {section.name}{note}")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[1].set_xlabel(f"t / s (section {section.name})")
    fig.tight_layout()
    try:
        atomic_write(path, lambda stream: fig.savefig(stream, format="png", dpi=100))
    finally:
        plt.close(fig)


def schedule_markdown(block: dict[str, Any]) -> list[str]:
    """The speed-schedule section of report.md (``tune --speed-bands``)."""
    cv = block["cross_validation"]
    kept = (
        "kept: tuned.yaml holds it"
        if block["kept"]
        else "not kept: tuned.yaml holds the single CFP"
    )
    text = [
        "## Speed-scheduled weights",
        "",
        f"Breakpoints {', '.join(f'{b:g}' for b in block['speed_bands_kmh'])} km/h. "
        f"{len(cv['folds'])}-fold cross-validation over whole sections: held-out J single "
        f"{cv['single_cost']:.6g}, scheduled {cv['scheduled_cost']:.6g}; the schedule won "
        f"{cv['wins']} of {len(cv['folds'])} folds and is {kept} "
        "(tuned_scheduled.yaml holds the schedule either way).",
        "",
    ]
    bands = block.get("test_by_speed_band")
    if bands:
        rows = [["speed band (km/h)", "seconds", "J, single CFP", "J, scheduled CFP"]]
        for single, scheduled in zip(bands["single"], bands["scheduled"], strict=True):
            if not single["rows"]:
                continue  # no test data at these speeds
            high = "" if math.isinf(single["high_kmh"]) else f"{single['high_kmh']:g}"
            rows.append(
                [
                    f"{single['low_kmh']:g}-{high}",
                    f"{single['seconds']:.1f}",
                    f"{single['cost']:.4g}",
                    f"{scheduled['cost']:.4g}",
                ]
            )
        text += ["Test J per speed band (rows by their simulated speed):", "", _table(rows), ""]
    else:
        text += ["No test set: no J per speed band.", ""]
    return text


def add_speed_schedule(
    out: Path,
    report: dict[str, object],
    block: dict[str, object],
    schedule: SpeedScheduledCFP,
    sections: Sequence[PreparedSection],
) -> None:
    """``tune --speed-bands``: the schedule's params file (tuned_scheduled.yaml, and
    tuned.yaml if it is kept) and its block in report.json and report.md, added to the
    report's set together."""
    report["speed_schedule"] = block
    with file_set(out, REPORT_SET) as files:  # added to the set: nothing removed
        write_params_file(files.path("tuned_scheduled.yaml"), schedule, sections)
        if block["kept"]:
            write_params_file(files.path("tuned.yaml"), schedule, sections)
        write_report_files(files, report)
        files.commit()


def add_ros_validation(out: Path, report: dict[str, object], validation: dict[str, object]) -> None:
    """Add a planner node's validation to report.json and report.md (together)."""
    report["ros_validation"] = validation
    with file_set(out, REPORT_SET) as files:
        write_report_files(files, report)
        files.commit()


def drop_previous_outputs(files: FileSet, out: Path) -> None:
    """Name for removal what the report before in ``out`` wrote that a new one may not
    (its plots, tuned_scheduled.yaml): written again, they are kept. Only the files the
    old report.json lists go, never others in the folder."""
    try:
        previous = json.loads((out / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return  # no report before (or not ours): nothing of it to remove
    if not isinstance(previous, dict):
        return
    plots = previous.get("plots")
    for name in plots if isinstance(plots, list) else []:
        if isinstance(name, str) and name.endswith(".png") and "/" not in name:
            files.remove(name)
    if previous.get("speed_schedule"):
        files.remove("tuned_scheduled.yaml")


def write_report_files(files: FileSet, report: dict[str, Any]) -> None:
    """report.json and report.md of ``report`` into the set being written."""
    atomic_write_text(files.path("report.json"), json.dumps(report, indent=2) + "\n")
    write_markdown(files.path("report.md"), report)


def write_summary(
    out: Path, result: TuneResult, data: TuningData
) -> tuple[dict[str, Any], CostFunctionParameters]:
    """The part of :func:`write_outputs` without closed loops: tuned.yaml, and report.json
    and report.md of the summary (costs, search, settings, data), as the report's set.
    Returns the report and the tuned planner's parameters."""
    report = summarize(result, data)
    tuned = scaled_like(result.tuned_cfp, result.dcfp)
    with file_set(out, REPORT_SET) as files:
        drop_previous_outputs(files, out)
        write_params_file(files.path("tuned.yaml"), tuned, data.train)
        write_report_files(files, report)
        files.commit()
    return report, tuned


def closed_loop_warnings(
    data: TuningData,
    splits: dict[str, list[PreparedSection]],
    runs: dict[str, dict[str, list[ClosedLoopResult]]],
    dcfp: DesiredCostFunctionParameters,
) -> list[dict[str, str]]:
    """report.json's ``warnings`` once the closed loops ran (``runs``: split -> planner ->
    its closed loops of ``splits[split]``): the summary's checks and those on stage costs."""
    costs = {
        split: {
            name: closed_loop_stage_costs(splits[split], runs[split][planner], dcfp)
            for planner, name in zip(PLANNERS, _PLANNER_NAMES, strict=True)
        }
        for split in runs
    }
    return [w.as_json() for w in report_warnings(warning_facts(data, costs))]


def write_outputs(
    out: Path, result: TuneResult, data: TuningData, plots: bool = True
) -> dict[str, object]:
    """tuned.yaml, report.json, report.md and (optionally) the plots: the test section's
    states and the driving dynamics of the longest test section (train without a test set).
    They replace the report's set together once all are written (the plots and schedule
    of the report before that this one does not have go with it)."""
    report = summarize(result, data)
    tuned = scaled_like(result.tuned_cfp, result.dcfp)
    cfps = {"dcfp_planner": result.dcfp.as_planner_parameters(decay=1.0), "tuned_planner": tuned}
    splits = {"train": data.train, "test": data.test}
    runs = {
        split: {planner: closed_loops(sections, cfp) for planner, cfp in cfps.items()}
        for split, sections in splits.items()
        if sections
    }
    drives = {
        split: section_drives(splits[split], by_planner, result.settle_s)
        for split, by_planner in runs.items()
    }
    dynamics: dict[str, Any] = {"definitions": DYNAMICS_DEFINITIONS}
    dynamics.update(
        {split: dynamics_summary(drives[split]) if split in drives else None for split in splits}
    )
    report["driving_dynamics"] = dynamics
    report["warnings"] = [
        *(dict(w) for w in data.warnings),
        *closed_loop_warnings(data, splits, runs, result.dcfp),
    ]
    if result.limits:
        add_limits(report, result, drives)
    if data.test:
        report["deviations"] = {
            planner: state_deviations(runs["test"][planner]) for planner in PLANNERS
        }
    with file_set(out, REPORT_SET) as files:
        drop_previous_outputs(files, out)
        write_params_file(files.path("tuned.yaml"), tuned, data.train)
        if plots:
            write_plots(files, report, result, data, runs, drives)
        write_report_files(files, report)
        files.commit()
    return report


def write_plots(
    files: FileSet,
    report: dict[str, Any],
    result: TuneResult,
    data: TuningData,
    runs: dict[str, dict[str, list[ClosedLoopResult]]],
    drives: dict[str, dict[str, list[SectionDynamics]]],
) -> None:
    """The report's plots into the set being written, named in ``report["plots"]`` (and
    the driving-dynamics plot in ``report["driving_dynamics"]["plot"]``)."""
    dynamics = report["driving_dynamics"]
    splits = {"train": data.train, "test": data.test}
    report["plots"] = []
    if data.test:
        longest = int(np.argmax([s.steps for s in data.test]))
        name = f"test_{data.test[longest].name}.png"
        plot_test_section(
            files.path(name),
            data.test[longest],
            runs["test"]["dcfp_planner"][longest],
            runs["test"]["tuned_planner"][longest],
        )
        report["plots"].append(name)
    split = "test" if data.test else "train"
    sections = splits[split]
    longest = int(np.argmax([s.steps for s in sections]))
    plot_driving_dynamics(
        files.path(DYNAMICS_PLOT),
        sections[longest],
        drives[split]["dcfp_planner"][longest],
        drives[split]["tuned_planner"][longest],
        split,
        result.limits,
    )
    report["plots"].append(DYNAMICS_PLOT)
    dynamics["plot"] = {
        "file": DYNAMICS_PLOT,
        "split": split,
        "section": sections[longest].name,
    }
