<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the workspace (run_experiment.py and the tests point FASTRTPS_DEFAULT_PROFILES_FILE here
  unless it is set already). rmw_fastrtps applies the ROS QoS on top of it; only what ROS has no QoS for is set.

  heartbeatPeriod: a reliable writer re-announces its unacknowledged samples this often (Fast DDS default: 3 s).
  A reader that lost one sample delivers nothing after it until the repair, which waits for that announcement:
  a real-time run once received the player's first 2.7 s of base motion in one burst at sim time 2.7 s. 50 ms
  bounds such a stall below the sim's and the controllers' 0.2 s staleness limits.

  leaseDuration: how long the others keep a participant (a node's process) that has gone silent (Fast DDS
  default: 20 s, announced every 3 s). A node that was killed stays matched that long, and a reliable writer
  waiting for every reader's acknowledgement (the sim's final wait, final_ack_timeout_s) waits for the dead one
  too: a run whose player had died spent 10 s there. 5 s, announced every 1 s, leaves four announcements of
  margin on a loaded machine.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="workspace_default_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>5</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>1</sec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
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
