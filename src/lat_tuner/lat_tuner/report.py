"""What a tuning leaves behind: tuned.yaml, report.json, report.md and plots."""

from __future__ import annotations

import json
import platform
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
from lat_planner.planner_parameters import PlannerParameters, parameters_yaml
from lat_planner.vehicle_model import STATE_NAMES
from lat_planner.weights import CostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult, simulate_section

from lat_tuner.data import TuningData, fingerprint
from lat_tuner.search.problem import scaled_like
from lat_tuner.search.settings import METHODS
from lat_tuner.tune import TuneResult

PLANNER_NODE = "/**/lat_planner"  # any namespace: also the tuner's worker pairs


def write_params_file(
    path: Path, cfp: CostFunctionParameters, sections: Sequence[PreparedSection]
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
    path.write_text(
        "# Tuned by lat_tuner tune; weights scaled like the DCFP.\n"
        + parameters_yaml(parameters, PLANNER_NODE)
    )


def state_deviations(results: Sequence[ClosedLoopResult]) -> dict[str, dict[str, float]]:
    """Mean and max absolute deviation of each state from its desired value (paper 5.2)."""
    error = np.abs(np.vstack([r.states - r.desired for r in results]))
    return {
        name: {"mean_abs": float(error[:, i].mean()), "max_abs": float(error[:, i].max())}
        for i, name in enumerate(STATE_NAMES)
    }


def _relative_change(before: float, after: float) -> float:
    return (after - before) / before if before else float("nan")


def summarize(result: TuneResult, data: TuningData, evaluator: str = "fast") -> dict[str, object]:
    """report.json's content (costs of the DCFP planner and the tuned planner)."""
    dcfp = result.dcfp
    baseline = dcfp.as_planner_parameters(decay=1.0)
    tuned = scaled_like(result.tuned_cfp, dcfp)
    costs: dict[str, dict[str, float] | None] = {"test": None}  # None: no test set
    for label, sections in (("train", data.train), ("test", data.test)):
        if not sections:
            continue
        before = evaluate(sections, baseline, dcfp, evaluator).total_cost
        after = evaluate(sections, tuned, dcfp, evaluator).total_cost
        costs[label] = {
            "dcfp_planner": before,
            "tuned_planner": after,
            "relative_change": _relative_change(before, after),
        }
    outcome = result.outcome
    return {
        "dcfp": asdict(dcfp),
        "tuned_cfp": asdict(tuned),
        "tuned_cfp_normalized": asdict(result.tuned_cfp),
        "initial_cfp": asdict(result.initial_cfp),
        "costs": costs,
        "optimizer": {
            "name": result.settings.optimizer,
            "method": METHODS[result.settings.optimizer],
            "settings": asdict(result.settings),
            "generations": outcome.generations,
            "evaluations": outcome.evaluations,
            "converged": outcome.converged,
            "message": outcome.message,
            "best_train_cost": outcome.cost,
        },
        "history": [g._asdict() for g in outcome.history],
        "runtime_s": result.wall_time_s,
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
    return [simulate_section(s, cfp) for s in sections]


def _table(rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(out)


def write_markdown(path: Path, report: dict[str, object]) -> None:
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
        "## Weights",
        "",
        _table(weights),
        "",
        "## Closed-loop cost J",
        "",
        _table(cost_rows),
        "",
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
    path.write_text("\n".join(text) + "\n")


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
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_ros_validation(out: Path, report: dict[str, object], validation: dict[str, object]) -> None:
    """Add a planner node's validation to report.json and report.md."""
    report["ros_validation"] = validation
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    write_markdown(out / "report.md", report)


def write_outputs(
    out: Path, result: TuneResult, data: TuningData, plots: bool = True
) -> dict[str, object]:
    """tuned.yaml, report.json, report.md and (optionally) the test-set plots."""
    out.mkdir(parents=True, exist_ok=True)
    report = summarize(result, data)
    tuned = scaled_like(result.tuned_cfp, result.dcfp)
    write_params_file(out / "tuned.yaml", tuned, data.train)
    if not data.test:  # no test set: nothing to judge on unseen data
        (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        write_markdown(out / "report.md", report)
        return report
    dcfp_runs = closed_loops(data.test, result.dcfp.as_planner_parameters(decay=1.0))
    tuned_runs = closed_loops(data.test, tuned)
    report["deviations"] = {
        "dcfp_planner": state_deviations(dcfp_runs),
        "tuned_planner": state_deviations(tuned_runs),
    }
    if plots:
        longest = int(np.argmax([s.steps for s in data.test]))
        name = f"test_{data.test[longest].name}.png"
        plot_test_section(out / name, data.test[longest], dcfp_runs[longest], tuned_runs[longest])
        report["plots"] = [name]
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    write_markdown(out / "report.md", report)
    return report
