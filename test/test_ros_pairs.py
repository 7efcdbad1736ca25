"""The tuner's ros backend (lat_tuner.backends.ros_pairs; its test lives here,
with the other tests that start nodes): the same cost as in process (design
section 5, "ROS == offline", 1e-3 relative in J); pairs in namespaces; the tuned
parameter file loads into a planner with exactly its values."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from lat_planner.weights import CostFunctionParameters
from lat_tuner.backends.base import InProcessBackend
from lat_tuner.paper_sets import paper_dcfp
from lat_tuner.report import write_params_file
from lat_tuner.search.problem import cfp_rows

pytestmark = pytest.mark.ros


BAGS = Path(__file__).resolve().parents[1] / "bags"
SET_A = "14.9,3.38e4,1.61e6,2.34e5,8.46e3"


@pytest.fixture(scope="module")
def sections() -> list:
    """Two short sections of real bags, prepared with their geometry (a ROS replay
    publishes odometry and lane models)."""
    from lat_sim.data.inputs import load_drive_sections

    bags = [BAGS / "comma2k19_example1", BAGS / "synthetic_highway"]
    return [load_drive_sections([bag])[0].first_rows(60) for bag in bags]


def test_ros_backend_with_two_pairs_equals_in_process(sections: list) -> None:
    from lat_tuner.backends.ros_pairs import RosBackend

    dcfp = paper_dcfp("E")
    rng = np.random.default_rng(1)
    population = np.column_stack([rng.uniform(-2, 5, (4, 4)), rng.uniform(0.6, 1, 4)])
    rows = cfp_rows(population)
    expected = InProcessBackend(sections, dcfp).costs(rows)
    backend = RosBackend(sections, dcfp, workers=2)
    try:
        # Two pairs really run: two planner processes, each in its own namespace.
        assert len(backend.sessions) == 2
        processes = [s.replay.process for s in backend.sessions]
        assert len({process.pid for process in processes}) == 2
        names = [s.node_name for s in backend.sessions]
        assert len(set(names)) == 2 and all(n.endswith("/lat_planner") for n in names)
        assert [n.split("/")[1].rsplit("_", 1)[-1] for n in names] == ["w0", "w1"]
        got = backend.costs(rows)
        assert all(s.replay.process.poll() is None for s in backend.sessions)
    finally:
        backend.close()
    # ROS == offline (1e-3 relative in J); measured here: about 1e-4 (the planner's
    # geometric projection against the precomputed delta_d).
    np.testing.assert_allclose(got, expected, rtol=1e-3)


def test_ros_backend_leaves_the_settled_rows_out_of_j_as_in_process(sections: list) -> None:
    from lat_tuner.backends.ros_pairs import RosBackend

    dcfp = paper_dcfp("E")
    rows = cfp_rows(np.array([[1.0, 3.0, 4.0, 2.0, 0.9]]))
    expected = InProcessBackend(sections, dcfp, 1.0).costs(rows)
    backend = RosBackend(sections, dcfp, workers=1, settle_s=1.0)
    try:
        got = backend.costs(rows)
    finally:
        backend.close()
    np.testing.assert_allclose(got, expected, rtol=1e-3)
    assert np.all(expected < InProcessBackend(sections, dcfp).costs(rows))


def test_ctrl_c_stops_a_ros_evaluation_within_two_seconds(sections: list) -> None:
    import os
    import signal
    import threading

    from lat_tuner.backends.ros_pairs import RosBackend

    dcfp = paper_dcfp("A")
    rows = cfp_rows(np.tile([1.0, 4.0, 6.0, 5.0, 1.0], (8, 1)))
    backend = RosBackend(sections, dcfp, workers=2)
    # A shell without job control starts background jobs with SIGINT ignored (nohup,
    # `cmd &` in a script): give this process the handler a terminal's Ctrl-C meets.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))  # Ctrl-C
        timer.start()
        started = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            backend.costs(rows)  # 8 candidates: many seconds of replays
        stopped = time.monotonic() - started
        assert all(s.replay.process.poll() is None for s in backend.sessions)
    finally:
        signal.signal(signal.SIGINT, previous)
        backend.close()
    assert stopped < 1.0 + 2.0, f"stopped {stopped - 1.0:.2f} s after Ctrl-C"


def test_sections_without_geometry_are_refused_in_one_line() -> None:
    from lat_sim.data.synthetic import random_sections
    from lat_tuner.backends.ros_pairs import RosBackend
    from lat_tuner.errors import TunerError

    with pytest.raises(TunerError, match=r"cannot replay this data: .* has no geometry"):
        RosBackend(random_sections(21, 1, duration_s=(6.0, 6.0)), paper_dcfp("A"))


def test_tune_cli_with_the_ros_backend_stops_on_ctrl_c_with_the_resume_message(
    sections: list, tmp_path: Path
) -> None:
    import signal
    import subprocess

    from lat_planner.ros.launch import installed_executable
    from lat_sim.closed_loop.section import save_section

    data = tmp_path / "data"
    for i, section in enumerate(sections):  # short sections: a generation takes seconds
        save_section(section, data / f"s{i}.npz")
    out = tmp_path / "tune"
    command = [str(installed_executable("lat_tuner", "tune")), "--data", str(data)]
    command += ["--dcfp", "A", "--seed", "1", "--out", str(out), "--backend", "ros"]
    command += ["--workers", "2", "--maxiter", "50", "--popsize", "4", "--test-fraction", "0.5"]
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # Children inherit an ignored SIGINT (a background job of a shell without job
        # control): give tune the disposition a terminal's Ctrl-C meets.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "checkpoint.npz").exists():  # tuning over ROS has begun
            assert process.poll() is None, process.communicate()[1]
            assert time.monotonic() < deadline
            time.sleep(0.2)
        process.send_signal(signal.SIGINT)
        interrupted = time.monotonic()
        _, stderr = process.communicate(timeout=30)
        took = time.monotonic() - interrupted
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode != 0
    assert "interrupted" in stderr and "--resume" in stderr and "Traceback" not in stderr
    # Stopped within 2 s, then the planners are torn down (at most 3 s, SIGKILL after).
    assert took < 2.0 + 3.0, f"{took:.2f} s from Ctrl-C to exit"


@pytest.mark.parametrize("scheduled", [False, True], ids=["tuned.yaml", "tuned_scheduled.yaml"])
def test_tuned_yaml_loads_into_a_planner_with_those_values(
    sections: list, tmp_path: Path, scheduled: bool
) -> None:
    import rclpy
    from lat_planner.ros.launch import start_planner
    from lat_planner.weights import SpeedScheduledCFP
    from lat_sim.ros.sim_node import init_context
    from rclpy.parameter_client import AsyncParameterClient

    cfp = CostFunctionParameters(17.5, 7678.25, 1.7165e7, 11.33, 8460.0, decay=0.9523)
    if scheduled:  # what tune --speed-bands writes: a schedule started with a params file
        cfp = SpeedScheduledCFP(
            (11.1, 16.7, 22.2),
            (17.5, 30.0, 12.0),
            (7678.25, 9000.0, 5000.5),
            (1.7165e7, 1e7, 2e7),
            (11.33, 20.0, 5.5),
            8460.0,
            0.9523,
        )
    path = tmp_path / "tuned.yaml"
    write_params_file(path, cfp, sections)
    wanted = yaml.safe_load(path.read_text())["/**/lat_planner"]["ros__parameters"]
    process = start_planner(path, namespace="/yaml_check")
    context = init_context()
    node = rclpy.create_node("yaml_checker", context=context)
    try:
        client = AsyncParameterClient(node, "/yaml_check/lat_planner")
        assert client.wait_for_services(timeout_sec=20.0), "planner did not start"
        future = client.get_parameters(list(wanted))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        values = future.result().values
        from lat_planner.planner_parameters import bound_value
        from rclpy.parameter import parameter_value_to_python

        got = {
            name: parameter_value_to_python(value)
            for name, value in zip(wanted, values, strict=True)
        }
        for name, value in got.items():  # double arrays come as array.array
            if not isinstance(value, int | float | str | bool):
                got[name] = list(value)

        got["u_min"], got["u_max"] = bound_value(got["u_min"]), bound_value(got["u_max"])
        assert got == wanted
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        process.close()


@pytest.mark.slow
def test_tune_validate_ros_replays_the_tuned_planner_through_a_node(
    sections: list, tmp_path: Path
) -> None:
    import json
    import subprocess

    from lat_planner.ros.launch import installed_executable
    from lat_sim.closed_loop.section import save_section

    data = tmp_path / "data"
    for i, section in enumerate(sections):
        save_section(section, data / f"s{i}.npz")
    out = tmp_path / "tune"
    command = [str(installed_executable("lat_tuner", "tune")), "--data", str(data)]
    command += ["--dcfp", "A", "--seed", "1", "--out", str(out), "--maxiter", "2"]
    command += ["--popsize", "2", "--test-fraction", "0.5", "--quiet", "--no-plots"]
    result = subprocess.run(
        [*command, "--validate-ros"], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    validation = json.loads((out / "report.json").read_text())["ros_validation"]
    # a namespace of its own: this run's (pid), this start's and the worker's
    node = validation["node"]
    assert validation["sections"] == 1 and re.fullmatch(r"/lat_tuning_\d+_\d+_w0/lat_planner", node)
    assert validation["relative_difference"] <= 1e-3
    assert f"planner node {node}: J =" in result.stdout
