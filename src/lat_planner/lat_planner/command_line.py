"""What every executable of the workspace shares on its command line (design section 7);
no ROS: argument errors, failures and warnings as one line on stderr.

The planner is the lowest floor, so the one definition lives here and lat_sim's and
lat_tuner's commands import it (:mod:`lat_sim.cli.arguments` adds their value types).
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn


def one_line(message: object) -> str:
    """``message`` with every run of white space (new lines included) one space."""
    return " ".join(str(message).split())


class OneLineArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are a single line on stderr, exit status 2."""

    def error(self, message: str) -> NoReturn:
        if message.endswith("expected one argument"):  # argparse took "-1,2" for an option
            message += " (a value that starts with '-' goes as --option=VALUE)"
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def write_error(prog: str, message: object) -> None:
    """Print ``prog: error: message`` as one line on stderr."""
    sys.stderr.write(f"{prog}: error: {one_line(message)}\n")


def fail(prog: str, message: object, status: int = 1) -> NoReturn:
    """Print ``prog: error: message`` as one line on stderr and exit."""
    write_error(prog, message)
    raise SystemExit(status)


def fail_lines(prog: str, messages: list[str], status: int = 1) -> NoReturn:
    """Several problems found at once (a spec's keys): one ``prog: error:`` line each."""
    for message in messages:
        write_error(prog, message)
    raise SystemExit(status)


def warn(prog: str, message: object) -> None:
    """Print ``prog: warning: message`` as one line on stderr (the run goes on)."""
    sys.stderr.write(f"{prog}: warning: {one_line(message)}\n")
