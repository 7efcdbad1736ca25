"""Benchmark of the reference evaluator: closed-loop steps per second.

``python -m lat_sim.bench [--json]`` prints the machine and the figures. The
``lat_tuner bench`` command of the benchmark issue will grow out of this.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Sequence

from lat_planner.weights import DesiredCostFunctionParameters

from .evaluators import evaluate_reference
from .synthetic import random_sections

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lat_sim.bench", description=__doc__)
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds to run")
    args = parser.parse_args(argv)
    sections = random_sections(7, max(1, int(args.seconds / 20)), duration_s=(15.0, 25.0))
    sections_bounded = random_sections(
        7, max(1, int(args.seconds / 20)), duration_s=(15.0, 25.0), u_bound=2e-3
    )
    rows = []
    for label, data in (("", sections), ("_bounded", sections_bounded)):
        steps = sum(s.steps - 1 for s in data)
        start = time.perf_counter()
        evaluate_reference(data, SET_A.as_planner_parameters(), SET_A)
        elapsed = time.perf_counter() - start
        rows.append((f"reference_evaluator_steps_per_s{label}", steps / elapsed, "steps/s"))
        rows.append((f"reference_evaluator_time_per_step{label}", elapsed / steps * 1e3, "ms"))
    machine = f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    if args.json:
        print(json.dumps({"metric": "machine", "value": machine, "unit": ""}))
        for metric, value, unit in rows:
            print(json.dumps({"metric": metric, "value": value, "unit": unit}))
    else:
        print(f"machine: {machine}")
        for metric, value, unit in rows:
            print(f"{metric:45s} {value:12.3f} {unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
