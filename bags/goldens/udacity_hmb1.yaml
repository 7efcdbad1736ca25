# Stored planner parameters of the udacity_hmb1 golden: the paper's tuned CFP of set A (Table 2).
# Start the planner with: planner --ros-args --params-file bags/goldens/udacity_hmb1.yaml
/**:
  ros__parameters:
    w_lateral_offset: 19.6
    w_heading: 4420.0
    w_curvature: 2.58
    w_curvature_rate: 633000.0
    w_curvature_accel: 1430.0
    decay: 1.0
    u_min: -.inf
    u_max: .inf
    horizon_steps: 30
    sample_time: 0.1
