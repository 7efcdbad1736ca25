# Default parameters of the lat_planner node (design section 4):
#   planner --ros-args --params-file share/lat_planner/config/planner.yaml
# CFP = the paper's DCFP set A (Table 1) used unchanged, beta = 1; no input
# bounds; N = 30 steps of Ts = 0.1 s. Weights are doubles: write 5.0, not 5.
# A speed schedule: speed_breakpoints [b_1, ..., b_K] (m/s, increasing) and any of
# w_lateral_offset, w_heading, w_curvature, w_curvature_rate as [w_1, ..., w_K]
# (log-linear between breakpoints, clamped outside; one value = constant).
# Start-up settings (fixed while the node runs): cycle_mode lockstep (replays, play,
# the ros backend) or timer (a vehicle: plan every sample_time on the node clock from
# the newest fresh inputs); the ages, spans (s) and the lane size limit below apply as
# the node's parameter descriptions say (`ros2 param describe`).
/**:
  ros__parameters:
    w_lateral_offset: 14.9
    w_heading: 33800.0
    w_curvature: 1610000.0
    w_curvature_rate: 234000.0
    w_curvature_accel: 8460.0
    decay: 1.0
    u_min: -.inf
    u_max: .inf
    horizon_steps: 30
    sample_time: 0.1
    speed_breakpoints: [0.0]
    qp_solver: osqp
    publish_path: true
    wait_for_accel: false
    cycle_mode: lockstep
    autostart: true
    max_lane_age: 0.5
    max_odom_age: 0.1
    max_plan_age: 0.5
    max_future_stamp: 0.05
    odom_history: 1.0
    max_lane_points: 10000
