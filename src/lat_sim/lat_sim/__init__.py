"""Closed-loop simulation of the lateral planner along the true lane centre, and its data.

The upper level of the paper's bilevel problem (eq. 8-11) with lat_planner's
core as the planner at every step, and the data it runs on (design sections
2-3); lat_tuner's objective is built from it:

- ``closed_loop/``: prepared sections, the reference switch, the closed loop,
  J, the reference and fast evaluators (no ROS);
- ``data/``: raw bags, real and synthetic drives, the perception-error model,
  ``prepare`` and the train/test split (no ROS);
- ``ros/``: the lock-step sim node and the bag player, through the running
  planner node (lat_planner.ros);
- ``regression/``: goldens of the planner's outputs on the sample bags;
- ``bench/``: throughput of the evaluators and of the ROS replay;
- ``cli/``: the executables (``lat_sim COMMAND``);
- ``errors``: the package's error classes.
"""

from lat_planner.numba_cache import use_user_cache_dir

use_user_cache_dir()  # before any kernel module imports numba
