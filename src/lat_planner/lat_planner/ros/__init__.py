"""The planner's ROS 2 shell (design section 4): messages in, core calls, messages out.

- ``topics``: the one definition of what each topic carries, with its encoders
  and decoders;
- ``node``: the planner node: wiring and lifecycle;
- ``parameter_guard``, ``parameter_descriptors``: its parameters declared, checked and
  swapped whole;
- ``lockstep_cycle``, ``timer_planning``: the two cycle modes;
- ``cycle_output``: what a cycle publishes (plan, path, status, summary);
- ``planner_process``: the ``planner`` executable's process (arguments, spin, exit);
- ``launch``: starting and stopping the installed planner as a process (goldens,
  benchmarks, the tuner's ros backend, tests);
- ``runtime``: the executors and the CDR typestore every node process shares.

lat_sim's sim and play nodes and lat_tuner's ros backend talk to the node
through ``topics``; the core (``lat_planner``) never imports this package.
"""
