"""SIGTERM (or SIGINT) sent to the planner while it plans, K times: how many stops were
clean (exit 0, no traceback, within 2 s) and how long each took.

Each try starts the installed planner in ``cycle_mode:=timer`` under a node name of its
own, feeds it from the integrator's example stack (``VehicleStack`` of
``src/lat_planner/test/ros/test_vehicle_stack.py``, written from the message definitions
only: odometry 50 Hz BEST_EFFORT, a lane Path 15 Hz in ``base_link``), waits for its first
plan, lets it plan for a random 0-0.3 s more (seeded) and sends the signal. The test of
the same name sends 3 of each; this sends as many as asked (the issue's figure is 20).
Run from the checkout, with the workspace installed (``make build``)::

    python -m lat_sim.bench.planner_sigterm --tries 20 [--signal SIGINT] [--json]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import random
import signal
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[4]
STACK = ROOT / "src" / "lat_planner" / "test" / "ros" / "test_vehicle_stack.py"
CONFIG = ROOT / "src" / "lat_planner" / "config" / "planner.yaml"
STOP_LIMIT_S = 2.0


def _vehicle_stack() -> ModuleType:
    """The example stack's module, loaded from its file (it is a test module, not
    installed)."""
    spec = importlib.util.spec_from_file_location("vehicle_stack_example", STACK)
    if spec is None or spec.loader is None:
        raise SystemExit(f"planner_sigterm: cannot load {STACK}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def one_try(stack_module: ModuleType, attempt: int, signum: int, rng: random.Random) -> dict:
    """Start, feed, signal and wait for one planner; its exit, stop time and log tail."""
    from lat_planner.ros.launch import start_planner

    name = f"sigterm_bench_{attempt}"
    process = start_planner(
        CONFIG,
        namespace=stack_module.NAMESPACE,
        parameters={"cycle_mode": "timer"},
        ros_args=["-r", f"__node:={name}"],
    )
    stack = stack_module.VehicleStack(reliable=False, lane_frame="base_link", planner=name)
    try:
        deadline = time.monotonic() + 60.0
        while not stack.trajectories:
            if process.poll() is not None or time.monotonic() > deadline:
                return {"attempt": attempt, "clean": False, "why": "no plan before the signal"}
            stack.executor.spin_once(timeout_sec=0.01)
        stack.run(rng.uniform(0.0, 0.3))
        process.popen.send_signal(signum)
        sent = time.monotonic()
        while process.poll() is None and time.monotonic() - sent < 5.0:
            stack.executor.spin_once(timeout_sec=0.01)
        stop_s = time.monotonic() - sent
        code, log = process.poll(), process.exit_reason(5000)
    finally:
        stack.close()
        process.close()
    clean = code == 0 and stop_s < STOP_LIMIT_S and "Traceback" not in log
    return {
        "attempt": attempt,
        "clean": clean,
        "exit": code,
        "stop_s": round(stop_s, 4),
        **({} if clean else {"why": log[-400:]}),
    }


def machine() -> str:
    """The CPU model, its count, the load and Python: what the figures were measured on."""
    model = platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [
            line.split(":", 1)[1].strip()
            for line in cpuinfo.read_text().splitlines()
            if line.startswith("model name")
        ]
        model = names[0] if names else model
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return f"{model}, {os.cpu_count()} CPUs, load {load}, Python {platform.python_version()}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lat_sim.bench.planner_sigterm")
    parser.add_argument("--tries", type=int, default=20)
    parser.add_argument("--signal", choices=("SIGTERM", "SIGINT"), default="SIGTERM")
    parser.add_argument("--seed", type=int, default=1, help="the random planning times")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    stack_module = _vehicle_stack()
    rng = random.Random(args.seed)
    tries = []
    for attempt in range(args.tries):
        result = one_try(stack_module, attempt, getattr(signal, args.signal), rng)
        tries.append(result)
        if not args.json:
            print(json.dumps(result), flush=True)
    stops = [t["stop_s"] for t in tries if "stop_s" in t]
    summary = {
        "machine": machine(),
        "signal": args.signal,
        "tries": args.tries,
        "clean": sum(t["clean"] for t in tries),
        "stop_s": {
            "median": round(statistics.median(stops), 3) if stops else None,
            "max": round(max(stops), 3) if stops else None,
            "min": round(min(stops), 3) if stops else None,
        },
    }
    print(json.dumps(summary, indent=None if args.json else 2))
    return 0 if summary["clean"] == args.tries else 1


if __name__ == "__main__":
    sys.exit(main())
