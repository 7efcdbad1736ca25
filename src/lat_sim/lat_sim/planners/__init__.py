"""Planner nodes the project did not write (design section 11): the spec that says how to
start, feed and tune one (``spec``), the converters of its output (``converters``) and
the failures of a candidate (``failures``); no ROS. Its process under the tool's control is
:mod:`lat_planner.node_process`. The ROS side, the
generic lock-step replay, is :mod:`lat_sim.ros.lockstep_replay`."""
