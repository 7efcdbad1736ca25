"""The planner node (the installed ``planner`` executable, on loopback): a bad
params file fails with one line; parameters swap whole from the next cycle and a
bad set is rejected with its reason, changing nothing; every plan equals the
core's plan of the same step to 1e-9 (design section 5, "node plan == core plan").

The planner runs on the session's ROS_DOMAIN_ID (conftest ``planner``/``sim``).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from lat_planner.mpc import plan_step
from lat_planner.planner_parameters import PlannerParameters, parameters_yaml

pytestmark = pytest.mark.ros

STEPS = 120  # rows of the replay in the swap test


def offline_plans(section: object, states: np.ndarray, cfp: object) -> np.ndarray:
    """The core's plans (frenet_state + plan_step with OSQP) for the geometric inputs the
    sim published at each step of a replay: the vehicle's pose and motion, the step's
    lane estimate, its longitudinal plan and kappa_dot from its accel."""
    from lat_planner.frenet_state import LongitudinalPlan, curvature_rate, planning_problem
    from lat_sim.ros.sim_node import vehicle_inputs

    geometry = section.geometry
    rows = []
    for k in range(states.shape[0] - 1):
        motion, accel, arc, speeds = vehicle_inputs(section, k, states[k])
        kappa_dot, source = curvature_rate(motion, accel, None)
        step = planning_problem(
            motion,
            geometry.lane(int(geometry.lane_of_row[k]))[:, :2],
            LongitudinalPlan(motion.stamp_ns, arc, speeds),
            kappa_dot,
            source,
            section.ts,
            section.u_min,
            section.u_max,
        )
        plan = plan_step(step.problem, cfp)
        rows.append(np.column_stack([plan.states[:, 2:4], np.append(plan.inputs, np.nan)]))
    return np.array(rows)


def assert_same_plan(got: np.ndarray, want: np.ndarray, k: int) -> None:
    # Node plan == core plan (design section 5): 1e-9 of the plan's scale.
    # Measured here: about 1e-13 (quaternion headings, v kappa / v, (alpha - a kappa) / v).
    scale = np.nanmax(np.abs(want), axis=0)
    np.testing.assert_allclose(
        got, want, rtol=0, atol=1e-9 * float(np.max(scale)), err_msg=f"step {k}"
    )


def get_planner_parameters(node: object) -> dict[str, object]:
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, "/lat_planner")
    names = list(PlannerParameters().as_dict())
    future = client.get_parameters(names)
    node._spinner.spin_until_future_complete(future, timeout_sec=10.0)
    return {
        n: parameter_value_to_python(v) for n, v in zip(names, future.result().values, strict=True)
    }


def test_planner_rejects_a_bad_params_file_with_one_line(
    tmp_path: Path, session_domain_id: int
) -> None:
    from lat_planner.ros.launch import installed_executable

    bad = tmp_path / "bad.yaml"
    bad.write_text(parameters_yaml(PlannerParameters()).replace("decay: 1.0", "decay: 0.0"))
    result = subprocess.run(
        [str(installed_executable()), "--ros-args", "--params-file", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": str(session_domain_id + 101)},
    )
    assert result.returncode == 2
    assert "decay out of range" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # a typo in a parameter: named with the file it is in
        ("/**:\n  ros__parameters:\n    w_heding: 5.0\n", "unknown parameter(s) w_heding (in "),
        # a typo in the node's key: rcl would ignore the whole file in silence
        (
            "/**/lat_planer:\n  ros__parameters:\n    w_heading: 5.0\n",
            "has no section for this node /typo/lat_planner (its keys: /**/lat_planer)",
        ),
    ],
    ids=["parameter", "node_key"],
)
def test_a_typo_in_a_params_file_is_one_line_naming_the_file(
    text: str, message: str, tmp_path: Path, session_domain_id: int
) -> None:
    from lat_planner.ros.launch import installed_executable

    typo = tmp_path / "typo.yaml"
    typo.write_text(text)
    result = subprocess.run(
        [
            str(installed_executable()),
            "--ros-args",
            "-r",
            "__ns:=/typo",
            "--params-file",
            str(typo),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": str(session_domain_id + 101)},
    )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(typo) in lines[0], result.stderr


def test_live_swap_applies_whole_from_the_next_cycle(sim: object, comma_section: object) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    old = PlannerParameters()
    new = old.with_changes(
        {"w_lateral_offset": 200.0, "w_heading": 1e5, "w_curvature_accel": 2e3, "decay": 0.8}
    )
    swap_at = 50
    results = []

    def on_step(k: int, _m: int) -> None:
        if k == swap_at:
            # The standard service (what `ros2 param set` uses), all four in one request.
            client = AsyncParameterClient(sim, "/lat_planner")
            changes = {n: v for n, v in new.as_dict().items() if v != old.as_dict()[n]}
            future = client.set_parameters([Parameter(n, value=v) for n, v in changes.items()])
            sim._spinner.spin_until_future_complete(future, timeout_sec=10.0)
            results.extend(future.result().results)

    run = sim.run_section(comma_section, max_steps=STEPS, on_step=on_step, first_retry_s=0.5)
    assert len(results) == 4 and all(r.successful for r in results)
    states = run.result.states
    assert states.shape[0] == STEPS
    with_old = offline_plans(comma_section, states, old.cost_function_parameters())
    with_new = offline_plans(comma_section, states, new.cost_function_parameters())
    for k in range(states.shape[0] - 1):
        want, other = (with_old[k], with_new[k]) if k < swap_at else (with_new[k], with_old[k])
        assert_same_plan(run.trajectories[k], want, k)
        assert not np.allclose(run.trajectories[k, :-1, 2], other[:-1, 2], rtol=1e-6, atol=0), k


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"w_heading": -1.0}, "out of range"),
        ({"w_lateral_offset": math.nan}, "out of range"),
        ({"w_curvature": 0.0}, "w_curvature out of range"),
        ({"w_curvature": 5e-324}, "w_curvature out of range"),  # passed "> 0", failed cycles
        ({"decay": 1e-300}, "decay out of range"),
        ({"horizon_steps": 1000}, "horizon_steps out of range"),  # 16 s a cycle
        ({"w_heading": 5}, "Wrong parameter type"),
        ({"w_heading": "heavy"}, "Wrong parameter type"),
        ({"decay": 1.5}, "out of range"),
        ({"decay": 0.0}, "decay out of range"),
        ({"u_min": 1.0, "u_max": 0.5}, "u_min must be < u_max"),
        ({"u_max": -math.inf}, "u_min must be < u_max"),
        ({"w_heading": 2.0, "decay": 2.0}, "out of range"),  # atomic: the good one is rejected too
        ({"horizon_steps": 0}, "out of range"),
    ],
)
def test_invalid_values_are_rejected_with_a_reason_and_change_nothing(
    module_sim: object, changes: dict[str, object], reason: str
) -> None:
    before = get_planner_parameters(module_sim)
    result = module_sim.set_planner_parameters(changes)
    assert not result.successful
    assert result.reason and re.search(reason, result.reason), result.reason
    assert get_planner_parameters(module_sim) == before


# -- standard semantics, robustness, namespaces ------------------------------


class _Listener:
    """A node of its own that publishes anything on the planner's topics and collects
    its per-cycle statuses (``~/cycle_status``, or ``topic``)."""

    def __init__(self, namespace: str = "/", topic: str = "/lat_planner/cycle_status") -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from lat_sim.ros import sim_node

        self.context = sim_node.init_context()
        self.node = rclpy.create_node("listener", namespace=namespace, context=self.context)
        self.statuses: list[object] = []
        self.node.create_subscription(
            DiagnosticArray, topic, lambda m: self.statuses.extend(m.status), 100
        )
        self.topic = topic
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def wait_for_diagnostics(self, timeout_s: float = 20.0) -> None:
        import time

        end = time.monotonic() + timeout_s
        while self.node.count_publishers(self.topic) < 1:
            assert time.monotonic() < end, f"nobody publishes {self.topic}"
            self.executor.spin_once(timeout_sec=0.05)
        self.spin(0.5)

    def wait_for_subscribers(self, publishers: list[object], timeout_s: float = 20.0) -> None:
        import time

        end = time.monotonic() + timeout_s
        while any(p.get_subscription_count() < 1 for p in publishers):  # type: ignore[attr-defined]  # rclpy publishers are untyped
            assert time.monotonic() < end, "the planner did not subscribe"
            self.executor.spin_once(timeout_sec=0.05)
        self.spin(0.2)

    def spin(self, seconds: float) -> None:
        import time

        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_junk_bytes_on_every_input_leave_the_planner_alive(
    planner: object, sim: object, comma_section: object
) -> None:
    from geometry_msgs.msg import AccelWithCovarianceStamped
    from nav_msgs.msg import Odometry, Path
    from trajectory_msgs.msg import JointTrajectory

    listener = _Listener()
    try:
        types = {
            "odom": Odometry,
            "lane_model": Path,
            "longitudinal_plan": JointTrajectory,
            "accel": AccelWithCovarianceStamped,
        }
        publishers = {t: listener.node.create_publisher(m, t, 10) for t, m in types.items()}
        listener.wait_for_subscribers(list(publishers.values()))
        # Bytes that no CDR decoder reads as these types (too short for their fields).
        for junk in (b"\x00\x01\x00\x00garbage", b"\x00\x01\x00\x00\xff\xff\xff\x7f"):
            for publisher in publishers.values():
                publisher.publish(junk)
        listener.spin(1.0)
        messages = [s.message for s in listener.statuses]
    finally:
        listener.close()
    assert planner.poll() is None, planner.exit_reason()
    for topic in types:
        assert any(f"/{topic}:" in m and "ignored" in m for m in messages), (topic, messages)
    # And it still plans.
    run = sim.run_section(comma_section, max_steps=10, first_retry_s=0.5)
    assert run.trajectories.shape[0] == 9


def test_a_flood_of_incomplete_stamps_cannot_lock_it_up(
    planner: object, sim: object, comma_section: object
) -> None:
    from lat_planner.frenet_state import VehicleMotion
    from lat_planner.ros.topics import encode_odometry

    listener = _Listener()
    try:
        publisher = listener.node.create_publisher(type(encode_odometry(0, _motion())), "odom", 10)
        listener.wait_for_subscribers([publisher])
        for i in range(300):  # newer stamps than the replay's, never completed
            publisher.publish(
                encode_odometry(2_000_000_000_000_000_000 + i, VehicleMotion(0, 0, 0, 0, 10, 0))
            )
            listener.spin(0.002)
        listener.spin(0.5)
        dropped = [s for s in listener.statuses if "incomplete" in s.message]
    finally:
        listener.close()
    assert dropped, "the oldest incomplete stamps are dropped with a status"
    run = sim.run_section(comma_section, max_steps=20, first_retry_s=0.5)
    assert run.trajectories.shape[0] == 19


def _motion() -> object:
    from lat_planner.frenet_state import VehicleMotion

    return VehicleMotion(0, 0.0, 0.0, 0.0, 10.0, 0.0)


def test_diagnostics_status_is_named_after_the_node_and_says_the_sources(
    sim: object, comma_section: object
) -> None:
    listener = _Listener()
    try:
        listener.wait_for_diagnostics()
        sim.run_section(comma_section, max_steps=5, first_retry_s=0.5)
        listener.spin(0.5)
    finally:
        listener.close()
    ok = [s for s in listener.statuses if s.name == "/lat_planner" and s.level == b"\x00"]
    assert len(ok) >= 4
    values = {kv.key: kv.value for kv in ok[-1].values}
    assert values["curvature_rate_source"] == "accel"
    assert float(values["solve_time_s"]) > 0 and values["lane_stamp"]
    assert float(values["cycle_time_s"]) >= float(values["solve_time_s"])


def test_diagnostics_gets_a_summary_about_once_a_second(sim: object, comma_section: object) -> None:
    listener = _Listener(topic="/diagnostics")
    try:
        listener.wait_for_diagnostics()
        start = len(listener.statuses)
        sim.run_section(comma_section, max_steps=20, first_retry_s=0.5)
        listener.spin(2.2)
        summaries = [s for s in listener.statuses[start:] if s.name == "/lat_planner"]
    finally:
        listener.close()
    assert 1 <= len(summaries) <= 4, len(summaries)
    values = [{kv.key: kv.value for kv in s.values} for s in summaries]
    assert all(v["cycle_mode"] == "lockstep" for v in values)
    assert sum(int(v["cycles_planned"]) for v in values) >= 19
    assert all(s.level == b"\x00" for s in summaries), [s.message for s in summaries]


def test_a_lane_of_too_many_poses_is_refused_with_the_reason(planner: object) -> None:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path

    listener = _Listener()
    try:
        publisher = listener.node.create_publisher(Path, "lane_model", 10)
        listener.wait_for_subscribers([publisher])
        msg = Path()
        msg.header.frame_id = "odom"
        msg.poses = [PoseStamped() for _ in range(10_001)]
        publisher.publish(msg)
        listener.spin(1.0)
        messages = [s.message for s in listener.statuses]
    finally:
        listener.close()
    assert any("10001 poses, more than max_lane_points = 10000" in m for m in messages), messages


def test_two_planners_in_two_namespaces_never_see_each_other(
    sim: object, comma_section: object, default_params: Path
) -> None:
    import threading

    import rclpy
    from lat_planner.ros.launch import start_planner
    from lat_planner.weights import DesiredCostFunctionParameters
    from lat_sim.ros import sim_node

    dcfp = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)
    section = comma_section.first_rows(150)
    single = sim_node.replay(sim, [section], dcfp).total_cost
    processes = [start_planner(default_params, namespace=ns) for ns in ("/car1", "/car2")]
    context = sim_node.init_context()
    try:
        nodes = [sim_node.SimNode(context=context, namespace=ns) for ns in ("/car1", "/car2")]
        for node in nodes:
            node.wait_for_planner(30.0)
        assert nodes[0].planner_name == "/car1/lat_planner"
        costs: list[float] = [0.0, 0.0]
        errors: list[BaseException] = []

        def run(i: int) -> None:
            try:
                costs[i] = sim_node.replay(nodes[i], [section], dcfp).total_cost
            except BaseException as err:
                errors.append(err)

        threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(120)
        for node in nodes:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        for process in processes:
            process.close()
    assert not errors, errors
    assert costs == [single, single]  # deterministic: identical, not merely close


def _dump_and_load_back(sim: object, path: Path) -> tuple[dict, dict, dict]:
    """What ``ros2 param dump`` then ``ros2 param load`` do, with rclpy's own loader:
    the node's values, the file read back by rclpy, and the parameters the node refused."""
    import yaml
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(sim, "/lat_planner")
    future = client.list_parameters()
    sim._spinner.spin_until_future_complete(future, timeout_sec=10.0)
    names = sorted(future.result().result.names)
    future = client.get_parameters(names)
    sim._spinner.spin_until_future_complete(future, timeout_sec=10.0)
    results = future.result().values
    values = {n: parameter_value_to_python(v) for n, v in zip(names, results, strict=True)}
    # What `ros2 param dump` writes: yaml.dump of the node's parameters.
    path.write_text(yaml.dump({"/lat_planner": {"ros__parameters": values}}))
    loaded = parameter_dict_from_yaml_file(str(path))
    future = client.load_parameter_file(str(path))  # what `ros2 param load` does
    sim._spinner.spin_until_future_complete(future, timeout_sec=10.0)
    own = set(PlannerParameters().as_dict()) | {"qp_solver", "publish_path", "wait_for_accel"}
    answers = dict(zip(names, future.result().results, strict=True))
    failed = {n: r.reason for n, r in answers.items() if n in own and not r.successful}
    return values, loaded, failed


def test_a_dump_of_its_parameters_loads_back_with_rclpys_loader(
    sim: object, tmp_path: Path
) -> None:
    from rclpy.parameter import parameter_value_to_python

    values, loaded, failed = _dump_and_load_back(sim, tmp_path / "dump.yaml")
    assert {n: parameter_value_to_python(loaded[n].value) for n in values} == values
    assert not failed
    assert values["u_max"] >= 1e300  # no bound, as a double that survives the loader
    assert isinstance(loaded["u_max"].value.double_value, float)


def test_a_dump_with_a_speed_schedule_loads_back_too(sim: object, tmp_path: Path) -> None:
    """A node running a schedule dumps double arrays (breakpoints, one weight per
    breakpoint); rclpy's loader reads them back as such and the node takes them."""
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(sim, "/lat_planner")
    before = get_planner_parameters(sim)
    schedule = {
        "speed_breakpoints": [8.0, 14.0, 20.0],
        "w_lateral_offset": [10.0, 15.0, 20.0],
        "w_heading": [2e4, 3e4, 5e4],
    }

    def set_atomically(changes: dict[str, object]) -> None:
        future = client.set_parameters_atomically(
            [Parameter(n, value=v) for n, v in changes.items()]
        )
        sim._spinner.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().result.successful, future.result().result.reason

    set_atomically(schedule)
    try:
        values, loaded, failed = _dump_and_load_back(sim, tmp_path / "dump.yaml")
        for name, value in schedule.items():
            assert values[name] == value
            assert parameter_value_to_python(loaded[name].value) == value
        assert not failed
        assert get_planner_parameters(sim)["speed_breakpoints"] == schedule["speed_breakpoints"]
    finally:
        set_atomically({n: before[n] for n in schedule})
    assert get_planner_parameters(sim)["speed_breakpoints"] == before["speed_breakpoints"]


def test_start_up_settings_cannot_change_while_running(sim: object) -> None:
    result = sim.set_planner_parameters({"qp_solver": "riccati"})
    assert not result.successful and "fixed at start-up" in result.reason


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--ros-args", "-p", "qp_solver:=cplex"], "qp_solver must be one of osqp, riccati"),
        (["--ros-args", "--params-file", "/nonexistent.yaml"], "error"),
        (["--ros-args", "-p", "w_heding:=1.0"], "unknown parameter(s) w_heding (from -p)"),
        (["--ros-args", "-p", "cycle_mode:=fast"], "cycle_mode must be one of lockstep, timer"),
        (["--ros-args", "-p", "max_lane_points:=1"], "max_lane_points"),
        (["--ros-args", "-p", "max_odom_age:=-1.0"], "max_odom_age"),
    ],
)
def test_bad_start_up_is_one_line(args: list[str], message: str, session_domain_id: int) -> None:
    from lat_planner.ros.launch import installed_executable

    result = subprocess.run(
        [str(installed_executable()), *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": str(session_domain_id + 102)},
    )
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.stderr


def test_ros_args_help_prints_usage(session_domain_id: int) -> None:
    from lat_planner.ros.launch import installed_executable

    result = subprocess.run(
        [str(installed_executable()), "--ros-args", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0 and "usage: planner" in result.stdout
    assert "Traceback" not in result.stderr


def test_riccati_solver_gives_the_osqp_plans(
    sim: object, comma_section: object, default_params: Path
) -> None:
    import rclpy
    from lat_planner.ros.launch import start_planner
    from lat_sim.ros import sim_node

    section = comma_section.first_rows(80)
    want = sim.run_section(section, first_retry_s=0.5).trajectories
    process = start_planner(
        default_params, namespace="/riccati", parameters={"qp_solver": "riccati"}
    )
    context = sim_node.init_context()
    try:
        node = sim_node.SimNode(context=context, namespace="/riccati")
        node.wait_for_planner(30.0)
        got = node.run_section(section, first_retry_s=0.5).trajectories
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.close()
    for k in range(want.shape[0]):
        assert_same_plan(got[k], want[k], k)


def test_an_unknown_option_is_one_line() -> None:
    from lat_planner.ros.launch import installed_executable

    result = subprocess.run(
        [str(installed_executable()), "--bogus"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "unrecognized arguments: --bogus" in result.stderr


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGINT"])
def test_the_events_executor_stops_on_a_signal(signal_name: str) -> None:
    import signal
    import time

    from lat_planner.ros.launch import start_planner

    listener = _Listener()
    process = start_planner(namespace="/stopping", extra_args=["--executor", "events"])
    try:
        end = time.monotonic() + 30.0
        while listener.node.count_publishers("/stopping/lat_planner/trajectory") < 1:
            assert process.poll() is None, process.exit_reason()
            assert time.monotonic() < end, "the planner did not come up"
            listener.spin(0.05)
        begin = time.monotonic()
        process.popen.send_signal(getattr(signal, signal_name))
        assert process.popen.wait(10.0) == 0, process.exit_reason()
        assert time.monotonic() - begin < 3.0  # it used to ignore both (PlannerProcess.stop
        # then waited its 10 s for SIGKILL)
    finally:
        process.close()
        listener.close()


def test_the_planned_path_goes_to_a_subscriber(sim: object, comma_section: object) -> None:
    import time

    from lat_planner.ros.topics import stamp_to_ns
    from lat_sim.ros.sim_node import vehicle_inputs
    from nav_msgs.msg import Path

    paths: list[object] = []
    subscription = sim.create_subscription(Path, "/lat_planner/path", paths.append, 50)
    try:
        end = time.monotonic() + 20.0
        while sim.count_publishers("/lat_planner/path") < 1:
            assert time.monotonic() < end, "nobody publishes /lat_planner/path"
            sim.spin_once(0.05)
        for _ in range(10):  # the planner's side of the match too
            sim.spin_once(0.05)
        run = sim.run_section(comma_section, max_steps=12, first_retry_s=0.5)
        for _ in range(10):
            sim.spin_once(0.05)
    finally:
        sim.destroy_subscription(subscription)
    states = run.result.states
    rows = {int(comma_section.geometry.row_stamps[k]): k for k in range(states.shape[0] - 1)}
    got = [p for p in paths if stamp_to_ns(p.header.stamp) in rows]
    assert len(got) >= 8, len(paths)  # the first may go before the planner saw the subscriber
    for path in got:
        k = rows[stamp_to_ns(path.header.stamp)]
        assert path.header.frame_id == "odom"
        assert len(path.poses) == comma_section.horizon_steps + 1
        # tau = 0: the lane estimate's foot moved by the planned d = the vehicle itself
        motion = vehicle_inputs(comma_section, k, states[k])[0]
        start = path.poses[0].pose.position
        assert math.hypot(start.x - motion.x_m, start.y - motion.y_m) < 1e-6


def test_a_speed_schedule_set_live_plans_with_each_steps_speed(
    sim: object, comma_section: object
) -> None:
    """A schedule set in one atomic request: the node's plans equal the core's with the
    same schedule (1e-9); changing breakpoint i's weight leaves every plan bit-identical
    until the first step whose horizon speeds reach into (b_{i-1}, b_{i+1})."""
    from lat_planner.weights import SpeedScheduledCFP
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    breakpoints = [8.0, 12.0, 16.0, 20.0]  # the section speeds up from 8 to 20 m/s
    heading = [2e4, 3e4, 5e4, 8e4]
    steps = 100

    def run_with(w_heading: list[float]) -> object:
        client = AsyncParameterClient(sim, "/lat_planner")
        future = client.set_parameters_atomically(
            [
                Parameter("speed_breakpoints", value=breakpoints),
                Parameter("w_heading", value=w_heading),
                Parameter("w_curvature_rate", value=[1e5, 2e5, 4e5, 8e5]),
            ]
        )
        sim._spinner.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().result.successful, future.result().result.reason
        return sim.run_section(comma_section, max_steps=steps, first_retry_s=0.5)

    first = run_with(heading)
    schedule = PlannerParameters().with_changes(
        {"speed_breakpoints": breakpoints, "w_heading": heading,
         "w_curvature_rate": [1e5, 2e5, 4e5, 8e5]}
    ).cost_function_parameters()  # fmt: skip
    assert isinstance(schedule, SpeedScheduledCFP)
    want = offline_plans(comma_section, first.result.states, schedule)
    for k in range(want.shape[0]):
        assert_same_plan(first.trajectories[k], want[k], k)

    changed = run_with([*heading[:3], 1e6])  # breakpoint i = 3 (20 m/s): speeds above 16
    horizon_speeds = comma_section.v_plan[: steps - 1]
    reaches = (horizon_speeds > breakpoints[2]).any(axis=1)
    first_inside = int(np.argmax(reaches))
    assert 10 < first_inside < steps - 10  # the test sees both kinds of step
    assert np.array_equal(
        first.trajectories[:first_inside], changed.trajectories[:first_inside], equal_nan=True
    )
    assert not np.array_equal(
        first.trajectories[first_inside], changed.trajectories[first_inside], equal_nan=True
    )


@pytest.mark.slow
def test_a_signal_while_the_node_starts_is_a_quiet_stop(session_domain_id: int) -> None:
    """SIGTERM while the node creates its subscriptions: rclpy's handler shuts the
    context down and the rest of the start-up fails; that is a stop (exit 0), not a
    traceback (13 of 30 such starts printed one before). Before rclpy is up (the
    imports), the entry point's handler makes it the same quiet exit 0."""
    import signal
    import time

    from lat_planner.ros.launch import installed_executable

    env = {**os.environ, "ROS_DOMAIN_ID": str(session_domain_id + 102)}
    outcomes = []
    for i in range(24):
        process = subprocess.Popen(
            [str(installed_executable()), "--executor", "events"],
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        time.sleep(0.7 + 0.02 * i)  # across the start-up: before, during and after
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=20)
        outcomes.append((process.returncode, err))
    for code, err in outcomes:
        assert "Traceback" not in err, err
        assert code == 0, err


def test_lifecycle_transitions_through_the_standard_services(
    default_params: Path, comma_section: object
) -> None:
    """autostart:=false waits unconfigured; configure / activate / deactivate / cleanup /
    shutdown through lifecycle_msgs services; it plans only while active."""
    import time

    import rclpy
    from lat_planner.ros.launch import start_planner
    from lat_sim.ros import sim_node
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    process = start_planner(default_params, namespace="/managed", parameters={"autostart": "false"})
    context = sim_node.init_context()
    try:
        node = sim_node.SimNode(context=context, namespace="/managed")
        get_state = node.create_client(GetState, "/managed/lat_planner/get_state")
        change_state = node.create_client(ChangeState, "/managed/lat_planner/change_state")
        assert get_state.wait_for_service(timeout_sec=30.0), process.exit_reason()
        assert change_state.wait_for_service(timeout_sec=30.0)

        def call(client: object, request: object) -> object:
            future = client.call_async(request)  # type: ignore[attr-defined]  # rclpy's untyped objects
            node._spinner.spin_until_future_complete(future, timeout_sec=30.0)
            assert future.done(), "no answer"
            return future.result()

        def state() -> str:
            return call(get_state, GetState.Request()).current_state.label

        def transition(transition_id: int) -> None:
            assert call(
                change_state, ChangeState.Request(transition=Transition(id=transition_id))
            ).success

        assert state() == "unconfigured"
        transition(Transition.TRANSITION_CONFIGURE)
        assert state() == "inactive"
        started = time.monotonic()
        with pytest.raises(sim_node.ReplayError, match=r"active \(it is inactive\)"):
            node.wait_for_planner(1.0)
        assert time.monotonic() - started < 10.0
        transition(Transition.TRANSITION_ACTIVATE)
        assert state() == "active"
        node.wait_for_planner(30.0)
        run = node.run_section(comma_section, max_steps=5, first_retry_s=0.5)
        assert run.trajectories.shape[0] == 4
        transition(Transition.TRANSITION_DEACTIVATE)
        assert state() == "inactive"
        transition(Transition.TRANSITION_CLEANUP)
        assert state() == "unconfigured"
        transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert state() == "finalized"
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.close()
    assert process.poll() in (None, 0), process.exit_reason()
