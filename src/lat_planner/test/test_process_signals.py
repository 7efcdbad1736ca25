"""lat_planner.process_signals: how a stop becomes one line and an exit status."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest
from lat_planner.process_signals import (
    StopSignals,
    TerminatedError,
    launch,
    sigterm_raises,
    stop_status,
)

COMMANDS = """
from lat_planner.process_signals import TerminatedError

def interrupted():
    raise KeyboardInterrupt

def terminated_inside_an_import():  # what a C extension makes of it while it loads
    try:
        raise TerminatedError
    except TerminatedError as err:
        raise ImportError("initialization failed") from err

def fault():
    raise ValueError("a fault is not a stop")

def bad_argument():
    raise SystemExit(2)

def done():
    return 0

def stopped_with_its_own_line():  # a command's except clause: its line, then its exit
    try:
        raise TerminatedError
    except TerminatedError:
        import sys
        sys.stderr.write("x: error: terminated; what was kept\\n")
        raise SystemExit(143)
"""


SWALLOWING_IMPORT = """
import signal

try:  # a library that catches everything while it loads
    signal.raise_signal(signal.SIGINT)
except BaseException:
    pass

def main():
    return 0
"""


@pytest.fixture
def commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "signal_commands.py").write_text(COMMANDS)
    (tmp_path / "swallowing_import.py").write_text(SWALLOWING_IMPORT)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "signal_commands"


def test_a_stop_is_one_line_and_its_status(commands: str, capsys: pytest.CaptureFixture) -> None:
    assert launch(f"{commands}:interrupted", "lat_sim prepare") == 130
    assert capsys.readouterr().err == "lat_sim prepare: error: interrupted\n"
    assert launch(f"{commands}:terminated_inside_an_import", "lat_tuner tune") == 143
    assert capsys.readouterr().err == "lat_tuner tune: error: terminated\n"


def test_a_commands_own_stop_line_is_the_only_one(
    commands: str, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        launch(f"{commands}:stopped_with_its_own_line", "x")
    assert exit_info.value.code == 143
    assert capsys.readouterr().err == "x: error: terminated; what was kept\n"


def test_a_stop_swallowed_by_an_import_still_stops(
    commands: str, capsys: pytest.CaptureFixture
) -> None:
    before = signal.getsignal(signal.SIGINT)
    assert launch("swallowing_import:main", "lat_sim make_dataset") == 130
    assert capsys.readouterr().err == "lat_sim make_dataset: error: interrupted\n"
    assert signal.getsignal(signal.SIGINT) is before  # in process: the handlers come back


def test_the_planner_stops_silently_with_0(commands: str, capsys: pytest.CaptureFixture) -> None:
    assert launch(f"{commands}:interrupted", "planner", status_on_stop=0) == 0
    assert capsys.readouterr().err == ""


def test_faults_and_exits_pass_through(commands: str) -> None:
    with pytest.raises(ValueError, match="not a stop"):
        launch(f"{commands}:fault", "x")
    with pytest.raises(SystemExit) as exit_info:
        launch(f"{commands}:bad_argument", "x")
    assert exit_info.value.code == 2
    assert launch(f"{commands}:done", "x") == 0


def test_sigterm_raises_inside_and_the_old_handler_comes_back() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with sigterm_raises(), pytest.raises(TerminatedError):
        signal.raise_signal(signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is before
    assert stop_status(TerminatedError()) == ("terminated", 143)
    assert stop_status(KeyboardInterrupt()) == ("interrupted", 130)


def test_stop_signals_raise_until_quiet_then_only_note() -> None:
    saved = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        stops = StopSignals().install()
        with pytest.raises(TerminatedError):
            signal.raise_signal(signal.SIGTERM)
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
        stops.quiet = True
        signal.raise_signal(signal.SIGTERM)  # noted, nothing raised
        assert stops.received == signal.SIGTERM
    finally:
        signal.signal(signal.SIGINT, saved[0])
        signal.signal(signal.SIGTERM, saved[1])


TEARDOWN = """
import sys, time
from lat_planner.process_signals import launch
code = launch("signal_commands:done", "x", executable=True)
print("done", flush=True)
time.sleep(30)  # the interpreter's teardown, made long
sys.exit(code + 5)
"""


def test_a_signal_after_the_work_ends_it_with_the_works_status(commands: str) -> None:
    """Signalled after main returned (outputs in place), the process exits at once with
    main's status: not a silent death by signal, not the teardown's own code."""
    import os
    import subprocess
    import time

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    process = subprocess.Popen(
        [sys.executable, "-c", TEARDOWN], stdout=subprocess.PIPE, text=True, env=env
    )
    assert process.stdout is not None and process.stdout.readline() == "done\n"
    sent = time.monotonic()
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=10) == 0
    assert time.monotonic() - sent < 2.0
