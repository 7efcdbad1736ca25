"""SIGINT and SIGTERM end every installed executable in one line, at any moment.

Early: 0.3 s after the start, while the command's module is still being imported
(numpy, numba, rclpy take about a second): :func:`lat_planner.process_signals.launch`
catches it and says ``PROG: error: interrupted|terminated`` (the planner exits 0,
silently). Late: once
the command is at work, its own line (what it kept) and 130 or 143. Each within 2 s of
the signal, with no traceback, and nothing under the output's name.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"

# every console script of the three setup.py files
EXECUTABLES = {
    "planner": "lat_planner",
    "lat_sim": "lat_sim",
    "evaluate": "lat_sim",
    "make_bag": "lat_sim",
    "make_dataset": "lat_sim",
    "play": "lat_sim",
    "prepare": "lat_sim",
    "replay": "lat_sim",
    "sim": "lat_sim",
    "synthesize": "lat_sim",
    "tune": "lat_tuner",
    "experiment": "lat_tuner",
    "neutral": "lat_tuner",
    "bench": "lat_tuner",
}
SIGNALS = {
    "SIGINT": (signal.SIGINT, 130, "interrupted"),
    "SIGTERM": (signal.SIGTERM, 143, "terminated"),
}

pytestmark = pytest.mark.slow


def _executable(name: str) -> Path:
    path = INSTALL / EXECUTABLES[name] / "lib" / EXECUTABLES[name] / name
    if not path.exists():
        pytest.skip(f"{path} not installed (make build)")
    return path


def _prog(name: str) -> str:
    """The name a command gives itself in its lines (``lat_sim prepare``)."""
    package = EXECUTABLES[name]
    return name if name in ("planner", "lat_sim") else f"{package} {name}"


def _signalled(
    command: list[str], signum: int, after_s: float, domain_id: int
) -> tuple[int, str, float]:
    """Start ``command``, send ``signum`` ``after_s`` later (it must still run then);
    the exit status, stderr and the seconds from the signal to the exit."""
    env = {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT
    )
    try:
        time.sleep(after_s)
        assert process.poll() is None, f"{command[0]} ended before the signal"
        process.send_signal(signum)
        sent = time.monotonic()
        _, stderr = process.communicate(timeout=15)
        return process.returncode, stderr, time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.parametrize("signal_name", list(SIGNALS))
@pytest.mark.parametrize("name", list(EXECUTABLES))
def test_a_signal_during_the_imports_is_one_line(
    name: str, signal_name: str, session_domain_id: int, tmp_path: Path
) -> None:
    signum, code, word = SIGNALS[signal_name]
    command = [str(_executable(name)), "--help"]  # --help: it would end by itself, later
    if name == "lat_sim":  # the dispatcher imports its command's module
        command[1:1] = ["prepare"]
    if name == "play":  # its --help is quick: it imports rclpy only for a bag
        command[1:] = [str(ROOT / "bags" / "comma2k19_example1")]
    status, stderr, waited = _signalled(command, signum, 0.3, session_domain_id)
    if name == "planner":  # a stop is its normal end
        assert (status, stderr) == (0, "")
    else:
        assert (status, stderr) == (code, f"{_prog(name)}: error: {word}\n")
    assert waited < 2.0


SET_A = "1,1,1,1,1"


def _late_commands(out: Path) -> dict[str, tuple[list[str], str]]:
    """Commands busy for more than 3 s, and the start of their own line on a stop."""
    bags = str(ROOT / "bags")
    return {
        "make_bag": (
            ["synthetic", "--duration", "30000", "-o", str(out)],
            f"{out} was not written",
        ),
        "synthesize": (["--count", "3000", "-o", str(out)], f"{out} is as it was"),
        "make_dataset": (["-o", str(out)], f"nothing kept in {out}"),
        "neutral": (["--data", bags, "--probes", "all"], ""),
        "experiment": (
            ["--data", bags, "--sets", "A", "--out", str(out), "--maxiter", "200"],
            "continue with --resume",
        ),
        "replay": ([str(ROOT / "bags" / "comma2k19_example1"), "--dcfp", SET_A], ""),
    }


@pytest.mark.ros
@pytest.mark.parametrize("signal_name", list(SIGNALS))
@pytest.mark.parametrize(
    "name", ["make_bag", "synthesize", "make_dataset", "neutral", "experiment", "replay"]
)
def test_a_signal_at_work_is_the_commands_own_line(
    name: str, signal_name: str, session_domain_id: int, tmp_path: Path
) -> None:
    signum, code, word = SIGNALS[signal_name]
    out = tmp_path / "out"
    arguments, kept = _late_commands(out)[name]
    command = [str(_executable(name)), *arguments]
    if name == "replay":  # waits for a planner that never comes, in a namespace of its own
        command += ["--connect-timeout", "60", "--ros-args", "-r", f"__ns:=/sig_{signal_name}"]
    status, stderr, waited = _signalled(command, signum, 3.5, session_domain_id)
    assert status == code, stderr
    assert stderr.startswith(f"{_prog(name)}: error: {word}") and stderr.count("\n") == 1, stderr
    assert kept in stderr and "Traceback" not in stderr
    assert waited < 2.0
    if name != "experiment":  # experiment keeps its checkpoint under --out, by design
        assert not out.exists()
