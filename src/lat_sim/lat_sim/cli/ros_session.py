"""The life of the node behind a ROS command (``lat_sim replay``, ``sim``, ``play``).

One place for what both do around their work: a fresh rclpy context with the
command's ROS arguments, the node, its recording written on success (whole or not at
all: into a staging folder beside ``--record`` that takes its place once complete,
under a lock; ``--record`` is probed by a write before the node starts; a SIGINT or
SIGTERM writes the steps done so far, as a whole bag), and every
way out as one line on stderr (the project's errors exit 1, Ctrl-C exits 130, SIGTERM
143), with the node destroyed and the context shut down whatever happens.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from lat_planner.process_signals import TerminatedError, sigterm_raises, stop_status

from lat_sim.cli.arguments import fail
from lat_sim.errors import SimError
from lat_sim.output_files import folder_lock, probe_output, staged_folder


@contextmanager
def ros_session(
    prog: str, ros_argv: Sequence[str], make_node: Callable[[Any], Any], record: Path | None
) -> Iterator[Any]:
    """``with ros_session(...) as node:`` the node made by ``make_node(context)``; its
    recorder (if any) is written to ``record`` when the body succeeds."""
    import rclpy

    from lat_sim.ros import sim_node

    context = None
    kept = ""  # what a stop kept, for its line
    with sigterm_raises():
        try:
            if record is not None:
                probe_output(record)  # a full disk or no permission: said before the replay
            context = sim_node.init_context(ros_argv)
            node = make_node(context)
            try:
                try:
                    yield node
                except (KeyboardInterrupt, TerminatedError):
                    # a stop keeps the steps done so far, as a whole bag (a second signal
                    # while it is written leaves none)
                    kept = _write_recording(prog, node.recorder, record)
                    raise
                _write_recording(prog, node.recorder, record)
            finally:
                node.destroy_node()
        except SimError as err:
            fail(prog, str(err))
        except (KeyboardInterrupt, TerminatedError) as stop:
            word, status = stop_status(stop)
            fail(prog, word + kept, status)
        finally:
            if context is not None:
                rclpy.try_shutdown(context=context)


def _write_recording(prog: str, recorder: Any, record: Path | None) -> str:
    """Write what ``recorder`` holds to ``record`` (staged, under the lock), if both are
    there; the clause for a stop's line (``"; 812 messages (40.1 s) recorded in X"``)."""
    if recorder is None or record is None:
        return ""
    if not recorder.messages:  # stopped before the first step: no empty bag
        return f"; nothing recorded, {record} not written"
    with folder_lock(record, prog), staged_folder(record, make=False) as staging:
        recorder.write(staging.path)
        staging.commit()
    stamps = [stamp_ns for _, stamp_ns, _ in recorder.messages]
    span_s = (max(stamps) - min(stamps)) / 1e9
    return f"; {len(stamps)} messages ({span_s:.1f} s) recorded in {record}"
