"""The closed loop of paper eq. 10 and its cost J (eq. 11) on prepared sections; no ROS.

- ``section``: the prepared-section ``.npz`` (design section 3), with its
  optional geometry;
- ``reference_switch``: ``x^(k) = x^sim + [Delta_d, 0, 0, 0]`` and Delta_d (eq. 8-9);
- ``simulation``: the closed loop, written once, with the planner as a function;
- ``cost``: J of one section;
- ``driving_dynamics``: lateral acceleration and jerk, lateral offset of a closed
  loop against the desired (true-centre) drive (issue 14);
- ``evaluation``: what evaluators return (the ``evaluate``/``replay`` JSON);
- ``evaluators``: ``reference`` (OSQP at every step) and ``fast``;
- ``fast_evaluator``: the compiled population evaluator (Riccati + exact
  active set), equal to the reference to 1e-6, over its kernels:
  ``block_kernel`` (candidates vectorised in blocks) and ``pair_kernel`` (one
  candidate and section at a time, the reference form).

Sections come from ``lat_sim.data``; ``lat_sim.ros.sim_node`` runs the same
loop through a planner node, and lat_tuner's backends call the evaluators.
"""
