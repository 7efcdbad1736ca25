"""The life of the node behind a ROS command (``lat_sim replay``, ``sim``, ``play``).

One place for what both do around their work: a fresh rclpy context with the
command's ROS arguments, the node, its recording written on success (whole or not at
all: into a staging folder beside ``--record`` that takes its place once complete,
under a lock; ``--record`` is probed by a write before the node starts), and every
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
    with sigterm_raises():
        try:
            if record is not None:
                probe_output(record)  # a full disk or no permission: said before the replay
            context = sim_node.init_context(ros_argv)
            node = make_node(context)
            try:
                yield node
                if node.recorder is not None and record is not None:
                    with folder_lock(record, prog), staged_folder(record, make=False) as staging:
                        node.recorder.write(staging.path)
                        staging.commit()
            finally:
                node.destroy_node()
        except SimError as err:
            fail(prog, str(err))
        except (KeyboardInterrupt, TerminatedError) as stop:
            word, status = stop_status(stop)
            fail(prog, word, status)
        finally:
            if context is not None:
                rclpy.try_shutdown(context=context)
