# Stored planner parameters of the synthetic_highway golden: DCFP set A (paper Table 1) as CFP, beta = 1.
# Start the planner with: planner --ros-args --params-file bags/goldens/synthetic_highway.yaml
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
