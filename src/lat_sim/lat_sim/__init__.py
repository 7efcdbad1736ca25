"""Closed-loop simulation of the lateral planner along the true lane centre.

Core modules (``section``, ``reference_switch``, ``closed_loop``, ``cost``,
``evaluators``, ``synthetic``) import no ROS; ``cli`` holds the executables.
"""
