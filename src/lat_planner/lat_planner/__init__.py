"""Lateral MPC trajectory planner for lane keeping.

The core modules (``vehicle_model``, ``weights``, ``qp``, ``qp_solver``,
``mpc``) import no ROS; ``node`` is the thin ROS 2 shell around them.
"""
