"""How the executables stop on a signal: SIGINT (Ctrl-C) exits 130, SIGTERM 143, each
with one line on stderr and what was kept. SIGINT is Python's KeyboardInterrupt;
:func:`sigterm_raises` makes SIGTERM raise :class:`TerminatedError` the same way, so
one ``except`` tells both apart (:func:`stop_status`). Imports no ROS."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

INTERRUPTED_STATUS = 130  # 128 + SIGINT
TERMINATED_STATUS = 143  # 128 + SIGTERM


class TerminatedError(BaseException):
    """SIGTERM arrived (a BaseException, like KeyboardInterrupt: no ``except Exception``
    on the way out swallows it)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise TerminatedError


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """Inside, SIGTERM raises :class:`TerminatedError` in the main thread (elsewhere a
    signal handler cannot be set: nothing changes); the previous handler comes back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def stop_status(stop: BaseException) -> tuple[str, int]:
    """The word and exit status of a stop: ("terminated", 143) or ("interrupted", 130)."""
    if isinstance(stop, TerminatedError):
        return "terminated", TERMINATED_STATUS
    return "interrupted", INTERRUPTED_STATUS
