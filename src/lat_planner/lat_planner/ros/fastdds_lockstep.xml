<?xml version="1.0" encoding="UTF-8" ?>
<!-- The lock-step replay waits for the lane estimate to be acknowledged before it sends the step's odometry: a 1 ms heartbeat and an immediate reply make that about 1 ms, not Fast DDS's default 3 s (lat_planner.node_process). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="lat_tuning_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>1000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
  <data_reader profile_name="lat_tuning_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
