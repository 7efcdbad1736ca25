"""Lateral MPC trajectory planner for lane keeping (paper section 2, eq. 1-6).

The core imports no ROS; lat_sim's closed loop and evaluators and the tuner
plan with it, and ``ros/`` wraps it as the ``planner`` node:

- ``vehicle_model``: the discretised kinematics A_k, B_k, D_k (eq. 1);
- ``weights``: the planner's CFP (eq. 5-6) and the desired DCFP (eq. 12-13);
- ``qp``: one planning step's QP (eq. 2-4) condensed to the N inputs;
- ``qp_solver``: its solvers behind one interface (OSQP + exact active set);
- ``active_set_solver``: the exact active-set step without OSQP;
- ``structured_qp``: the same plan by Riccati recursion + exact active set
  (numba), shared with lat_sim's fast evaluator;
- ``mpc``: one planning step: solve, check the status, planned states;
- ``lane_geometry``: the one lane-path reader (``prepare`` and the node);
- ``frenet_state``: a step's problem from pose, lane estimate and
  longitudinal plan (what a vehicle knows);
- ``planner_parameters``: the node's parameters as one validated value;
- ``stamps_and_frames``: nanosecond stamps and yaw quaternions;
- ``topic_table``: every topic's name, type, direction and QoS per cycle mode;
- ``timer_cycle``: the inputs of a timer-mode cycle (lane frame, plan resampling,
  eq. 1 advance);
- ``stamp_synchronizer``: which inputs a lock-step cycle plans from (slots, eviction,
  the lane ring);
- ``cycle_status``: the keys of the per-cycle status;
- ``command_line``: one-line argument errors and ``fail``/``warn`` (every executable);
- ``cycle_diagnostics``: the ``/diagnostics`` summary and its levels;
- ``numba_cache``: numba's cache in a user folder, never in the source tree;
- ``errors``: the package's error classes.

``ros/``: the ROS 2 shell (its ``__init__`` lists the modules).
"""

from lat_planner.numba_cache import use_user_cache_dir

use_user_cache_dir()  # before any kernel module imports numba
