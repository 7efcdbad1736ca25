"""A node's process under the tool's control (design section 11); no ROS. Used by the
generic lock-step replay (lat_sim.ros.planner_session); its log tail also by
:mod:`lat_planner.ros.launch`.

* Started from the spec's ``command`` with ``--ros-args`` appended: the worker's
  namespace, the absolute topics a node uses (``/clock``, ``/tf``, ``/tf_static``,
  ``/diagnostics``, ``/parameter_events``, ``/rosout``) remapped into it, so that
  workers never see each other's topics or drive each other's clocks, sim time on, and
  ``--params-file`` where given.
* In a process group of its own (a ``ros2 run`` or shell wrapper and its child stop
  together), with the kernel told to kill it when the tool dies (``PR_SET_PDEATHSIG``:
  a ``kill -9`` of the tool leaves no orphaned node).
* Stopped by SIGINT, then SIGTERM, then SIGKILL of its group; always reaped.
* Its stderr and stdout go to an unnamed temporary file (a pipe nobody reads blocks
  the node after 64 KiB): the last lines name why it failed to start or died.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

REMAPPED_ABSOLUTE_TOPICS = (
    "/clock",
    "/tf",
    "/tf_static",
    "/diagnostics",
    "/parameter_events",
    "/rosout",
)
# Fast DDS profiles of the lock-step replay (its writers' heartbeat, its readers' reply;
# the file lat_planner.ros.runtime sets for every process of ours): given to the node
# too, unless the user set a profile file already.
FASTDDS_PROFILES = Path(__file__).parent / "ros" / "fastdds_lockstep.xml"
FASTDDS_PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
STOP_STEPS = ((signal.SIGINT, 3.0), (signal.SIGTERM, 2.0), (signal.SIGKILL, 5.0))
_PR_SET_PDEATHSIG = 1


def ros_arguments(namespace: str, params_file: str | Path | None = None) -> list[str]:
    """What the tool appends to a spec's command (module docstring)."""
    args = ["--ros-args", "-r", f"__ns:={namespace}"]
    for topic in REMAPPED_ABSOLUTE_TOPICS:
        args += ["-r", f"{topic}:={topic[1:]}"]  # relative: into the namespace
    args += ["-p", "use_sim_time:=true"]
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    return args


def use_lockstep_profiles(env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's) with the lock-step Fast DDS profiles, unless a
    profile file is set already; call before this process's first rclpy context."""
    target = os.environ if env is None else env
    target.setdefault(FASTDDS_PROFILES_ENV, str(FASTDDS_PROFILES))
    return dict(target)


def log_tail(log: IO[bytes], limit: int) -> str:
    """The last ``limit`` characters of a process's log file, on one line ("" once closed)."""
    if log.closed:
        return ""
    log.flush()
    log.seek(0, os.SEEK_END)
    size = log.tell()
    log.seek(max(0, size - 4 * limit))
    text = log.read().decode(errors="replace")
    return " ".join(text.split())[-limit:]


def _die_with_parent() -> None:  # runs in the child between fork and exec
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


class NodeProcess:
    """One started node process (module docstring)."""

    def __init__(self, command: Sequence[str], env: Mapping[str, str] | None = None) -> None:
        self.command = list(command)
        self._log = tempfile.TemporaryFile()
        environment = dict(os.environ if env is None else env)
        environment["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # DDS stays here
        environment.setdefault("PYTHONUNBUFFERED", "1")  # its last lines reach the log
        use_lockstep_profiles(environment)
        try:
            self.popen = subprocess.Popen(
                self.command,
                env=environment,
                stdin=subprocess.DEVNULL,
                stdout=self._log,
                stderr=subprocess.STDOUT,
                process_group=0,
                preexec_fn=_die_with_parent,
            )
        except OSError as err:
            self._log.close()
            raise OSError(f"cannot start {' '.join(self.command)}: {err.strerror or err}") from err

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        """The exit code, or None while it runs."""
        return self.popen.poll()

    def last_lines(self, limit: int = 400) -> str:
        """The end of what the node wrote (``limit`` characters), on one line."""
        return log_tail(self._log, limit)

    def stop(self) -> int | None:
        """SIGINT, SIGTERM, SIGKILL of its group, each after the one before had its time;
        the exit code."""
        for signum, wait_s in STOP_STEPS:
            if self.popen.poll() is not None:
                break
            try:
                os.killpg(self.popen.pid, signum)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(wait_s)
            except subprocess.TimeoutExpired:
                continue
        try:  # the group's other members (a wrapper's children), if any are left
            os.killpg(self.popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        return self.popen.wait()

    def close(self) -> None:
        self.stop()
        self._log.close()

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
