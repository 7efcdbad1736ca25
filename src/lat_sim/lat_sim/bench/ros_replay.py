"""Throughput of the lock-step ROS replay: steps per second through a planner process.

``python -m lat_sim.bench.ros_replay [--bag bags/comma2k19_example1] [--qp-solver osqp|riccati]
[--executor events|single_threaded] [--stages] [--floor] [--json]``
starts the installed ``planner`` (``lib/lat_planner/planner`` from the ament
index) as a subprocess on a domain of its own, replays the bag's sections
through it with :class:`lat_sim.ros.sim_node.SimNode` and prints the machine and
the steps/s of the replay loop (start-up, preparation, discovery and a 20-step
warm-up not counted). ``lat_tuner bench`` reports it for both solvers
(:func:`replay_figures`).

``--stages`` runs the same replay with both processes instrumented
(``perf_counter`` around the nodes' functions, patched in from here: nothing
stays in the nodes' code) and prints the time per step of each stage: on the
planner, the decode of each input, the lane reading, the QP solve, serialise
and publish; on the sim, serialise and publish, the wait for the answer (DDS,
both executors and the planner's work) and the decode.

``--floor`` measures the rclpy floor: a two-process lock-step ping-pong of the
replay's messages with no work between (a 51-point lane ``Path``, ``Odometry``,
``AccelWithCovarianceStamped`` and a 31-point ``JointTrajectory`` out, a
``JointTrajectory`` and a ``DiagnosticArray`` back, the same QoS), as rclpy
message objects, as bytes, and as bytes (de)serialised with rosbags.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from lat_planner.planner_parameters import PlannerParameters, parameters_yaml
from lat_planner.solvers import DEFAULT_SOLVER, SOLVER_NAMES
from lat_planner.topic_table import (
    ACCEL,
    CYCLE_STATUS,
    LANE_MODEL,
    LONGITUDINAL_PLAN,
    ODOM,
    TRAJECTORY,
)

from lat_sim.bench.evaluators import SET_A, cpu_model
from lat_sim.data.inputs import load_drive_sections

EXECUTORS = ("events", "single_threaded")  # lat_planner.ros.runtime's (that imports rclpy)
DEFAULT_BAG = Path("bags/comma2k19_example1")
WARM_UP_STEPS = 20
FLOOR_MODES = ("typed", "raw", "rosbags")
FLOOR_ROUNDS = 2000


def _ros_environment() -> None:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(101, 200)))


def _planner_yaml(sections: Sequence[Any], qp_solver: str, publish_path: bool, path: Path) -> None:
    from lat_sim.ros import sim_node

    parameters = PlannerParameters.from_cfp(
        SET_A.as_planner_parameters(), **sim_node.planner_parameters_for(sections)
    )
    path.write_text(
        parameters_yaml(
            parameters,
            extra={"qp_solver": qp_solver, "publish_path": publish_path, "wait_for_accel": True},
        )
    )


def _replay(
    sections: Sequence[Any],
    start: Callable[[Path], Any],
    qp_solver: str,
    publish_path: bool,
    max_steps: int | None,
    executor: str,
    before_timing: Callable[[], None] = lambda: None,
) -> tuple[int, float]:
    """(steps, seconds) of a lock-step replay through the planner ``start(params)`` starts."""
    from lat_sim.ros import sim_node

    with tempfile.TemporaryDirectory() as tmp:
        params = Path(tmp) / "planner.yaml"
        _planner_yaml(sections, qp_solver, publish_path, params)
        planner = start(params)
        context = sim_node.init_context()
        try:
            node = sim_node.SimNode(context=context, executor=executor)
            node.wait_for_planner(30.0)
            node.run_section(sections[0], max_steps=WARM_UP_STEPS, first_retry_s=0.5)
            before_timing()
            steps = 0
            begin = time.perf_counter()
            for section in sections:
                run = node.run_section(section, max_steps=max_steps, first_retry_s=0.5)
                steps += run.result.inputs.shape[0]
            elapsed = time.perf_counter() - begin
            node.destroy_node()
        finally:
            import rclpy

            rclpy.try_shutdown(context=context)
            planner.close()
    return steps, elapsed


def replay_figures(
    bag: Path = DEFAULT_BAG,
    qp_solver: str = "osqp",
    publish_path: bool = True,
    max_steps: int | None = None,
    executor: str = "events",
    suffix: str = "",
) -> list[tuple[str, float, str]]:
    """Lock-step replay of ``bag`` through a freshly started planner process (``executor``
    in both processes); the metrics' names end in ``suffix``."""
    from lat_planner.ros.launch import start_planner

    _ros_environment()
    sections = load_drive_sections([bag])
    steps, elapsed = _replay(
        sections,
        lambda params: start_planner(params, extra_args=["--executor", executor]),
        qp_solver,
        publish_path,
        max_steps,
        executor,
    )
    return [
        (f"ros_replay_steps_per_s{suffix}", steps / elapsed, "steps/s"),
        (f"ros_replay_time_per_step{suffix}", elapsed / steps * 1e3, "ms"),
        (f"ros_replay_steps{suffix}", float(steps), "steps"),
    ]


# -- per-stage breakdown -------------------------------------------------------


class Stages:
    """Calls and seconds per named stage, from wrappers patched around functions."""

    def __init__(self) -> None:
        self.totals: dict[str, list[float]] = {}

    def reset(self) -> None:
        self.totals.clear()

    def wrap(self, name: str | Callable[..., str], fn: Callable[..., Any]) -> Callable[..., Any]:
        totals = self.totals
        clock = time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            key = name(*args, **kwargs) if callable(name) else name
            begin = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                entry = totals.setdefault(key, [0, 0.0])
                entry[0] += 1
                entry[1] += clock() - begin

        return timed

    def patch(self, owner: Any, attribute: str, name: str | Callable[..., str]) -> None:
        setattr(owner, attribute, self.wrap(name, getattr(owner, attribute)))

    def as_dict(self) -> dict[str, tuple[int, float]]:
        return {k: (int(v[0]), float(v[1])) for k, v in self.totals.items()}


def _topic_of_reader(reader: Any, _data: bytes) -> str:
    return f"decode {reader.type_name.rsplit('/', 1)[-1]} (rosbags)"


def _patch_planner(stages: Stages) -> None:
    """Wrap the planner node's stages (module attributes, looked up at call time)."""
    from lat_planner.ros import lockstep_cycle, node, topics
    from rclpy.publisher import Publisher

    from lat_planner import frenet_state, lane_geometry

    cycle = lockstep_cycle.LockstepCycle
    stages.patch(node.PlannerNode, "_on_raw", lambda _s, topic, _d: f"callback {topic.name}")
    stages.patch(topics.CdrReader, "__call__", _topic_of_reader)
    stages.patch(lockstep_cycle, "decode_lane_model", "lane_model message -> points")
    stages.patch(cycle, "_read_lane_ahead", "read lane ahead (at odom)")
    stages.patch(cycle, "cycle", "planning cycle")
    for name in ("decode_odometry", "decode_longitudinal_plan", "decode_accel"):
        stages.patch(lockstep_cycle, name, f"{name} (fields)")
    stages.patch(lockstep_cycle, "curvature_rate", "curvature_rate")
    stages.patch(lockstep_cycle, "planning_problem", "planning_problem")
    stages.patch(frenet_state, "read_lane", "read_lane (fit)")
    stages.patch(lane_geometry.LanePath, "foot", "LanePath.foot")
    stages.patch(lane_geometry.LanePath, "reference", "LanePath.reference")
    stages.patch(cycle, "solve", "QP solve")
    stages.patch(topics.CdrWriter, "trajectory", "serialise trajectory")
    stages.patch(topics.CdrWriter, "path", "serialise path")
    stages.patch(topics.CdrWriter, "diagnostics", "serialise diagnostics")
    stages.patch(Publisher, "publish", "publish (rclpy, DDS write)")


def _patch_sim(stages: Stages) -> None:
    from lat_planner.ros import topics
    from rclpy.publisher import Publisher

    from lat_sim.ros import sim_node

    stages.patch(sim_node.SimNode, "plan", "step (plan)")
    stages.patch(sim_node.SimNode, "_publish_step", "publish step")
    stages.patch(sim_node, "vehicle_inputs", "vehicle_inputs")
    writer = topics.CdrWriter
    for method in (writer.odometry, writer.accel, writer.longitudinal_plan, writer.path):
        stages.patch(writer, method.__name__, f"serialise {method.__name__}")
    stages.patch(Publisher, "publish", "publish (rclpy, DDS write)")
    stages.patch(sim_node.SimNode, "spin_once", "spin_once (wait + callbacks)")
    stages.patch(sim_node.SimNode, "_on_raw_trajectory", "callback trajectory")
    stages.patch(sim_node.SimNode, "_on_raw_diagnostics", "callback diagnostics")
    stages.patch(topics.CdrReader, "__call__", _topic_of_reader)
    stages.patch(sim_node, "decode_trajectory", "decode_trajectory (fields)")
    stages.patch(sim_node.SimNode, "_status_problems", "status check")


def _instrumented_planner(out: Path, node_args: Sequence[str]) -> int:
    """The planner node's ``main`` with its stages timed; writes them to ``out`` at exit."""
    from lat_planner.ros import planner_process

    stages = Stages()
    _patch_planner(stages)
    begin = time.perf_counter()
    # SIGUSR1: the warm-up is over (its first cycle compiles and loads what the solvers need).
    signal.signal(signal.SIGUSR1, lambda *_: stages.reset())
    try:
        return planner_process.main(list(node_args))
    finally:
        out.write_text(
            json.dumps({"stages": stages.as_dict(), "wall_s": time.perf_counter() - begin})
        )


class _InstrumentedPlanner:
    def __init__(self, params: Path, executor: str, out: Path) -> None:
        command = [sys.executable, "-m", "lat_sim.bench.ros_replay", "--planner-stages", str(out)]
        command += ["--executor", executor, "--ros-args", "--params-file", str(params)]
        env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        self.popen = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL)

    def reset(self) -> None:
        self.popen.send_signal(signal.SIGUSR1)
        time.sleep(1.0)  # its handler runs with the next Python code of its main thread

    def close(self) -> None:
        self.popen.send_signal(signal.SIGINT)  # a clean return of main: the stages written
        try:
            self.popen.wait(20)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait(20)


def stage_figures(
    bag: Path = DEFAULT_BAG,
    qp_solver: str = "osqp",
    publish_path: bool = True,
    max_steps: int | None = None,
    executor: str = "events",
) -> dict[str, Any]:
    """Per-step time of each stage of both processes in an instrumented replay."""
    _ros_environment()
    sections = load_drive_sections([bag])
    sim = Stages()
    _patch_sim(sim)
    planners: list[_InstrumentedPlanner] = []

    def start(params: Path) -> _InstrumentedPlanner:
        planners.append(_InstrumentedPlanner(params, executor, out))
        return planners[-1]

    def before_timing() -> None:
        planners[-1].reset()
        sim.reset()

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "planner_stages.json"
        steps, elapsed = _replay(
            sections, start, qp_solver, publish_path, max_steps, executor, before_timing
        )
        planner = json.loads(out.read_text())
    return {
        "steps": steps,
        "seconds": elapsed,
        "sim": sim.as_dict(),
        "planner": {k: tuple(v) for k, v in planner["stages"].items()},
    }


PLANNER_ORDER = (
    "callback lane_model",
    "decode Path (rosbags)",
    "lane_model message -> points",
    "callback accel",
    "decode AccelWithCovarianceStamped (rosbags)",
    "callback odom",
    "decode Odometry (rosbags)",
    "read lane ahead (at odom)",
    "callback longitudinal_plan",
    "decode JointTrajectory (rosbags)",
    "planning cycle",
    "decode_odometry (fields)",
    "decode_longitudinal_plan (fields)",
    "decode_accel (fields)",
    "curvature_rate",
    "planning_problem",
    "read_lane (fit)",
    "LanePath.foot",
    "LanePath.reference",
    "QP solve",
    "serialise trajectory",
    "serialise path",
    "serialise diagnostics",
    "publish (rclpy, DDS write)",
)
SIM_ORDER = (
    "step (plan)",
    "publish step",
    "vehicle_inputs",
    "serialise path",
    "serialise odometry",
    "serialise accel",
    "serialise longitudinal_plan",
    "publish (rclpy, DDS write)",
    "spin_once (wait + callbacks)",
    "callback trajectory",
    "decode JointTrajectory (rosbags)",
    "callback diagnostics",
    "decode DiagnosticArray (rosbags)",
    "decode_trajectory (fields)",
    "status check",
)


def stage_rows(figures: dict[str, Any]) -> list[tuple[str, str, float, float]]:
    """(process, stage, calls per step, ms per step), in the order of a step."""
    steps = figures["steps"]
    rows = []
    planner = figures["planner"]
    cycles = planner.get("planning cycle", (steps, 0.0))[0] or 1
    for process, stages, order, per in (
        ("planner", planner, PLANNER_ORDER, cycles),
        ("sim", figures["sim"], SIM_ORDER, steps),
    ):
        names = [n for n in order if n in stages] + sorted(set(stages) - set(order))
        for name in names:
            calls, seconds = stages[name]
            rows.append((process, name, calls / per, seconds / per * 1e3))
    return rows


def derived_rows(figures: dict[str, Any]) -> list[tuple[str, float]]:
    """Per-step sums and differences of the stages (ms). The sim publishes odom, accel
    and the longitudinal plan, which completes the step; the planner's callbacks of the
    lane, odom (reading the lane ahead) and accel run while the sim still serialises and
    publishes. What the sim then waits for is the planner's callback of the plan (its
    cycle) and what neither process times: DDS, both executors, and the planner's
    earlier callbacks where they are not done yet."""
    per = {(p, n): ms for p, n, _, ms in stage_rows(figures)}
    step_ms = figures["seconds"] / figures["steps"] * 1e3
    planner_busy = sum(
        ms for (p, n), ms in per.items() if p == "planner" and n.startswith("callback ")
    )
    sim_callbacks = sum(
        ms for (p, n), ms in per.items() if p == "sim" and n.startswith("callback ")
    )
    wait = per.get(("sim", "spin_once (wait + callbacks)"), 0.0) - sim_callbacks
    completing = per.get(("planner", "callback longitudinal_plan"), 0.0)
    return [
        ("step, wall time", step_ms),
        (
            "sim: closed loop and the rest (step - plan)",
            step_ms - per.get(("sim", "step (plan)"), 0),
        ),
        ("sim: busy (step - wait)", step_ms - wait),
        ("planner: busy (all its callbacks)", planner_busy),
        ("sim: wait for the answer, less its callbacks", wait),
        ("planner: callback of the plan (decode + cycle)", completing),
        ("wait - that: DDS, executors, planner backlog", wait - completing),
    ]


def print_stages(figures: dict[str, Any], label: str) -> None:
    steps, seconds = figures["steps"], figures["seconds"]
    print(f"{label}: {steps} steps, {steps / seconds:.1f} steps/s ({seconds / steps * 1e3:.3f} ms")
    print("per step) instrumented; per step (the planner's per planning cycle):")
    print(f"{'process':8s} {'stage':46s} {'calls':>6s} {'ms':>7s}")
    for process, name, calls, ms in stage_rows(figures):
        print(f"{process:8s} {name:46s} {calls:6.2f} {ms:7.3f}")
    for name, ms in derived_rows(figures):
        print(f"{'':8s} {name:53s} {ms:7.3f}")


# -- the rclpy floor: a ping-pong of the same message types ----------------------

# The planner's inputs (the topic table's names and types) one way, its trajectory and
# cycle status the other (names without the planner's "~/": the echo is not the planner).
_FLOOR_TYPES = {
    **{t.name: t.type_name for t in (LANE_MODEL, ODOM, ACCEL, LONGITUDINAL_PLAN)},
    **{t.name[2:]: t.type_name for t in (TRAJECTORY, CYCLE_STATUS)},
}
_FLOOR_OUT = {
    "sim": (LANE_MODEL.name, ODOM.name, ACCEL.name, LONGITUDINAL_PLAN.name),
    "echo": (TRAJECTORY.name[2:], CYCLE_STATUS.name[2:]),
}
FLOOR_LANE_POINTS = 51  # the comma bag's lane estimates: 51 points on average, one per step


def _floor_messages(horizon: int = 30) -> dict[str, tuple[Any, bytes, Any]]:
    """Each topic's message as rclpy object, its bytes (rosbags) and the rosbags message."""
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelWithCovarianceStamped
    from lat_planner.frenet_state import Acceleration, VehicleMotion
    from lat_planner.ros import topics
    from lat_planner.ros.runtime import CDR_TYPESTORE
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMessage
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    rng = np.random.default_rng(0)
    stamp = 1_533_214_408_547_498_000
    values = [("stamp", "1533214408.547498000"), ("solve_time_s", "0.000123")]
    values += [("iterations", "7"), ("curvature_rate_source", ACCEL.name)]
    values += [("lane_stamp", "1533214408.497498000"), ("lateral_offset_m", "0.0123")]
    writer = topics.CdrWriter()
    plan_s = np.cumsum(np.full(horizon + 1, 2.5))
    states, inputs = rng.normal(size=(horizon + 1, 4)), rng.normal(size=horizon)
    motion = VehicleMotion(stamp, 1.0, 2.0, 0.3, 25.0, 0.01)
    lane_x = np.arange(FLOOR_LANE_POINTS) * 2.0
    lane = np.column_stack([lane_x, 1e-3 * lane_x**2])
    trajectory, status = _FLOOR_OUT["echo"]
    data = {
        LANE_MODEL.name: writer.path(stamp, lane, np.arctan(2e-3 * lane_x)),
        ACCEL.name: writer.accel(stamp, Acceleration(stamp, 0.1, 0.01)),
        ODOM.name: writer.odometry(stamp, motion),
        LONGITUDINAL_PLAN.name: writer.longitudinal_plan(
            stamp, plan_s, np.full(horizon + 1, 25.0), 0.1
        ),
        trajectory: writer.trajectory(stamp, states, inputs, 0.1),
        status: writer.diagnostics(stamp, 0, "/lat_planner", "solved", values),
    }
    types = {
        LANE_MODEL.name: PathMessage,
        ACCEL.name: AccelWithCovarianceStamped,
        ODOM.name: Odometry,
        LONGITUDINAL_PLAN.name: JointTrajectory,
        trajectory: JointTrajectory,
        status: DiagnosticArray,
    }
    return {
        t: (
            deserialize_message(b, types[t]),
            b,
            CDR_TYPESTORE.deserialize_cdr(b, _FLOOR_TYPES[t]),
        )
        for t, b in data.items()
    }


class _FloorSide:
    """One side of the ping-pong: publishes its messages, counts what it receives."""

    def __init__(self, role: str, mode: str, executor: str) -> None:
        import rclpy
        from lat_planner.ros.runtime import CDR_TYPESTORE, make_executor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node(f"floor_{role}", context=self.context)
        self.store = CDR_TYPESTORE
        self.mode = mode
        messages = _floor_messages()
        outs = _FLOOR_OUT[role]
        ins = _FLOOR_OUT["echo" if role == "sim" else "sim"]
        self.out = []
        for topic in outs:
            typed, data, rosbags_msg = messages[topic]
            payload = {"typed": typed, "raw": data, "rosbags": rosbags_msg}[mode]
            publisher = self.node.create_publisher(type(typed), topic, qos)
            self.out.append((publisher, payload, _FLOOR_TYPES[topic]))
        self.received = 0
        for topic in ins:
            typed = messages[topic][0]
            name = _FLOOR_TYPES[topic]
            self.node.create_subscription(
                type(typed),
                topic,
                partial(self._receive, name),
                qos,
                raw=mode != "typed",
            )
        self.executor = make_executor(executor, context=self.context)
        self.executor.add_node(self.node)
        self.expected = len(ins)

    def _receive(self, name: str, msg: Any) -> None:
        if self.mode == "rosbags":
            self.store.deserialize_cdr(msg, name)
        self.received += 1

    def publish(self) -> None:
        for publisher, payload, name in self.out:
            if self.mode == "rosbags":
                publisher.publish(bytes(self.store.serialize_cdr(payload, name)))
            else:
                publisher.publish(payload)

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _floor_echo(mode: str, executor: str) -> int:
    side = _FloorSide("echo", mode, executor)
    try:
        while side.context.ok():
            side.executor.spin_once(timeout_sec=0.2)
            if side.received >= side.expected:
                side.received -= side.expected
                side.publish()
    except (Exception, KeyboardInterrupt):  # stopped by SIGINT: rclpy raises from the spin
        pass
    finally:
        side.close()
    return 0


def floor_figures(
    modes: Sequence[str] = FLOOR_MODES,
    executors: Sequence[str] = EXECUTORS,
    rounds: int = FLOOR_ROUNDS,
) -> list[tuple[str, float, str]]:
    """Lock-step round trips per second of the ping-pong, for each mode and executor."""
    _ros_environment()
    rows = []
    for executor in executors:
        for mode in modes:
            command = [sys.executable, "-m", "lat_sim.bench.ros_replay", "--floor-echo", mode]
            command += ["--executor", executor]
            echo = subprocess.Popen(command, env=dict(os.environ), stdout=subprocess.DEVNULL)
            side = _FloorSide("sim", mode, executor)
            try:
                deadline = time.monotonic() + 30.0
                while any(p.get_subscription_count() < 1 for p, _, _ in side.out) or any(
                    side.node.count_publishers(t) < 1 for t in _FLOOR_OUT["echo"]
                ):
                    if time.monotonic() > deadline:
                        raise RuntimeError("floor: the echo process did not connect in 30 s")
                    side.executor.spin_once(timeout_sec=0.05)

                def loop(n: int, side: _FloorSide = side) -> None:
                    for _ in range(n):
                        side.received = 0
                        side.publish()
                        while side.received < side.expected:
                            side.executor.spin_once(timeout_sec=1.0)

                loop(200)  # warm-up (and the late readers' first samples)
                begin = time.perf_counter()
                loop(rounds)
                seconds = time.perf_counter() - begin
            finally:
                echo.send_signal(signal.SIGINT)
                try:
                    echo.wait(20)
                except subprocess.TimeoutExpired:
                    echo.kill()
                    echo.wait(20)
                side.close()
            rows.append((f"ros_floor_round_trips_per_s_{mode}_{executor}", rounds / seconds, "1/s"))
    return rows


# -- command line --------------------------------------------------------------


def machine() -> str:
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average {load}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--planner-stages"]:  # the instrumented planner process of --stages
        return _instrumented_planner(Path(argv[1]), argv[2:])
    if argv[:1] == ["--floor-echo"]:  # the echo process of --floor
        return _floor_echo(argv[1], argv[3] if argv[2:3] == ["--executor"] else "events")
    parser = argparse.ArgumentParser(
        prog="python -m lat_sim.bench.ros_replay", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--bag", type=Path, default=DEFAULT_BAG)
    parser.add_argument("--qp-solver", choices=SOLVER_NAMES, default=DEFAULT_SOLVER)
    parser.add_argument(
        "--no-path", action="store_true", help="planner does not publish ~/path (publish_path)"
    )
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--executor", choices=EXECUTORS, default="events")
    parser.add_argument("--stages", action="store_true", help="per-stage time of both processes")
    parser.add_argument("--floor", action="store_true", help="the rclpy ping-pong floor only")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    args = parser.parse_args(argv)

    def emit(rows: Sequence[tuple[str, Any, str]]) -> None:
        for metric, value, unit in rows:
            if args.json:
                print(json.dumps({"metric": metric, "value": value, "unit": unit}), flush=True)
            elif isinstance(value, float):
                print(f"{metric:45s} {value:12.3f} {unit}", flush=True)
            else:
                print(f"{metric:45s} {value} {unit}", flush=True)

    label = f"{args.qp_solver}, {args.executor}{'' if not args.no_path else ', no path'}"
    emit([("machine", machine(), ""), ("planner", label, "")])
    if args.floor:
        emit(floor_figures())
        return 0
    if args.stages:
        figures = stage_figures(
            args.bag, args.qp_solver, not args.no_path, args.max_steps, args.executor
        )
        if args.json:
            rows = stage_rows(figures)
            emit([(f"stage {p}: {n}", ms, "ms/step") for p, n, _, ms in rows])
            emit([(f"stage {n}", ms, "ms/step") for n, ms in derived_rows(figures)])
        else:
            print_stages(figures, label)
        return 0
    emit(replay_figures(args.bag, args.qp_solver, not args.no_path, args.max_steps, args.executor))
    return 0


if __name__ == "__main__":
    sys.exit(main())
