"""The keys of the planner's per-cycle status on ``~/cycle_status`` (design section 4);
no ROS.

Every cycle, planned or not, gets one ``DiagnosticStatus`` named after the node's fully
qualified name, whose ``values`` are these keys (the node writes them, the sim node and
the tests read them by these names, never by string literals of their own).
"""

from __future__ import annotations

from typing import Final

# Every status
STAMP: Final = "stamp"  # the cycle's stamp (stamp_text)
REASON: Final = "reason"  # a skipped cycle: the short key the summary counts
# A planned cycle
SOLVE_TIME_S: Final = "solve_time_s"
ITERATIONS: Final = "iterations"
CURVATURE_RATE_SOURCE: Final = "curvature_rate_source"  # CurvatureRateSource's value
LANE_STAMP: Final = "lane_stamp"  # the stamp of the lane estimate it planned with
LATERAL_OFFSET_M: Final = "lateral_offset_m"
CYCLE_TIME_S: Final = "cycle_time_s"  # the whole cycle, decode to publish
DROPPED_LANE: Final = "dropped_lane"  # lane estimates the cycle dropped (unreadable)
# A planned cycle in timer mode
SPEED_SOURCE: Final = "speed_source"  # longitudinal_plan, accel or constant_speed
LANE_SOURCE: Final = "lane_source"  # LANE_IN_ODOM or LANE_MOVED
ODOM_STAMP: Final = "odom_stamp"

# Where a cycle's lane came from (the value of LANE_SOURCE)
LANE_IN_ODOM: Final = "odom_frame"
LANE_MOVED: Final = "vehicle_frame"
CONSTANT_SPEED: Final = "constant_speed"  # SPEED_SOURCE without plan or accel
