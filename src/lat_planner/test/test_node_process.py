"""A node's process under the tool's control (lat_planner.node_process): the ROS
arguments appended, a stop that escalates to the whole process group, its last lines,
and no orphan when the tool itself is killed with SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from lat_planner.node_process import (
    FASTDDS_PROFILES,
    FASTDDS_PROFILES_ENV,
    NodeProcess,
    ros_arguments,
    use_lockstep_profiles,
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purpose
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1][0]
    except OSError:
        return False
    return state != "Z"


def test_the_ros_arguments_put_every_absolute_topic_into_the_namespace() -> None:
    args = ros_arguments("/w3", "tuned.yaml")
    assert args[:3] == ["--ros-args", "-r", "__ns:=/w3"]
    for remap in ("/clock:=clock", "/tf:=tf", "/diagnostics:=diagnostics"):
        assert remap in args
    assert args[-4:] == ["-p", "use_sim_time:=true", "--params-file", "tuned.yaml"]
    assert "--params-file" not in ros_arguments("/w3")


def test_the_lockstep_profiles_are_set_unless_the_user_has_some() -> None:
    assert use_lockstep_profiles({})[FASTDDS_PROFILES_ENV] == str(FASTDDS_PROFILES)
    assert FASTDDS_PROFILES.is_file()
    mine = {FASTDDS_PROFILES_ENV: "/etc/my_profiles.xml"}
    assert use_lockstep_profiles(mine)[FASTDDS_PROFILES_ENV] == "/etc/my_profiles.xml"


STUBBORN = """
import signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)   # a node that ignores Ctrl-C
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
print("child", child.pid, flush=True)
print("some last words", file=sys.stderr, flush=True)
time.sleep(60)
"""


def test_a_stop_escalates_and_takes_the_whole_group() -> None:
    process = NodeProcess([sys.executable, "-c", STUBBORN])
    deadline = time.monotonic() + 20
    while "child" not in process.last_lines() and time.monotonic() < deadline:
        time.sleep(0.05)
    child = int(process.last_lines().split("child ", 1)[1].split()[0])
    assert "some last words" in process.last_lines()
    started = time.monotonic()
    code = process.stop()
    assert code == -signal.SIGTERM  # SIGINT ignored, SIGTERM ended it
    assert time.monotonic() - started < 8
    time.sleep(0.2)
    assert not _alive(child), "the wrapper's child went with its group"
    process.close()


def test_a_command_that_cannot_start_is_named() -> None:
    with pytest.raises(OSError, match="cannot start /no/such/planner"):
        NodeProcess(["/no/such/planner"])


TOOL = """
import sys, time
from lat_planner.node_process import NodeProcess
node = NodeProcess([sys.executable, "-c", "import time; time.sleep(60)"])
print(node.pid, flush=True)
time.sleep(60)
"""


def test_no_orphan_when_the_tool_is_killed_with_sigkill() -> None:
    tool = subprocess.Popen(
        [sys.executable, "-c", TOOL], stdout=subprocess.PIPE, text=True, env=dict(os.environ)
    )
    assert tool.stdout is not None
    node_pid = int(tool.stdout.readline())
    assert _alive(node_pid)
    tool.kill()
    tool.wait(10)
    deadline = time.monotonic() + 5
    while _alive(node_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(node_pid), "the node died with the tool (PR_SET_PDEATHSIG)"
