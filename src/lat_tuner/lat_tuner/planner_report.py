"""The outputs of ``tune --planner`` (design section 11; docs/report.md): the node's own
parameter file, report.json / report.md, every trial in trials.csv and the convergence
plot, written as one file set (all or nothing, like tune's).

* ``tuned.yaml``: ``/**/NODE: ros__parameters:`` with the tuned and the fixed values in
  their descriptors' types, loadable by the node unchanged;
* ``report.json``: ``planner`` (node, command, output type, each parameter's range,
  default and tuned value), ``costs.train`` / ``costs.test`` with ``baseline`` (J of
  the node's defaults) and ``tuned_planner``, ``test_change`` (``relative`` =
  tuned_planner / baseline - 1 on test, with its paired-bootstrap interval), ``search``,
  ``data`` and ``warnings``.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluation import Evaluation
from lat_sim.closed_loop.ride_limits import LIMIT_UNITS, RideLimit
from lat_sim.output_files import atomic_write_text, file_set
from lat_sim.planners.spec import PlannerSpec

from lat_tuner.change_interval import paired_change_interval, relative_change
from lat_tuner.limits_report import infeasible_message
from lat_tuner.planner_tuning import PlannerSearch, Trial

# Per split (None: no such split): (J, figures) of the baseline, then of the tuned values.
FinalCosts = dict[
    str, tuple[tuple[Evaluation, dict[str, float]], tuple[Evaluation, dict[str, float]]] | None
]
REPORT_SET = "report"  # tune's file set: a planner tuning replaces a CFP tuning's whole
FILES = ("tuned.yaml", "report.json", "report.md", "trials.csv")
PLOT = "convergence.png"


def params_file_document(spec: PlannerSpec, values: dict[str, float | int]) -> dict[str, Any]:
    """The node's parameter file: the tuned values, then the fixed ones."""
    parameters: dict[str, Any] = dict(values)
    parameters.update(spec.fixed)
    return {f"/**/{spec.node}": {"ros__parameters": parameters}}


def cost_block(before: Evaluation, after: Evaluation) -> dict[str, object]:
    return {
        "baseline": before.total_cost,
        "tuned_planner": after.total_cost,
        "relative_change": relative_change(before.total_cost, after.total_cost),
        "sections": [
            {"name": b.name, "steps": b.steps, "baseline": b.cost, "tuned_planner": a.cost}
            for b, a in zip(before.sections, after.sections, strict=True)
        ],
    }


def limits_block(limits: Sequence[RideLimit], final: FinalCosts) -> list[dict[str, object]]:
    """report.json's ``limits``: per limit the tuned values' figure on train and test,
    whether it holds, and the baseline's."""
    entries = []
    for limit in limits:
        entry: dict[str, object] = {
            "name": limit.name,
            "value": limit.value,
            "unit": LIMIT_UNITS[limit.name],
        }
        for split in ("train", "test"):
            pair = final.get(split)
            tuned = pair[1][1][limit.name] if pair else None
            entry[split] = tuned
            entry[f"held_{split}"] = None if tuned is None else bool(tuned <= limit.value)
            entry[f"baseline_{split}"] = pair[0][1][limit.name] if pair else None
        entries.append(entry)
    return entries


def summarize(
    spec: PlannerSpec,
    search: PlannerSearch,
    dcfp: DesiredCostFunctionParameters,
    final: FinalCosts,
    data: dict[str, list[str]],
    settings: dict[str, Any],
    warnings: Sequence[dict[str, str]],
) -> dict[str, Any]:
    """report.json (``final``: per split the baseline's and the tuned values' J and
    figures, or None without that split)."""
    best = search.best
    test = final.get("test")
    before = [s.cost for s in test[0][0].sections] if test else []
    after = [s.cost for s in test[1][0].sections] if test else []
    interval = paired_change_interval(before, after, int(settings["seed"]))
    failed = [t for t in search.trials if t.cost is None]
    warnings = list(warnings)
    report: dict[str, Any] = {
        "planner": {
            **spec.as_json(),
            "fixed": dict(spec.fixed),
            "parameters": [{**p.as_json(), "tuned": best.values[p.name]} for p in search.space],
        },
        "dcfp": asdict(dcfp),
        "costs": {
            split: cost_block(pair[0][0], pair[1][0]) if pair is not None else None
            for split, pair in final.items()
        },
        "driving_dynamics": {
            split: {"baseline": pair[0][1], "tuned_planner": pair[1][1]} if pair else None
            for split, pair in final.items()
        },
        "test_change": interval.as_json(),
        "search": {
            "optimizer": "optuna TPE (multivariate, seeded)",
            **settings,
            "trials": len(search.trials),
            "failed": len(failed),
            "best_trial": best.number,
            "wall_time_s": search.wall_time_s,
        },
        "data": data,
        "warnings": warnings,
        "files": [*FILES],
    }
    if search.limits:
        report["limits"] = limits_block(search.limits, final)
        report["limits_held"] = search.limits_held
        if not search.limits_held:
            message = infeasible_message(search.limits, best.figures)
            warnings.append({"kind": "infeasible", "message": message})
    return report


def _markdown(report: dict[str, Any]) -> str:
    planner = report["planner"]
    lines = [
        f"# Tuning of {planner['node']}",
        "",
        f"Spec `{planner['source']}`, output `{planner['output_type']}` on "
        f"`{planner['output_topic']}`, reset `{planner['reset']}`.",
        "",
        "| parameter | default | tuned | range | scale |",
        "|---|---|---|---|---|",
    ]
    for p in planner["parameters"]:
        lines.append(
            f"| {p['name']} | {p['default']:.6g} | {p['tuned']:.6g} | "
            f"[{p['min']:.6g}, {p['max']:.6g}] | {p['scale']} |"
        )
    lines += ["", "| data | J, baseline (defaults) | J, tuned | change |", "|---|---|---|---|"]
    for split in ("train", "test"):
        block = report["costs"].get(split)
        if block is None:
            lines.append(f"| {split} | - | - | no {split} set |")
            continue
        lines.append(
            f"| {split} | {block['baseline']:.6g} | {block['tuned_planner']:.6g} | "
            f"{100 * block['relative_change']:+.2f} % |"
        )
    change = report["test_change"]
    if change["relative"] is not None:
        ci = change["ci95"]
        interval = (
            f"95 % interval [{100 * ci[0]:+.2f} %, {100 * ci[1]:+.2f} %] ({change['method']}, "
            f"{change['sections']} sections)"
            if ci is not None
            else f"no interval: {change['sections']} test section"
        )
        lines += ["", f"Test change {100 * change['relative']:+.2f} %, {interval}."]
    for entry in report.get("limits", []):
        lines.append(
            f"Limit {entry['name']} <= {entry['value']:g} {entry['unit']}: tuned train "
            f"{entry['train']:.4g} ({'held' if entry['held_train'] else 'broken'}), baseline "
            f"train {entry['baseline_train']:.4g}."
        )
    search = report["search"]
    lines += [
        "",
        f"Search: {search['optimizer']}, seed {search['seed']}, {search['trials']} trials "
        f"({search['failed']} failed) on {search['workers']} workers, "
        f"{search['wall_time_s']:.1f} s; best trial {search['best_trial']}. Every trial: "
        "`trials.csv`.",
    ]
    if PLOT in report["files"]:
        lines += ["", f"![convergence]({PLOT})"]
    for warning in report["warnings"]:
        lines += ["", f"Warning ({warning['kind']}): {warning['message']}"]
    return "\n".join(lines) + "\n"


def _trials_csv(path: Path, search: PlannerSearch) -> None:
    names = [p.name for p in search.space]
    with path.open("w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(["trial", "baseline", "J", *names, "error"])
        for t in search.trials:
            writer.writerow(
                [t.number, int(t.baseline), "" if t.cost is None else repr(t.cost)]
                + [repr(t.values[n]) for n in names]
                + [t.error]
            )


def _plot(path: Path, trials: Sequence[Trial]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6.4, 3.6))
    done = [(t.number, t.cost) for t in trials if t.cost is not None]
    best, running = [], float("inf")
    for _, cost in done:
        running = min(running, float(cost))
        best.append(running)
    axis.plot([n for n, _ in done], [c for _, c in done], ".", label="trial J", alpha=0.6)
    axis.step([n for n, _ in done], best, where="post", label="best so far")
    axis.set_xlabel("trial")
    axis.set_ylabel("J (train)")
    axis.set_yscale("log")
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def write_planner_outputs(
    out: Path, spec: PlannerSpec, search: PlannerSearch, report: dict[str, Any], plots: bool
) -> None:
    """The report's file set (module docstring)."""
    if plots:
        report["files"].append(PLOT)
    document = params_file_document(spec, search.best.values)
    with file_set(out, REPORT_SET) as files:
        atomic_write_text(files.path("tuned.yaml"), yaml.safe_dump(document, sort_keys=False))
        atomic_write_text(files.path("report.json"), json.dumps(report, indent=2) + "\n")
        atomic_write_text(files.path("report.md"), _markdown(report))
        _trials_csv(files.path("trials.csv"), search)
        if plots:
            _plot(files.path(PLOT), search.trials)
        else:
            files.remove(PLOT)
        files.commit()
