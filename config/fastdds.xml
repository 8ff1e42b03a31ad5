<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the workspace (run_experiment.py and the tests point FASTRTPS_DEFAULT_PROFILES_FILE here
  unless it is set already). rmw_fastrtps applies the ROS QoS on top of it; only what ROS has no QoS for is set.

  heartbeatPeriod: a reliable writer re-announces its unacknowledged samples this often (Fast DDS default: 3 s).
  A reader that lost one sample delivers nothing after it until the repair, which waits for that announcement:
  a real-time run once received the player's first 2.7 s of base motion in one burst at sim time 2.7 s. 50 ms
  bounds such a stall below the sim's and the controllers' 0.2 s staleness limits.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="workspace_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
