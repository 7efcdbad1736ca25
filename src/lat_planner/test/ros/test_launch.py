"""Starting and stopping the installed planner (lat_planner.ros.launch): the
``ros2 run`` path, the command line, a namespace, DDS kept on loopback, stderr in
a file (read by exit_reason), stop that always reaps."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from lat_planner.errors import PlannerError
from lat_planner.planner_parameters import PlannerParameters, parameters_yaml

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def launch():
    from lat_planner.ros import launch

    return launch


def test_installed_executable_is_where_ros2_run_looks(launch) -> None:
    from ament_index_python.packages import get_package_prefix

    path = launch.installed_executable()
    assert path == Path(get_package_prefix("lat_planner")) / "lib" / "lat_planner" / "planner"
    assert path.is_file()
    with pytest.raises(PlannerError, match="no_such_package is not in the ament index"):
        launch.installed_executable("no_such_package")


def test_command_line_holds_namespace_params_overrides_and_ros_args(launch) -> None:
    command = launch.planner_command(
        "p.yaml", "/car1", {"decay": "0.9"}, ros_args=["--log-level", "warn"]
    )
    assert command == [
        str(launch.installed_executable()),
        "--ros-args",
        "-r",
        "__ns:=/car1",
        "--params-file",
        "p.yaml",
        "-p",
        "decay:=0.9",
        "--log-level",
        "warn",
    ]
    assert launch.planner_command() == [str(launch.installed_executable()), "--ros-args"]


def test_bad_params_file_exits_2_and_its_reason_is_in_the_stderr_file(
    launch, tmp_path: Path, session_domain_id: int
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(parameters_yaml(PlannerParameters()).replace("decay: 1.0", "decay: 0.0"))
    with launch.start_planner(bad, domain_id=session_domain_id + 104) as process:
        assert process.popen.stderr is None  # a file, not a pipe nobody reads
        assert process.popen.wait(60) == 2
        assert process.poll() == 2
        reason = process.exit_reason()
        assert reason.startswith("planner: error: ") and "decay out of range" in reason
        assert "\n" not in reason
        assert len(process.exit_reason(limit=10)) == 10
        process.stop()  # stopping an ended process is harmless


def test_namespaced_planner_on_its_own_domain_starts_and_stops(
    launch, default_params: Path, session_domain_id: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rclpy

    domain = session_domain_id + 105
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")  # the child must not inherit it
    process = launch.start_planner(
        default_params,
        namespace="/car7",
        domain_id=domain,
        extra_args=["--executor", "single_threaded"],
    )
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        assert process.command[1:3] == ["--executor", "single_threaded"]
        environ = Path(f"/proc/{process.pid}/environ").read_bytes().split(b"\0")
        assert b"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in environ
        assert f"ROS_DOMAIN_ID={domain}".encode() in environ
        node = rclpy.create_node("launch_check", context=context)
        deadline = time.monotonic() + 30
        while ("lat_planner", "/car7") not in node.get_node_names_and_namespaces():
            assert process.poll() is None, process.exit_reason()
            assert time.monotonic() < deadline, "no /car7/lat_planner within 30 s"
            time.sleep(0.1)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.close()
    assert process.poll() is not None  # stopped and reaped
