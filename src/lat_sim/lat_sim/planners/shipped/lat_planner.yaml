# This project's planner through the generic replay: `--planner lat_planner`.
# wait_for_accel: each stamp plans with its own accel (kappa_dot), as offline; the riccati
# solver (the same plans as OSQP to 1e-9) and the events executor: the fastest replay.
planner:
  command: [python3, -m, lat_planner.ros.planner_process, --executor, events, --ros-args,
            -p, "wait_for_accel:=true", -p, "qp_solver:=riccati"]
  node: lat_planner
  inputs:
    odometry: odom
    lane: lane_model
    accel: accel
    longitudinal_plan: longitudinal_plan
  output:
    topic: lat_planner/trajectory
    type: trajectory_msgs/msg/JointTrajectory
    match: stamp
    status: lat_planner/cycle_status        # a cycle without a plan fails its step at once
  parameters:                               # the tuner's box: log10 w in [-8, 8] around 1e4
    w_lateral_offset: {min: 1.0e-04, max: 1.0e+12, scale: log}
    w_heading: {min: 1.0e-04, max: 1.0e+12, scale: log}
    w_curvature: {min: 1.0e-04, max: 1.0e+12, scale: log}
    w_curvature_rate: {min: 1.0e-04, max: 1.0e+12, scale: log}
    decay: {min: 0.5, max: 1.0}
  reset: clock
  timeout_s: 5
