"""From recorded or synthetic drives to prepared sections (design section 3); no ROS.

Raw bags: ``bag_types`` (the values and the typestore), ``bag_checks`` (the
raw-bag contract), ``bag_records`` (undecoded records per topic),
``bag_reader``, ``bag_writer``, ``mcap_salvage`` (truncated MCAP files),
``salvaged_bag`` (how much of a truncated bag was read: prepare.json, the warning).
Drives: ``real_drives`` (the two real recordings in a local ENU frame),
``perception`` (the lane-estimate error model), ``drives`` (raw bags from
synthetic roads and real drives), ``synthetic`` (seeded prepared sections).
Preparation: ``true_reference`` (driven path, Kalman filter + RTS smoother),
``prepare`` (raw drive -> sections), ``lane_models`` (a drive's lane models read by
lat_planner.lane_geometry for prepare, the unreadable ones dropped and counted),
``extrapolation`` (how much of the horizons lies beyond the lane estimates' view),
``split`` (train/test by whole sections), ``inputs`` (bags or ``.npz``,
whatever the user points at). The sections are ``lat_sim.closed_loop.section``'s.
"""
