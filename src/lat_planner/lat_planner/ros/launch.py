"""Starting and stopping planner node processes: the one helper every caller uses.

The goldens, the replay benchmark, the tuner's ros backend and the tests all
run the *installed* planner (where ``ros2 run lat_planner planner`` finds it),
so each of them exercises exactly what a user starts. DDS is kept on this
machine: the child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` whatever
the caller's environment says.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

from lat_planner.errors import PlannerError
from lat_planner.node_process import log_tail

PACKAGE = "lat_planner"
EXECUTABLE = "planner"
STOP_TIMEOUT_S = 10.0


def installed_executable(package: str = PACKAGE, name: str = EXECUTABLE) -> Path:
    """``<prefix>/lib/<package>/<name>``, the path ``ros2 run <package> <name>`` runs
    (prefix from the ament index)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as err:
        raise PlannerError(
            f"{package} is not in the ament index: run `make setup` and `. install/setup.sh`"
        ) from err
    return Path(prefix) / "lib" / package / name


def planner_command(
    params_file: str | Path | None = None,
    namespace: str | None = None,
    parameters: Mapping[str, str] | None = None,
    ros_args: Sequence[str] = (),
) -> list[str]:
    """The command line of one planner node: a params file, a namespace
    (``__ns``), ``-p name:=value`` overrides and any further ROS arguments."""
    command = [str(installed_executable()), "--ros-args"]
    if namespace:
        command += ["-r", f"__ns:={namespace}"]
    if params_file is not None:
        command += ["--params-file", str(params_file)]
    for name, value in (parameters or {}).items():
        command += ["-p", f"{name}:={value}"]
    return command + list(ros_args)


class PlannerProcess:
    """A started planner node. Its stderr goes to an unnamed temporary file, not a
    pipe: a pipe nobody reads fills up after 64 KiB of log lines and blocks the node."""

    def __init__(self, command: Sequence[str], env: Mapping[str, str]) -> None:
        self.command = list(command)
        self._log = tempfile.TemporaryFile()
        self.popen = subprocess.Popen(
            self.command, env=dict(env), stdout=subprocess.DEVNULL, stderr=self._log
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        """The exit code, or None while it runs."""
        return self.popen.poll()

    def exit_reason(self, limit: int = 500) -> str:
        """The last ``limit`` characters of what the node wrote to stderr, on one line."""
        return log_tail(self._log, limit)

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> None:
        """SIGTERM, then SIGKILL if it does not end within ``timeout_s``; always reaped."""
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout_s)

    def close(self) -> None:
        self.stop()
        self._log.close()

    def __enter__(self) -> PlannerProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_planner(
    params_file: str | Path | None = None,
    *,
    namespace: str | None = None,
    parameters: Mapping[str, str] | None = None,
    ros_args: Sequence[str] = (),
    domain_id: int | None = None,
    extra_args: Sequence[str] = (),
) -> PlannerProcess:
    """Start the installed planner node (``extra_args`` go before ``--ros-args``: the
    node's own options, e.g. ``--executor events``)."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    command = planner_command(params_file, namespace, parameters, ros_args)
    command[1:1] = list(extra_args)
    return PlannerProcess(command, env)
