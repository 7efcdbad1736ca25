# Stored planner parameters of the comma2k19_example1 golden: DCFP set A with decay beta = 0.9.
# Start the planner with: planner --ros-args --params-file bags/goldens/comma2k19_example1.yaml
/**:
  ros__parameters:
    w_lateral_offset: 14.9
    w_heading: 33800.0
    w_curvature: 1610000.0
    w_curvature_rate: 234000.0
    w_curvature_accel: 8460.0
    decay: 0.9
    u_min: -.inf
    u_max: .inf
    horizon_steps: 30
    sample_time: 0.1
