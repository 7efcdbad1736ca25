# The spec of the example pure-pursuit node (lat_sim/examples/pure_pursuit_planner.py),
# a planner node written without this project's code: `--planner pure_pursuit_example`.
planner:
  command: [python3, -m, lat_sim.examples.pure_pursuit_planner]
  node: pure_pursuit
  inputs:
    odometry: odom
    lane: lane
  output:
    topic: cmd
    type: geometry_msgs/msg/TwistStamped
  parameters:
    lookahead_time: {}                      # ranges from the node's descriptors
    min_lookahead: {min: 1.0, max: 30.0, scale: log}
    curvature_gain: {}
    smoothing: {}
    preview_points: {}                      # an integer parameter
  fixed:
    frame_id: base_link
  reset: clock
  timeout_s: 5
