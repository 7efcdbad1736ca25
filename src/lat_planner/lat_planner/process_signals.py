"""How every executable of the workspace stops on a signal.

SIGINT (Ctrl-C) exits 130 and SIGTERM 143, each with one line on stderr saying what was
kept (the planner node exits 0: a stop is its normal end). SIGINT is Python's
KeyboardInterrupt; SIGTERM raises :class:`TerminatedError` the same way, so one
``except`` catches both and :func:`stop_status` tells them apart.

Every console script enters through :func:`launch`, which sets the SIGINT and SIGTERM
handlers *before* it imports the command's module (numpy, numba, rclpy: the first second of a
run), so a signal at any moment after the interpreter's own start is one line, not a
traceback nor Python's silent default. Imports no ROS, nothing outside the standard
library: it lives in the lowest package so that all three share it.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = [
    "INTERRUPTED_STATUS",
    "TERMINATED_STATUS",
    "StopSignals",
    "TerminatedError",
    "launch",
    "sigterm_raises",
    "stop_status",
]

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


class StopSignals:
    """SIGINT and SIGTERM for a process whose library also stops it by a handler of its
    own: raised (KeyboardInterrupt, :class:`TerminatedError`) until :attr:`quiet` is set,
    then only noted in :attr:`received`. rclpy's C handler shuts the context down and
    then calls the handler it found at install; were that one to raise while an executor
    spins, the exception would land in whatever bytecode runs then, half-making an rclpy
    Task (seen: ``'Task' object has no attribute '_exception'`` at its ``__del__``, 1
    SIGINT in 40). So: :meth:`install` before ``rclpy.init`` (a stop while the node is
    made or configured, numba compiling, raises and is prompt), ``quiet = True`` before
    the spin (a stop is then the context's shutdown alone)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.quiet = False

    def _note(self, signum: int, frame: object) -> None:
        self.received = signum
        if not self.quiet:
            raise KeyboardInterrupt if signum == signal.SIGINT else TerminatedError

    def install(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._note)
            signal.signal(signal.SIGTERM, self._note)
        return self


def _stop_in_chain(err: BaseException) -> BaseException | None:
    """The KeyboardInterrupt or :class:`TerminatedError` behind ``err``, if any. A
    C extension that a signal interrupts while it initialises turns the handler's
    exception into its own (seen: scipy's HiGHS module, ``ImportError: initialization
    failed`` caused by TerminatedError), so the cause chain is searched too."""
    if isinstance(err, SystemExit):  # a command's own line on a stop is already out
        return None
    seen: set[int] = set()
    current: BaseException | None = err
    while current is not None and id(current) not in seen:
        if isinstance(current, (KeyboardInterrupt, TerminatedError)):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _finish_on_signal(code: int) -> None:
    """From now on SIGINT and SIGTERM end the process at once with ``code``: the command
    is done and its outputs are in place, so a signal during the interpreter's teardown
    (numba, Dask and rclpy take up to half a second) must not turn a finished run into
    a silent death by signal."""

    def finish(signum: int, frame: object) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, finish)
        signal.signal(signal.SIGTERM, finish)


def launch(
    target: str, prog: str, *, status_on_stop: int | None = None, executable: bool = False
) -> int:
    """Run ``target`` (``"package.module:function"``, a main taking no arguments) as the
    executable ``prog``, with SIGINT and SIGTERM raising from the first moment on (while
    the module is imported too). A stop that the command's own main did not turn into
    its line ends here as ``PROG: error: interrupted`` or ``... terminated``, 130 or 143
    (``status_on_stop``, the planner's 0, says nothing). ``executable``: the process
    ends after this (a console script), so a signal after ``main`` returned ends it with
    ``main``'s status (:func:`_finish_on_signal`)."""
    module, _, function = target.partition(":")
    stops = StopSignals()
    previous = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    stops.install()
    try:
        loaded = importlib.import_module(module)
        if stops.received is not None:
            # a library's ``except BaseException`` swallowed the stop while it loaded
            # (seen once in a clean-clone CI run, SIGINT during make_dataset's imports)
            raise KeyboardInterrupt if stops.received == signal.SIGINT else TerminatedError
        code = int(getattr(loaded, function)())
    except BaseException as err:
        stop = _stop_in_chain(err)
        if stop is None:  # SystemExit, a fault: as they are
            raise
        if status_on_stop is not None:  # a stop is this one's normal end: no line
            return status_on_stop
        word, status = stop_status(stop)
        sys.stderr.write(f"{prog}: error: {word}\n")  # the form of every other one-line error
        return status
    finally:
        # In process (tests) the handlers come back; a console script keeps raising ones
        # until the finishing ones replace them (no default handler in between).
        if not executable and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, previous[0])
            signal.signal(signal.SIGTERM, previous[1])
    if executable:  # the console script: what follows is the process's exit
        _finish_on_signal(code)
    return code
