"""The ``planner`` console script: :func:`lat_planner.process_signals.launch` imports
the node (rclpy, numpy, OSQP) only once a signal is a clean stop (exit 0)."""

from __future__ import annotations

from lat_planner.process_signals import launch


def planner() -> int:
    main = "lat_planner.ros.planner_process:main"
    return launch(main, "planner", status_on_stop=0, executable=True)
