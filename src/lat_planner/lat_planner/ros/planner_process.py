"""The ``planner`` executable's process: arguments, rclpy start, spin, stop and exit
(design section 4). The node itself is :class:`lat_planner.ros.node.PlannerNode`.

A signal before the spin is a clean stop (:class:`lat_planner.process_signals.
StopSignals`); during the spin it is rclpy's shutdown; the process leaves with
``os._exit`` once the node is down (:func:`_leave`).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node

from lat_planner.command_line import OneLineArgumentParser, write_error
from lat_planner.errors import ParameterError
from lat_planner.params_files import params_files
from lat_planner.process_signals import StopSignals, TerminatedError
from lat_planner.ros.node import PlannerNode
from lat_planner.ros.runtime import EXECUTORS, make_executor

PROG = "planner"
# The EventsExecutor spins in slices this long, checking for shutdown in between.
SPIN_SLICE_S = 0.2


def _parse_non_ros_args(argv: Sequence[str]) -> str:
    parser = OneLineArgumentParser(
        prog=PROG,
        description="Lateral MPC planner node (lat_planner). ROS arguments follow --ros-args, "
        "e.g. --ros-args --params-file planner.yaml -p decay:=0.9 -r __ns:=/car1",
    )
    parser.add_argument("--executor", choices=EXECUTORS, default="single_threaded")
    executor: str = parser.parse_args(argv).executor
    return executor


def _spin(executor: Any, node: Node, executor_name: str) -> None:
    """Until the context shuts down (SIGINT, SIGTERM). The EventsExecutor's ``spin()``
    does not return when a signal shuts the context down (the process ignored SIGTERM
    and SIGINT), so it spins in slices of ``SPIN_SLICE_S`` and checks in between."""
    if executor_name != "events":
        executor.spin()
        return
    from rclpy.task import Future

    never: Future = Future()
    while node.context.ok():
        executor.spin_until_future_complete(never, timeout_sec=SPIN_SLICE_S)


def _fail(message: str) -> int:
    write_error(PROG, message)
    return 2


def main(args: Sequence[str] | None = None) -> int:
    """The ``planner`` executable (``args`` None: ``sys.argv``, and the process leaves as
    soon as the node is down: :func:`_leave`)."""
    code = _main(args)
    if args is None:
        _leave(code)
    return code


def _leave(code: int) -> NoReturn:
    """Exit now with ``code``. Once the node and the context are shut down, the
    interpreter's own teardown of rclpy's and DDS's objects took 1 to 3 s more (measured:
    SIGTERM to exit 1.2 s idle, 3.7 s on a loaded machine), past the 2 s a stop may take;
    nothing is left to write but the standard streams, flushed here."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _main(args: Sequence[str] | None) -> int:
    argv = list(sys.argv if args is None else [PROG, *args])
    if "--ros-args" in argv and any(
        a in ("-h", "--help") for a in argv[argv.index("--ros-args") :]
    ):
        _parse_non_ros_args(["--help"])  # prints usage and exits 0
    try:
        non_ros = rclpy.utilities.remove_ros_args(argv)[1:]
    except Exception as err:
        return _fail(f"bad ROS arguments: {err}")
    executor_name = _parse_non_ros_args(non_ros)
    stops = StopSignals().install()
    try:
        return _run_node(argv, executor_name, stops)
    except (KeyboardInterrupt, TerminatedError):  # while it was made or configured
        rclpy.try_shutdown()
        return 0


def _run_node(argv: list[str], executor_name: str, stops: StopSignals) -> int:
    """Start rclpy, make, configure and activate the node, spin until the context shuts
    down; a signal before the spin raises (``stops``), during it it is rclpy's shutdown."""
    try:
        rclpy.init(args=argv)
    except Exception as err:
        return _fail(f"cannot start: {err}")
    try:
        node = PlannerNode(params_files=params_files(argv))
    except (ParameterError, rclpy.exceptions.ParameterException, ValueError) as err:
        rclpy.try_shutdown()
        return _fail(str(err))
    except Exception:
        # a signal while the node is being made: rclpy's signal handler shut the context
        # down, so creating the rest fails. That is a stop, not a fault.
        if not rclpy.ok():
            rclpy.try_shutdown()
            return 0
        raise
    try:
        if node.autostart and not _start(node):
            node.destroy_node()
            rclpy.try_shutdown()
            return _fail("configure or activate failed (autostart): see the log above")
        executor = make_executor(executor_name)
        executor.add_node(node)
        stops.quiet = True
        if stops.received is None and rclpy.ok():
            _spin(executor, node, executor_name)
    except ExternalShutdownException:
        pass
    except Exception:
        # SIGINT/SIGTERM mid-cycle: rclpy shut the context down under a callback (e.g.
        # "publisher's context is invalid"); a stop, not a fault.
        if rclpy.ok():
            raise
    finally:
        with contextlib.suppress(Exception):  # the context may already be gone
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _start(node: PlannerNode) -> bool:
    """configure, then activate (the parameter autostart); whether both succeeded."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return False
    return bool(node.trigger_activate() == TransitionCallbackReturn.SUCCESS)


if __name__ == "__main__":
    raise SystemExit(main())
